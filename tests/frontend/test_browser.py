"""The dashboard page in a real browser (Debian's chromium, headless, driven through
chromedriver by python3-selenium) against a server running a real job: the page asks for the
token, the selected job's charts gain points while it runs, and its final figures equal the
job's final statistics from gRPC. A screenshot is left in this build's test folder."""
import json
import os
import pathlib
import shutil
import time

import pytest

import harness
from harness import TOKEN, Server

webdriver = pytest.importorskip("selenium.webdriver",
                                reason="Debian's python3-selenium is not installed (scripts/install-deps)")
CHROMIUM = shutil.which("chromium")
DRIVER = shutil.which("chromedriver")
if not CHROMIUM or not DRIVER:
    pytest.skip("Debian's chromium and chromium-driver are not installed (scripts/install-deps)", allow_module_level=True)

ARTIFACTS = pathlib.Path(os.environ.get("TETFLOW_BUILD_DIR", ".")) / "test-artifacts"


def wait_for(what, fn, seconds, interval=0.1):
    deadline = time.time() + seconds
    while time.time() < deadline:
        v = fn()
        if v:
            return v
        time.sleep(interval)
    raise AssertionError("within %d s: %s" % (seconds, what))


@pytest.fixture(scope="module")
def downloads(tmp_path_factory):
    return tmp_path_factory.mktemp("downloads")


@pytest.fixture(scope="module")
def browser(tmp_path_factory, downloads):
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    o = Options()
    o.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1400,1000", "--user-data-dir=%s" % tmp_path_factory.mktemp("chromium")):
        o.add_argument(a)
    o.add_experimental_option("prefs", {"download.default_directory": str(downloads),
                                        "download.prompt_for_download": False})
    d = webdriver.Chrome(service=Service(DRIVER), options=o)
    d.execute_cdp_cmd("Browser.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)})
    d.set_page_load_timeout(60)
    d.set_script_timeout(30)
    yield d
    d.quit()


def test_page_follows_a_running_job_to_its_final_statistics(browser, downloads, tmp_path):
    from selenium.webdriver.common.by import By
    server = Server(http=True)
    try:
        # Long enough (a few seconds on one thread) for the page to see it run.
        mesh = harness.example_mesh(tmp_path / "example.mesh", n=20)
        browser.get(server.url("/"))
        token = wait_for("the page asks for the token", lambda: browser.find_element(By.ID, "token").is_displayed()
                         and browser.find_element(By.ID, "token"), 30)
        token.send_keys(TOKEN)
        browser.find_element(By.CSS_SELECTOR, "#login button").click()
        wait_for("the jobs table", lambda: browser.find_element(By.ID, "app").is_displayed(), 30)
        job = server.submit(mesh, "--outer-iterations", "6", "--threads", "1", "--stop-when-stalled=false",
                            "--name", "browser-job")
        row = wait_for("the job in the table", lambda: browser.find_elements(By.CSS_SELECTOR, 'tr[data-job="%s"]' % job), 30)
        row[0].click()

        def points_and_state():
            return browser.execute_script(
                "const s = document.querySelector('svg[data-series=min_dihedral]');"
                "const r = document.querySelector('tr[data-job=\"%s\"]');"
                "return [s ? Number(s.dataset.points) : 0, r ? r.dataset.state : '', "
                "        window.tetflowPage.jobs.get('%s') ? window.tetflowPage.jobs.get('%s').state : ''];"
                % (job, job, job))

        # While the job runs, the chart gains points (the table's state is polled from the API).
        seen_running = []
        deadline = time.time() + 240
        while time.time() < deadline:
            n, row_state, state = points_and_state()
            if state == "RUNNING" and n > 0 and (not seen_running or n > seen_running[-1]):
                seen_running.append(n)
            if state in ("SUCCEEDED", "FAILED", "CANCELLED"):
                break
            time.sleep(0.1)
        assert len(seen_running) >= 2, "chart point counts seen while RUNNING: %s" % seen_running

        final = server.wait_state(job)
        assert final["state"] == "SUCCEEDED"
        r = server.cli("watch", job, "--json")
        steps = [e for e in (json.loads(l) for l in r.stdout.splitlines() if l.startswith("{")) if e["type"] == "step"]
        wait_for("every step on the chart", lambda: points_and_state()[0] == len(steps), 30)
        figures = browser.execute_script(
            "const o = {}; for (const td of document.querySelectorAll('#figures [data-key]'))"
            " o[td.dataset.key] = td.dataset.value; return o;")
        stats = final["final_stats"]
        assert float(figures["dihedral_min"]) == stats["dihedral_min"]
        assert float(figures["dihedral_max"]) == stats["dihedral_max"]
        assert float(figures["q_min"]) == stats["Q_min"]
        assert float(figures["q_lt_0.2"]) == stats["Q_lt_0.2"]
        assert float(figures["inverted"]) == stats["inverted"]
        assert float(figures["max_volume_drift"]) == steps[-1]["max_volume_drift"]
        series = browser.execute_script(
            "return JSON.parse(document.querySelector('svg[data-series=min_q]').dataset.values);")
        assert series == [s["stats"]["Q_min"] for s in steps]
        # The table shows the result's figures and a download button.
        wait_for("the download button", lambda: browser.find_elements(By.CSS_SELECTOR, 'button.download[data-job="%s"]' % job), 10)
        # The result, fetched from the page as a file, is the one gRPC serves.
        from selenium.webdriver.support.ui import Select
        Select(browser.find_element(By.ID, "detail-format")).select_by_value("msh")
        browser.find_element(By.ID, "detail-fetch").click()
        got = wait_for("the downloaded result", lambda: [p for p in downloads.glob("*.msh")], 30)[0]
        r = server.cli("get", job, tmp_path / "grpc.msh")
        assert r.returncode == 0, r.stdout
        wait_for("the download to complete", lambda: got.exists() and got.stat().st_size == (tmp_path / "grpc.msh").stat().st_size, 30)
        assert got.name == "browser-job-improved.msh"
        assert got.read_bytes() == (tmp_path / "grpc.msh").read_bytes()
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        shot = ARTIFACTS / "dashboard.png"
        browser.save_screenshot(str(shot))
        assert shot.stat().st_size > 10000
        print("screenshot: %s" % shot)
    finally:
        server.stop()
