"""The HTTP side against a real server: JSON of the same jobs the gRPC clients see, tenants and
tokens, result files, and the event stream (SSE) resumed after a disconnect with no event lost
or repeated."""
import http.client
import json
import time

import pytest

import harness
from harness import OTHER_TOKEN, TOKEN, Server


@pytest.fixture(scope="module")
def server():
    s = Server(http=True)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def mesh(tmp_path_factory):
    return harness.example_mesh(tmp_path_factory.mktemp("mesh") / "example.mesh")


@pytest.fixture(scope="module")
def finished(server, mesh):
    job = server.submit(mesh, "--outer-iterations", "1", "--name", "http-finished")
    return server.wait_state(job)


def test_page_and_its_files_need_no_token(server):
    status, headers, body = server.get("/", token=None)
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert b"<script src=\"page.js\">" in body
    for path, kind in (("/page.js", "application/javascript"), ("/page.css", "text/css")):
        status, headers, body = server.get(path, token=None)
        assert status == 200 and headers["Content-Type"].startswith(kind) and len(body) > 500


def test_api_needs_a_valid_token(server):
    for path in ("/api/info", "/api/jobs", "/metrics"):
        status, headers, body = server.get(path, token=None)
        assert status == 401, path
        assert headers.get("WWW-Authenticate") == "Bearer"
        assert json.loads(body)["error"]["code"] == "UNAUTHENTICATED"
        assert server.get(path, token="wrong")[0] == 401


def test_jobs_as_json_match_the_grpc_view(server, finished):
    jobs = server.get_json("/api/jobs")["jobs"]
    mine = [j for j in jobs if j["job_id"] == finished["job_id"]]
    assert len(mine) == 1
    j = mine[0]
    assert j["state"] == "SUCCEEDED" and j["name"] == "http-finished"
    assert j["progress"] == 1 and j["remaining_seconds"] == 0
    assert j["final_stats"]["q_min"] == finished["final_stats"]["Q_min"]
    assert j["final_stats"]["dihedral_min"] == finished["final_stats"]["dihedral_min"]
    assert j["current_stats"]["q_min"] == j["final_stats"]["q_min"]
    one = server.get_json("/api/jobs/" + finished["job_id"])
    assert one["job_id"] == finished["job_id"] and int(one["last_sequence"]) == finished["last_sequence"]
    succeeded = server.get_json("/api/jobs?state=SUCCEEDED")["jobs"]
    assert finished["job_id"] in [x["job_id"] for x in succeeded]
    assert server.get("/api/jobs?state=BOGUS")[0] == 400


def test_other_tenants_see_nothing(server, finished):
    assert finished["job_id"] not in [j["job_id"] for j in server.get_json("/api/jobs", OTHER_TOKEN)["jobs"]]
    for suffix in ("", "/events", "/stream", "/result"):
        status, _, body = server.get("/api/jobs/%s%s" % (finished["job_id"], suffix), OTHER_TOKEN)
        assert status == 404, (suffix, body)


def test_result_file_equals_the_grpc_fetch(server, finished, tmp_path):
    status, headers, body = server.get("/api/jobs/%s/result?format=mesh" % finished["job_id"])
    assert status == 200
    assert 'filename="http-finished-improved.mesh"' in headers["Content-Disposition"]
    r = server.cli("get", finished["job_id"], tmp_path / "grpc.mesh")
    assert r.returncode == 0, r.stdout
    assert body == (tmp_path / "grpc.mesh").read_bytes()
    assert server.get("/api/jobs/%s/result?format=tetgen" % finished["job_id"])[0] == 400


def test_events_as_json_equal_the_grpc_watch(server, finished):
    events = server.get_json("/api/jobs/%s/events" % finished["job_id"])["events"]
    r = server.cli("watch", finished["job_id"], "--json")
    grpc_events = [json.loads(l) for l in r.stdout.splitlines() if l.startswith("{")]
    assert [int(e["sequence"]) for e in events] == [e["sequence"] for e in grpc_events]
    assert [int(e["sequence"]) for e in server.get_json("/api/jobs/%s/events?after=3" % finished["job_id"])["events"]] \
        == [e["sequence"] for e in grpc_events][3:]


