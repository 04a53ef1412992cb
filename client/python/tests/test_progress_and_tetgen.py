"""Progress from the server's schedule, the interface distance per step, and TetGen results
(two files, written by the client from the arrays)."""
import subprocess

import numpy as np
import pytest

import meshes
import tetflow
from conftest import TOKEN, cpp_cli


@pytest.fixture(scope="module")
def job_and_events(server, tmp_path_factory):
    d = tmp_path_factory.mktemp("grid")
    pts, tets, labels = meshes.cube_grid(n=3, jitter=0.15, seed=11)
    path = meshes.write_medit(d / "grid.mesh", pts, tets, labels)
    c = tetflow.Client(server.address, token=TOKEN)
    job = c.submit(path, outer_iterations=2, name="progress")
    events = list(job.events())
    info = job.wait()
    yield c, job, events, info
    c.close()


def test_progress_rises_to_one_with_the_time_left_falling_to_zero(job_and_events):
    _, _, events, info = job_and_events
    steps = [e for e in events if e.kind == "step"]
    p = [e.progress for e in steps]
    assert all(0 <= x <= 1 for x in p)
    assert p == sorted(p), p  # never goes back
    assert p[-1] == 1 and steps[-1].remaining_seconds == 0
    assert all(x < 1 for x in p[:-1])
    assert info.progress == 1 and info.remaining_seconds == 0


def test_steps_carry_the_interface_distance(job_and_events):
    _, _, events, _ = job_and_events
    steps = [e for e in events if e.kind == "step"]
    assert steps[0].max_interface_distance == 0
    assert all(0 <= e.max_interface_distance < 1 for e in steps)
    assert "iface dist" in tetflow.convert.one_line(steps[-1])


def read_tetgen(stem):
    node = [l.split() for l in open(str(stem) + ".node").read().splitlines() if l.strip()]
    ele = [l.split() for l in open(str(stem) + ".ele").read().splitlines() if l.strip()]
    pts = np.array([[float(x) for x in r[1:4]] for r in node[1:]])
    tets = np.array([[int(x) - 1 for x in r[1:5]] for r in ele[1:]])
    labels = np.array([int(r[5]) for r in ele[1:]])
    assert int(node[0][0]) == len(pts) and int(ele[0][0]) == len(tets)
    return pts, tets, labels


def test_result_as_tetgen_node_and_ele(job_and_events, server, tmp_path, token_file):
    _, job, _, _ = job_and_events
    out = job.result(tmp_path / "x.node")
    assert out == str(tmp_path / "x.node")
    assert not list(tmp_path.glob("*.part"))
    pts, tets, labels = read_tetgen(tmp_path / "x")
    arrays = job.result()
    np.testing.assert_array_equal(pts, arrays.points)  # shortest round-trip text: exact
    np.testing.assert_array_equal(tets, arrays.tets)
    np.testing.assert_array_equal(labels, arrays.labels)
    cli = cpp_cli()
    if cli is None:
        pytest.skip("the C++ tetflow CLI is not built: no comparison with its TetGen writer")
    r = subprocess.run([str(cli), "get", job.job_id, str(tmp_path / "y.node"), "--server", server.address,
                        "--token-file", str(token_file)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    cpts, ctets, clabels = read_tetgen(tmp_path / "y")
    np.testing.assert_array_equal(pts, cpts)
    np.testing.assert_array_equal(tets, ctets)
    np.testing.assert_array_equal(labels, clabels)
