"""The rough edges a new user hit (issue #16), each checked the way the user met it."""
import json
import os
import pathlib
import re
import subprocess

import pytest

import harness
from harness import CLI, SERVER, SOURCE, Server


@pytest.fixture(scope="module")
def server():
    s = Server()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def mesh(tmp_path_factory):
    return harness.example_mesh(tmp_path_factory.mktemp("mesh") / "example.mesh")


def test_server_help_lists_its_flags():
    r = subprocess.run([str(SERVER), "--help"], capture_output=True, text=True, timeout=30)
    out = r.stdout + r.stderr
    assert "No flags matched" not in out
    for flag in ("--listen", "--data", "--tokens", "--tls_cert", "--max_running", "--http"):
        assert flag in out, "%s missing from tetflow-server --help:\n%s" % (flag, out)


def test_submit_with_a_name_keeps_the_files_format(server, mesh):
    r = server.cli("submit", mesh, "--name", "my job", "--outer-iterations", "1", "--json")
    assert r.returncode == 0, r.stdout
    job = json.loads(r.stdout.strip().splitlines()[-1])
    assert job["name"] == "my job"
    assert job["input_format"] == "mesh"
    assert server.wait_state(job["job_id"])["state"] == "SUCCEEDED"


def step_mentions(output, step="curve_fairing"):
    return [line for line in output.splitlines() if step in line]


def test_local_improve_prints_each_step_once(mesh, tmp_path):
    r = subprocess.run([str(CLI), "improve", str(mesh), str(tmp_path / "out.mesh"), "--outer_iterations=1"],
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=300)
    assert r.returncode == 0, r.stdout
    assert len(step_mentions(r.stdout)) == 1, r.stdout


def test_remote_improve_prints_each_step_once_with_the_interface_distance(server, mesh, tmp_path):
    r = server.cli("improve", mesh, tmp_path / "out.mesh", "--outer-iterations", "1")
    assert r.returncode == 0, r.stdout
    lines = step_mentions(r.stdout)
    assert len(lines) == 1, r.stdout
    assert re.search(r"iface dist [0-9.]+h", lines[0]), lines[0]


def test_step_events_carry_the_interface_distance(server, mesh):
    job = server.submit(mesh, "--outer-iterations", "1")
    r = server.cli("watch", job, "--json")
    assert r.returncode == 0, r.stdout
    steps = [json.loads(l) for l in r.stdout.splitlines() if l.startswith("{") and '"step"' in l]
    steps = [s for s in steps if s.get("type") == "step"]
    assert steps and all("max_interface_distance_over_h" in s for s in steps)
    assert steps[0]["max_interface_distance_over_h"] == 0  # the input itself
    # The staircase example's interfaces are faired: they move, within the engine's bound.
    moved = max(s["max_interface_distance_over_h"] for s in steps)
    assert 0 < moved <= 0.3 + 1e-9, moved


def test_health_verb(server):
    r = server.cli("health", token=False)
    assert r.returncode == 0 and r.stdout.strip() == "SERVING", r.stdout
    r = server.cli("health", "--service", "tetflow.v1.Tetflow", "--json", token=False)
    assert r.returncode == 0 and json.loads(r.stdout)["status"] == "SERVING", r.stdout


def test_health_verb_of_an_unreachable_server():
    r = subprocess.run([str(CLI), "health", "--server", "127.0.0.1:1", "--deadline", "5"],
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60)
    assert r.returncode == 5, r.stdout
    assert "UNAVAILABLE" in r.stdout


def tracked_files():
    r = subprocess.run(["git", "-C", str(SOURCE), "ls-files", "-z"], capture_output=True, timeout=60)
    if r.returncode != 0:
        pytest.skip("not a git checkout: cannot list the tracked files")
    return [SOURCE / p for p in r.stdout.decode().split("\0") if p]


def test_no_tracked_file_names_a_path_of_this_machine():
    # The folder holding this checkout (where ../shared sits), as an absolute path (not the tail
    # of a relative one such as docker/work/).
    parent = str(SOURCE.resolve().parent)
    if parent in ("/", ""):
        pytest.skip("the checkout sits at the root: no folder of the machine to look for")
    pattern = re.compile(r"(?<![\w.~-])(%s)" % re.escape(parent + "/"))
    found = []
    for f in tracked_files():
        try:
            text = f.read_text(errors="replace")
        except (IsADirectoryError, FileNotFoundError):
            continue
        for m in pattern.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            found.append("%s:%d: %s" % (f.relative_to(SOURCE), line, m.group(1)))
    assert not found, "absolute paths of the machine in tracked files:\n" + "\n".join(found)


def test_run_example_builds_only_the_targets_the_example_needs(tmp_path):
    # A stand-in cmake records how run-example builds; the run then stops at the missing binary.
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "cmake.log"
    (bin_dir / "cmake").write_text('#!/bin/sh\necho "$@" >> "%s"\n' % log)
    os.chmod(bin_dir / "cmake", 0o755)
    env = dict(os.environ, PATH="%s:%s" % (bin_dir, os.environ["PATH"]), TETFLOW_SKIP_INSTALL="1",
               TETFLOW_BUILD_DIR=str(tmp_path / "build"))
    subprocess.run([str(SOURCE / "scripts" / "run-example"), str(tmp_path / "out")], env=env,
                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=120)
    calls = log.read_text().splitlines() if log.exists() else []
    builds = [c.split() for c in calls if c.startswith("--build")]
    assert builds, "run-example did not build:\n%s" % "\n".join(calls)
    for b in builds:
        assert "--target" in b, "a build of every target: cmake %s" % " ".join(b)
        targets = set(b[b.index("--target") + 1:]) - {t for t in b if t.startswith("-")}
        assert targets <= {"tetflow", "tetflow-server"}, b