class Sse:
    """A raw SSE reader over http.client (no client library hides reconnects from the test)."""

    def __init__(self, server, job_id, last_event_id=None, timeout=60):
        self.conn = http.client.HTTPConnection(server.http.rsplit(":", 1)[0], int(server.http.rsplit(":", 1)[1]),
                                               timeout=timeout)
        headers = {"Authorization": "Bearer " + TOKEN, "Accept": "text/event-stream"}
        if last_event_id is not None:
            headers["Last-Event-ID"] = str(last_event_id)
        self.conn.request("GET", "/api/jobs/%s/stream" % job_id, headers=headers)
        self.resp = self.conn.getresponse()

    def events(self):
        """(id, kind, data dict) per event, until the server ends the stream."""
        block = {}
        while True:
            line = self.resp.fp.readline()
            if not line:
                return
            line = line.decode().rstrip("\r\n")
            if line == "":
                if "data" in block:
                    yield int(block["id"]), block.get("event", "message"), json.loads(block["data"])
                block = {}
            elif not line.startswith(":"):
                k, _, v = line.partition(":")
                block[k] = v[1:] if v.startswith(" ") else v

    def close(self):
        self.conn.close()


def test_event_stream_resumes_after_a_disconnect_with_no_event_lost_or_repeated(server, mesh):
    job = server.submit(mesh, "--outer-iterations", "2", "--threads", "1")
    first = Sse(server, job)
    assert first.resp.status == 200 and first.resp.getheader("Content-Type").startswith("text/event-stream")
    seen = []
    for seq, kind, data in first.events():
        seen.append(seq)
        assert int(data["sequence"]) == seq and kind == ("step" if "step" in data else "state")
        if len(seen) == 4:
            break
    first.close()  # the client goes away mid-job
    assert seen == [1, 2, 3, 4]
    second = Sse(server, job, last_event_id=seen[-1])
    assert second.resp.status == 200
    rest = [seq for seq, _, _ in second.events()]
    second.close()
    got = seen + rest
    final = server.wait_state(job)
    assert got == list(range(1, final["last_sequence"] + 1)), got  # dense: none lost, none twice
    # The stream ended after the terminal event; asking again for more is 204 (no reconnect).
    again = Sse(server, job, last_event_id=got[-1])
    assert again.resp.status == 204
    again.close()
    # ?after= works like the header (for clients that cannot set it).
    tail = Sse.__new__(Sse)
    tail.conn = http.client.HTTPConnection(*server.http.rsplit(":", 1), timeout=60)
    tail.conn.request("GET", "/api/jobs/%s/stream?after=%d" % (job, got[-3]),
                      headers={"Authorization": "Bearer " + TOKEN})
    tail.resp = tail.conn.getresponse()
    assert [s for s, _, _ in tail.events()] == got[-2:]
    tail.close()


def test_events_stream_live_while_the_job_runs(server, mesh):
    job = server.submit(mesh, "--outer-iterations", "2", "--threads", "1")
    s = Sse(server, job)
    kinds, progress = [], []
    deadline = time.time() + 180
    for seq, kind, data in s.events():
        kinds.append(kind)
        if kind == "step":
            progress.append(data["step"]["progress"])
        assert time.time() < deadline, "stream still open after 180 s"
    s.close()
    assert kinds[0] == "state" and kinds[-1] == "state" and "step" in kinds
    assert progress == sorted(progress) and progress[-1] == 1


def test_http_side_uses_tls_when_grpc_has_it(tmp_path):
    import shutil
    import ssl
    import subprocess
    import urllib.request
    if not shutil.which("openssl"):
        pytest.skip("openssl is not installed (scripts/install-deps installs it): no certificate to test TLS with")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1", "-keyout", str(key), "-out", str(cert)],
                   check=True, capture_output=True, timeout=60)
    s = Server(http=True, extra=["--tls_cert", str(cert), "--tls_key", str(key)])
    try:
        ctx = ssl.create_default_context(cafile=str(cert))
        req = urllib.request.Request("https://%s/api/info" % s.http, headers={"Authorization": "Bearer " + TOKEN})
        with urllib.request.urlopen(req, context=ctx, timeout=30) as r:
            assert r.status == 200 and json.loads(r.read())["auth_required"] is True
        # Plain HTTP is not served there.
        with pytest.raises(Exception):
            urllib.request.urlopen("http://%s/api/info" % s.http, timeout=10).read()
    finally:
        s.stop()
