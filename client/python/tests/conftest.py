"""Fixtures: a real tetflow-server on a loopback port (temp --data dir, token file), started
once per session. Tests that need it SKIP with a message when the binary is not built."""
import os
import pathlib
import select
import shutil
import subprocess
import sys
import tempfile
import time

import pytest

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parent.parent.parent
sys.path.insert(0, str(HERE.parent))  # the package under test, from the source tree
sys.path.insert(0, str(HERE))

TOKEN = "tok-alice-1234"
OTHER_TOKEN = "tok-bob-5678"


def build_dir() -> pathlib.Path:
    return pathlib.Path(os.environ.get("TETFLOW_BUILD_DIR") or (REPO / "build"))


def server_binary():
    for p in (build_dir() / "server" / "tetflow-server", REPO / "build" / "server" / "tetflow-server"):
        if p.is_file() and os.access(p, os.X_OK):
            return p
    return None


def cpp_cli():
    for p in (build_dir() / "client" / "cpp" / "tetflow", REPO / "build" / "client" / "cpp" / "tetflow"):
        if p.is_file() and os.access(p, os.X_OK):
            return p
    return None


@pytest.fixture(scope="session", autouse=True)
def _proto_cache(tmp_path_factory):
    # Generated stubs go to a fresh cache: the lazy generation path is exercised every run.
    os.environ["TETFLOW_PROTO_CACHE"] = str(tmp_path_factory.mktemp("proto-cache"))


class Server:
    def __init__(self, binary, data, tokens):
        self.binary, self.data, self.tokens = binary, data, tokens
        self.proc = None
        self.address = None
        self.stderr_path = data / "server.log"
        self.extra_args = []

    def start(self, listen="127.0.0.1:0"):
        self._err = open(self.stderr_path, "ab")
        self.proc = subprocess.Popen(
            [str(self.binary), "--data", str(self.data), "--listen", listen, "--tokens",
             str(self.tokens), "--grace", "1"] + self.extra_args,
            stdout=subprocess.PIPE, stderr=self._err)
        deadline = time.time() + 60
        line = b""
        while time.time() < deadline:
            r, _, _ = select.select([self.proc.stdout], [], [], 0.5)
            if r:
                line = self.proc.stdout.readline()
                if line.startswith(b"listening on "):
                    self.address = line.decode().split("listening on ", 1)[1].strip()
                    return self
            if self.proc.poll() is not None:
                break
        raise RuntimeError("tetflow-server did not start (%r); log:\n%s"
                           % (line, self.stderr_path.read_text(errors="replace")))

    def stop(self):
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc:
            self.proc.stdout.close()
            self._err.close()


@pytest.fixture(scope="session")
def server():
    binary = server_binary()
    if binary is None:
        pytest.skip("tetflow-server is not built (looked in $TETFLOW_BUILD_DIR/server and "
                    "build/server): build it with scripts/build to run the client-server tests")
    data = pathlib.Path(tempfile.mkdtemp(prefix="tetflow-pytest-"))
    tokens = data / "tokens.txt"
    tokens.write_text("# test tokens\n%s alice\n%s bob\n" % (TOKEN, OTHER_TOKEN))
    s = Server(binary, data / "data", tokens)
    s.data.mkdir()
    s.start()
    yield s
    s.stop()
    shutil.rmtree(data, ignore_errors=True)


@pytest.fixture
def client(server):
    import tetflow
    c = tetflow.Client(server.address, token=TOKEN, retry_seconds=10)
    yield c
    c.close()


@pytest.fixture
def token_file(server, tmp_path):
    p = tmp_path / "token"
    p.write_text(TOKEN + "\n")
    return p
