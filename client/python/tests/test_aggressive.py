"""Aggressive mode through the server and both clients: the option reaches the engine by name,
the result may have more vertices than the input (at most max_vertex_growth times), and the
result's statistics say so."""
import subprocess

import numpy as np
import pytest

import meshes
import tetflow
from conftest import TOKEN, cpp_cli


@pytest.fixture(scope="module")
def jittered(tmp_path_factory):
    d = tmp_path_factory.mktemp("aggr")
    pts, tets, labels = meshes.cube_grid(n=4, jitter=0.25, seed=3)
    return pts, tets, labels, meshes.write_medit(d / "grid.mesh", pts, tets, labels)


def test_aggressive_mode_is_described_and_runs_on_the_server(client, jittered, tmp_path):
    opts = {o["name"]: o for o in client.options()}
    assert opts["mode"]["choices"] == ["keep_vertices", "aggressive"]
    assert opts["mode"]["default"] == "keep_vertices"
    pts, tets, labels, path = jittered
    job = client.submit(path, name="aggr", mode="aggressive", max_vertex_growth=1.2,
                        outer_iterations=2, aggressive_rounds=1)
    info = job.wait()
    assert info.state == "SUCCEEDED", info
    r = job.result()
    assert set(np.unique(r.labels)) == set(np.unique(labels))
    assert len(r.points) <= int(1.2 * len(pts)) + 1
    assert info.final_stats["vertices"] == len(r.points)
    assert info.final_stats["inverted"] == 0


def test_cpp_client_runs_aggressive_mode_on_the_server(server, jittered, token_file, tmp_path):
    cli = cpp_cli()
    if cli is None:
        pytest.skip("the C++ client is not built")
    out = tmp_path / "out.mesh"
    p = subprocess.run([str(cli), "improve", "--server", server.address, "--token-file",
                        str(token_file), str(jittered[3]), str(out), "--mode=aggressive",
                        "--outer_iterations=1", "--aggressive_rounds=1"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    import meshio
    r = meshio.read(str(out))
    # The vertex set changed (default mode keeps it), within the growth bound.
    assert len(r.points) != len(jittered[0])
    assert len(r.points) <= int(1.3 * len(jittered[0])) + 1
