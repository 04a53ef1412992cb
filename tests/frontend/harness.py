"""What the front-end tests share: this build's binaries, a real tetflow-server started on
loopback ports (gRPC and, when asked, HTTP) with a temp data dir and a token file, and small
example meshes. Every wait has a deadline that fails with a message."""
import json
import os
import pathlib
import queue
import shutil
import subprocess
import tempfile
import threading
import time
import urllib.request

SOURCE = pathlib.Path(os.environ.get("TETFLOW_SOURCE_DIR") or pathlib.Path(__file__).resolve().parents[2])
BUILD = pathlib.Path(os.environ.get("TETFLOW_BUILD_DIR") or SOURCE / "build")
SERVER = BUILD / "server" / "tetflow-server"
CLI = BUILD / "client" / "cpp" / "tetflow"
TOKEN = "tok-frontend-alice"
OTHER_TOKEN = "tok-frontend-bob"


def example_mesh(path, n=6):
    """The README's example (a voxelized cube with a ball and a box), n^3 voxels."""
    subprocess.run([str(CLI), "example", str(path), "--n", str(n)], check=True, capture_output=True, timeout=60)
    return path


class Server:
    """tetflow-server as a subprocess. `http` adds --http 127.0.0.1:0."""

    def __init__(self, http=False, extra=(), tokens=True):
        self.dir = pathlib.Path(tempfile.mkdtemp(prefix="tetflow-frontend-"))
        self.token_file = self.dir / "tokens"
        self.token_file.write_text("%s alice\n%s bob\n" % (TOKEN, OTHER_TOKEN))
        args = [str(SERVER), "--data", str(self.dir / "data"), "--listen", "127.0.0.1:0", "--grace", "1"]
        if tokens:
            args += ["--tokens", str(self.token_file)]
        if http:
            args += ["--http", "127.0.0.1:0"]
        args += list(extra)
        self.log = open(self.dir / "server.log", "wb")
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=self.log)
        self.address = self.http = None
        lines = queue.Queue()  # stdout read by a thread: a blocking readline with a deadline
        threading.Thread(target=lambda: [lines.put(l.decode()) for l in self.proc.stdout], daemon=True).start()
        deadline = time.time() + 60
        while time.time() < deadline and (self.address is None or (http and self.http is None)):
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            if line.startswith("listening on "):
                self.address = line.split("listening on ", 1)[1].strip()
            elif line.startswith("http listening on "):
                self.http = line.split("http listening on ", 1)[1].strip()
        if self.address is None or (http and self.http is None):
            log = self.log_text()
            self.stop()
            raise AssertionError("tetflow-server did not start within 60 s; log:\n" + log)

    def log_text(self):
        return (self.dir / "server.log").read_text(errors="replace")

    def cli(self, *args, timeout=120, token=True):
        """`tetflow ARGS --server ADDR [--token-file F]`, stdout and stderr in one stream."""
        cmd = [str(CLI)] + [str(a) for a in args] + ["--server", self.address]
        if token:
            cmd += ["--token-file", str(self.token_file)]
        return subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=timeout, text=True)

    def url(self, path):
        return "http://%s%s" % (self.http, path)

    def get(self, path, token=TOKEN, headers=None, timeout=30):
        """(status, headers, body bytes) of GET path on the HTTP side."""
        req = urllib.request.Request(self.url(path), headers=dict(headers or {}))
        if token:
            req.add_header("Authorization", "Bearer " + token)
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                return r.status, dict(r.headers), r.read()
        except urllib.error.HTTPError as e:
            return e.code, dict(e.headers), e.read()

    def get_json(self, path, token=TOKEN):
        status, _, body = self.get(path, token)
        assert status == 200, "GET %s: HTTP %d %s" % (path, status, body[:300])
        return json.loads(body)

    def submit(self, mesh, *options):
        """Submits with the C++ CLI; returns the job id."""
        r = self.cli("submit", mesh, *options)
        assert r.returncode == 0, r.stdout
        return r.stdout.strip().splitlines()[-1]

    def wait_state(self, job_id, states=("SUCCEEDED", "FAILED", "CANCELLED"), seconds=180):
        deadline = time.time() + seconds
        while time.time() < deadline:
            r = self.cli("get", job_id, "--json")
            assert r.returncode == 0, r.stdout
            job = json.loads(r.stdout)
            if job["state"] in states:
                return job
            time.sleep(0.2)
        raise AssertionError("job %s not in %s within %d s; log:\n%s" % (job_id, states, seconds, self.log_text()[-3000:]))

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)
