"""Parts of the package that need no server: mesh conversions, stub generation, report plots."""
import pathlib

import numpy as np
import pytest

import meshes
from tetflow import _stubs, meshdata, quality, report


def test_stubs_are_generated_from_the_repository_proto():
    pb2, pb2_grpc = _stubs.load()
    assert hasattr(pb2_grpc, "TetflowStub")
    names = set(pb2.DESCRIPTOR.services_by_name["Tetflow"].methods_by_name)
    assert {"SubmitJob", "WatchJob", "FetchResult", "CancelJob", "ListJobs", "DeleteJob",
            "DescribeOptions"} <= names


def test_regular_tet_measures():
    p = np.array([[0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0],
                  [0.5, np.sqrt(3) / 6, np.sqrt(2.0 / 3.0)]])
    t = np.array([[0, 1, 2, 3]])
    assert quality.liu_joe_q(p, t)[0] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(quality.dihedral_angles(p, t)[0], np.degrees(np.arccos(1 / 3)),
                               atol=1e-9)
    # inverted (swap two vertices): negative Q once the majority convention is fixed
    p2 = np.vstack([p, p + 5])
    t2 = np.array([[0, 1, 2, 3], [4, 5, 6, 7], [4, 5, 6, 7]]); t2[0] = [0, 2, 1, 3]
    q = quality.liu_joe_q(p2, t2)
    assert q[0] == pytest.approx(-1.0) and q[1] == pytest.approx(1.0)


def test_cube_grid_volumes_per_label():
    pts, tets, labels = meshes.cube_grid(n=4, jitter=0.1)
    v = quality.label_volumes(pts, tets, labels)
    assert set(v) == {1, 2}
    assert sum(v.values()) == pytest.approx(64.0)  # jitter moves interior vertices only


def test_meshio_and_array_inputs_agree(tmp_path):
    import meshio
    pts, tets, labels = meshes.cube_grid(n=2)
    path = meshes.write_medit(tmp_path / "m.mesh", pts, tets, labels)
    from_file = meshdata.read(path)
    from_meshio = meshdata.from_meshio(meshio.Mesh(pts, [("tetra", tets)],
                                                   cell_data={"material": [labels]}))
    kind, from_tuple = meshdata.coerce((pts, tets, labels))
    assert kind == "arrays"
    for m in (from_file, from_meshio, from_tuple):
        np.testing.assert_allclose(m.points, pts, rtol=0, atol=0)
        np.testing.assert_array_equal(m.tets, tets)
        np.testing.assert_array_equal(m.labels, labels)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="one label per tet"):
        meshdata.as_arrays(np.zeros((4, 3)), [[0, 1, 2, 3]], [1, 2])
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        meshdata.as_arrays(np.zeros((4, 2)), [[0, 1, 2, 3]], [1])
    with pytest.raises(FileNotFoundError):
        meshdata.coerce("/nonexistent/x.mesh")
    with pytest.raises(TypeError):
        meshdata.coerce(42)


def _is_png(p):
    return pathlib.Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_from_two_mesh_files(tmp_path):
    pts, tets, labels = meshes.cube_grid(n=4, jitter=0.25, seed=3)
    before = meshes.write_medit(tmp_path / "before.mesh", pts, tets, labels)
    pts2, _, _ = meshes.cube_grid(n=4, jitter=0.05, seed=3)
    after = meshes.write_medit(tmp_path / "after.mesh", pts2, tets, labels)
    paths = report.report_from_meshes(before, after, tmp_path / "rep")
    assert [p.name for p in paths] == ["quality_histograms.png", "volume_drift.png"]
    for p in paths:
        assert _is_png(p) and p.stat().st_size > 10_000
    # The histograms count every tet / every angle.
    b = report.snapshot_from_arrays("b", pts, tets, labels)
    assert b.q_counts.sum() == len(tets) and b.dih_counts.sum() == 6 * len(tets)
    a = report.snapshot_from_arrays("a", pts2, tets, labels)
    assert a.q_min > b.q_min  # less jitter, better worst tet: the plot has a difference to show


def test_report_cli_from_files(tmp_path):
    from tetflow import cli
    pts, tets, labels = meshes.cube_grid(n=2)
    f = meshes.write_medit(tmp_path / "a.mesh", pts, tets, labels)
    assert cli.main(["report", "--before", f, "--after", f, "--out", str(tmp_path / "r")]) == 0
    assert _is_png(tmp_path / "r" / "quality_histograms.png")
    assert cli.main(["report", "--out", str(tmp_path / "r")]) == cli.USAGE
