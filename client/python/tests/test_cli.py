"""`python3 -m tetflow` verbs (and the C++ `tetflow` ones where built) against a real server:
output shapes and exit codes."""
import json
import os
import pathlib
import subprocess
import sys

import pytest

import meshes
from conftest import TOKEN, cpp_cli

PKG = pathlib.Path(__file__).resolve().parent.parent


def py_cli(*args, env=None, timeout=180):
    e = dict(os.environ, PYTHONPATH=str(PKG))
    e.pop("TETFLOW_TOKEN", None)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "tetflow", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=e)


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    pts, tets, labels = meshes.cube_grid(n=3, jitter=0.15, seed=11)
    return meshes.write_medit(tmp_path_factory.mktemp("cli") / "in.mesh", pts, tets, labels)


def test_python_cli_submit_watch_get_list_delete(server, token_file, mesh_file, tmp_path):
    conn = ["--server", server.address, "--token-file", token_file]
    p = py_cli("submit", mesh_file, *conn, "--outer-iterations", "1", "--name", "cli-job")
    assert p.returncode == 0, p.stderr
    job = p.stdout.strip()
    assert job and "\n" not in job
    p = py_cli("watch", job, *conn, "--json")
    assert p.returncode == 0, p.stderr
    lines = [json.loads(l) for l in p.stdout.splitlines()]
    assert [l["sequence"] for l in lines] == list(range(1, len(lines) + 1))
    assert lines[-1]["type"] == "state" and lines[-1]["state"] == "SUCCEEDED"
    steps = [l for l in lines if l["type"] == "step"]
    assert steps[0]["step"] == "input" and "Q_min" in steps[0]["stats"]
    p = py_cli("watch", job, *conn)  # the human form: one line per step
    assert p.returncode == 0
    assert sum(1 for l in p.stdout.splitlines() if "Q min" in l) == len(steps)
    out = tmp_path / "out.vtu"
    p = py_cli("get", job, out, *conn)
    assert p.returncode == 0, p.stderr
    assert out.stat().st_size > 0
    p = py_cli("list", *conn, "--json", "--state", "SUCCEEDED")
    assert job in [json.loads(l)["job_id"] for l in p.stdout.splitlines()]
    p = py_cli("report", job, *conn, "--out", tmp_path / "rep")
    assert p.returncode == 0, p.stderr
    assert len(list((tmp_path / "rep").glob("*.png"))) == 3
    assert py_cli("delete", job, *conn).returncode == 0
    p = py_cli("get", job, *conn)
    assert p.returncode == 3 and "NOT_FOUND" in p.stderr  # kBadInput: no such job


def test_python_cli_exit_codes(server, token_file, mesh_file, tmp_path):
    conn = ["--server", server.address, "--token-file", token_file]
    p = py_cli("submit", mesh_file, *conn, "--outer-iterations", "0")
    assert p.returncode == 3 and "outer_iterations" in p.stderr  # bad option -> kBadInput
    p = py_cli("submit", tmp_path / "missing.mesh", *conn)
    assert p.returncode == 4  # kIoError
    p = py_cli("list", "--server", server.address)  # no token
    assert p.returncode == 5 and "UNAUTHENTICATED" in p.stderr  # kServerError
    p = py_cli("list", "--server", server.address, env={"TETFLOW_TOKEN": TOKEN})
    assert p.returncode == 0, p.stderr
    p = py_cli("list")
    assert p.returncode == 2  # no server given
    # A cancelled job: watch exits kJobCancelled.
    pts, tets, labels = meshes.cube_grid(n=6, jitter=0.2, seed=5)
    big = meshes.write_medit(tmp_path / "big.mesh", pts, tets, labels)
    job = py_cli("submit", big, *conn, "--outer-iterations", "1000", "--stop-when-stalled",
                 "false").stdout.strip()
    assert py_cli("cancel", job, *conn).returncode == 0
    p = py_cli("watch", job, *conn)
    assert p.returncode == 7, (p.stdout, p.stderr)
    assert "cancelled" in p.stderr


def test_python_improve_in_one_go(server, token_file, mesh_file, tmp_path):
    out = tmp_path / "improved.msh"
    p = py_cli("improve", mesh_file, out, "--server", server.address, "--token-file", token_file,
               "--set", "outer_iterations=1")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()  # one line per step, as the local `improve`
    assert "input" in lines[0] and "final" in lines[-1] and all("Q min" in l for l in lines)
    assert "tetflow: wrote %s" % out in p.stderr
    assert out.stat().st_size > 0


def test_cpp_cli_remote_verbs(server, token_file, mesh_file, tmp_path):
    cli = cpp_cli()
    if cli is None:
        pytest.skip("the C++ `tetflow` CLI is not built")
    conn = ["--server", server.address, "--token-file", str(token_file)]
    run = lambda *a: subprocess.run([str(cli), *map(str, a)], capture_output=True, text=True,
                                    timeout=180)
    p = run("submit", mesh_file, *conn, "--outer-iterations", "1")
    assert p.returncode == 0, p.stderr
    job = p.stdout.strip()
    p = run("watch", job, *conn, "--json")
    assert p.returncode == 0, p.stderr
    cpp_lines = [json.loads(l) for l in p.stdout.splitlines()]
    py_lines = [json.loads(l) for l in py_cli("watch", job, *conn, "--json").stdout.splitlines()]
    # Both clients see the same events; same keys and figures.
    assert [l["sequence"] for l in cpp_lines] == [l["sequence"] for l in py_lines]
    for a, b in zip(cpp_lines, py_lines):
        assert a["type"] == b["type"]
        if a["type"] == "step":
            assert a["step"] == b["step"]
            assert a["stats"]["Q_min"] == pytest.approx(b["stats"]["Q_min"])
    # The human form is the same text from both clients.
    p = run("watch", job, *conn)
    assert p.returncode == 0
    assert p.stdout == py_cli("watch", job, *conn).stdout
    # improve in one go: the same step lines from both clients (stats are deterministic), the
    # same closing line on stderr.
    outs = {}
    for who in ("cpp", "py"):
        out = tmp_path / ("improved-%s.mesh" % who)
        args = ("improve-remote", mesh_file, out, *conn, "--outer-iterations", "1")
        p = run(*args) if who == "cpp" else py_cli(*args)
        assert p.returncode == 0, p.stderr
        assert out.stat().st_size > 0
        assert "tetflow: wrote %s (" % out in p.stderr
        outs[who] = [l.split("s Q min")[1] for l in p.stdout.splitlines()]  # drop the timings
    assert outs["cpp"] == outs["py"] and len(outs["cpp"]) >= 2
    p = run("submit", mesh_file, *conn, "--outer-iterations", "0")
    assert p.returncode == 3 and "outer_iterations" in p.stderr
    p = run("list", "--server", server.address)
    assert p.returncode == 5 and "UNAUTHENTICATED" in p.stderr
    assert run("delete", job, *conn).returncode == 0
    assert run("get", job, *conn).returncode == 3
