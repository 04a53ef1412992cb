"""The Python client against a real tetflow-server (see conftest.py)."""
import asyncio
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest

import meshes
import tetflow
from conftest import OTHER_TOKEN, TOKEN, cpp_cli

FAST = dict(outer_iterations=1)


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    d = tmp_path_factory.mktemp("grid")
    pts, tets, labels = meshes.cube_grid(n=3, jitter=0.15, seed=7)
    return pts, tets, labels, meshes.write_medit(d / "grid.mesh", pts, tets, labels)


@pytest.fixture(scope="module")
def finished(server, grid):
    """One finished job (submitted from a path) shared by the read-only tests."""
    c = tetflow.Client(server.address, token=TOKEN)
    job = c.submit(grid[3], name="grid", **FAST)
    events = list(job.events())
    info = job.wait()
    yield c, job, events, info
    c.close()


def test_events_arrive_in_order_from_queued_to_succeeded(finished):
    _, job, events, info = finished
    assert info.state == "SUCCEEDED"
    seqs = [e.sequence for e in events]
    assert seqs == list(range(1, len(seqs) + 1))  # dense, in order, none repeated
    assert events[-1].kind == "state" and events[-1].state == "SUCCEEDED"
    steps = [e for e in events if e.kind == "step"]
    assert steps[0].step == "input" and steps[-1].step == "final"
    assert all(s.stats["tets"] > 0 for s in steps)
    assert steps[0].stats["Q_min"] == pytest.approx(info.initial_stats["Q_min"])
    assert steps[-1].stats["Q_min"] == pytest.approx(info.final_stats["Q_min"])
    assert len(steps[0].stats["dihedral_histogram"]) == 180
    # A second watch from the middle replays only what follows.
    mid = seqs[len(seqs) // 2]
    assert [e.sequence for e in job.events(after_sequence=mid)] == seqs[mid:]


def test_result_as_arrays_meshio_and_file_agree(finished, grid, tmp_path):
    _, job, _, info = finished
    pts, tets, labels, _ = grid
    r = job.result()
    assert r.points.shape == pts.shape  # the engine keeps the vertex count here
    assert r.tets.shape[1] == 4 and len(r.labels) == len(r.tets)
    assert set(np.unique(r.labels)) == set(np.unique(labels))
    assert len(r.tets) == info.final_stats["tets"]
    m = job.result(meshio=True)
    np.testing.assert_array_equal(m.cells[0].data, r.tets)
    for ext in ("vtu", "msh", "mesh"):
        out = job.result(tmp_path / ("out." + ext))
        back = tetflow.meshdata.read(out)
        np.testing.assert_allclose(back.points, r.points, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(back.tets, r.tets)
        np.testing.assert_array_equal(back.labels, r.labels)


def test_submit_from_meshio_and_arrays_gives_the_same_result(client, finished, grid):
    import meshio
    _, job, _, _ = finished
    pts, tets, labels, _ = grid
    want = job.result()
    for mesh in (meshio.Mesh(pts, [("tetra", tets)], cell_data={"medit:ref": [labels]}),
                 (pts, tets, labels)):
        j = client.submit(mesh, **FAST)
        assert j.wait().state == "SUCCEEDED"
        got = j.result()
        np.testing.assert_array_equal(got.tets, want.tets)
        np.testing.assert_array_equal(got.labels, want.labels)
        np.testing.assert_allclose(got.points, want.points, rtol=0, atol=1e-12)
        j.delete()


def test_result_equals_the_cpp_clients(server, finished, token_file, tmp_path):
    cli = cpp_cli()
    if cli is None:
        pytest.skip("the C++ `tetflow` CLI is not built")
    _, job, _, _ = finished
    out = tmp_path / "cpp.vtu"
    p = subprocess.run([str(cli), "get", job.job_id, str(out), "--server", server.address,
                        "--token-file", str(token_file)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    a, b = tetflow.meshdata.read(out), job.result()
    np.testing.assert_array_equal(a.tets, b.tets)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_allclose(a.points, b.points, rtol=1e-12, atol=1e-12)


def test_report_pngs_of_a_job(finished, grid, tmp_path):
    _, job, _, _ = finished
    paths = job.report(tmp_path / "coarse")  # from the events alone
    assert sorted(p.name for p in paths) == ["quality_histograms.png", "quality_per_step.png",
                                             "volume_drift.png"]
    for p in paths:
        assert p.read_bytes()[:4] == b"\x89PNG" and p.stat().st_size > 10_000
    fine = job.report(tmp_path / "fine", input_mesh=grid[3])  # per-tet histograms
    assert all(p.exists() for p in fine)


def test_wait_with_progress_bar(client, grid, capsys):
    j = client.submit(grid[3], **FAST)
    info = j.wait(progress=True)
    assert info.state == "SUCCEEDED"
    err = capsys.readouterr().err  # tqdm's bar, in percent of the job's work
    assert "100%" in err and "ETA" in err, err
    j.delete()


def test_jobs_lists_own_jobs_only(server, client, finished):
    _, job, _, _ = finished
    ids = [j.job_id for j in client.jobs()]
    assert job.job_id in ids
    assert job.job_id in [j.job_id for j in client.jobs(states=["SUCCEEDED"])]
    assert job.job_id not in [j.job_id for j in client.jobs(states=["FAILED"])]
    other = tetflow.Client(server.address, token=OTHER_TOKEN)
    assert job.job_id not in [j.job_id for j in other.jobs()]
    with pytest.raises(tetflow.NotFound):
        other.get(job.job_id)


def test_cancel_a_running_job(client):
    pts, tets, labels = meshes.cube_grid(n=6, jitter=0.2, seed=2)
    j = client.submit((pts, tets, labels), outer_iterations=1000, stop_when_stalled=False)
    for ev in j.events():
        if ev.kind == "step":
            break  # it is running
    t0 = time.time()
    j.cancel()
    with pytest.raises(tetflow.JobCancelled) as e:
        j.wait()
    assert time.time() - t0 < 30
    assert e.value.job.state == "CANCELLED"
    assert j.info().state == "CANCELLED"
    with pytest.raises(tetflow.FailedPrecondition):
        j.result()
    j.delete()
    with pytest.raises(tetflow.NotFound):
        j.info()


def test_bad_mesh_raises_with_the_servers_reason(client):
    pts, tets, labels = meshes.cube_grid(n=2)
    tets = tets.copy()
    tets[3, 2] = 999  # no such vertex
    with pytest.raises(tetflow.InvalidArgument) as e:
        client.submit((pts, tets, labels))
    assert "999" in e.value.reason or "range" in e.value.reason, e.value.reason
    assert "tet" in e.value.reason


def test_bad_mesh_file_raises_naming_the_line(client, tmp_path):
    f = tmp_path / "bad.mesh"
    f.write_text("MeshVersionFormatted 2\nDimension 3\nVertices\n2\n0 0 0 0\nnot-a-number 1 1 0\nEnd\n")
    with pytest.raises(tetflow.InvalidArgument) as e:
        client.submit(f)
    assert "bad.mesh" in e.value.reason, e.value.reason


def test_bad_options_raise_naming_the_option(client, grid):
    with pytest.raises(tetflow.InvalidArgument) as e:
        client.submit(grid[3], outer_iterations=0)
    assert "outer_iterations" in e.value.reason
    with pytest.raises(tetflow.InvalidArgument) as e:
        client.submit(grid[3], no_such_option=1)
    assert "no_such_option" in e.value.reason


def test_no_token_or_wrong_token_is_refused(server, grid):
    for token in (None, "wrong"):
        c = tetflow.Client(server.address, token=token)
        with pytest.raises(tetflow.Unauthenticated) as e:
            c.submit(grid[3], **FAST)
        assert e.value.reason
        with pytest.raises(tetflow.Unauthenticated):
            c.jobs()


def test_unreachable_server_raises_unavailable():
    c = tetflow.Client("127.0.0.1:1", retry_seconds=0.3)
    with pytest.raises(tetflow.Unavailable):
        c.jobs()


def test_options_are_described_by_the_server(client):
    opts = {o["name"]: o for o in client.options()}
    assert opts["outer_iterations"]["type"] == "int"
    assert opts["outer_iterations"]["min"] >= 1


def test_asyncio_client_watches_several_jobs(server, grid):
    from tetflow import aio

    async def run():
        async with aio.Client(server.address, token=TOKEN) as c:
            jobs = [await c.submit(grid[3], **FAST) for _ in range(2)]
            seen = {j.job_id: [] for j in jobs}

            async def watch(jid):
                async for ev in c.events(jid):
                    seen[jid].append(ev.sequence)
                return await c.get(jid)

            infos = await asyncio.gather(*(watch(j.job_id) for j in jobs))
            r = await c.result(jobs[0].job_id)
            for j in jobs:
                await c.delete(j.job_id)
            return infos, seen, r

    infos, seen, r = asyncio.run(run())
    assert [i.state for i in infos] == ["SUCCEEDED", "SUCCEEDED"]
    for seqs in seen.values():
        assert seqs == list(range(1, len(seqs) + 1))
    assert r.points.shape[1] == 3 and len(r.labels) == len(r.tets) > 0


@pytest.fixture(scope="module")
def tls_server(server, tmp_path_factory):
    """A second server with TLS (a self-signed certificate for 127.0.0.1) and the same tokens."""
    import shutil
    from conftest import Server
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed: cannot make a test certificate")
    d = tmp_path_factory.mktemp("tls")
    key, cert = d / "key.pem", d / "cert.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2",
                    "-subj", "/CN=localhost", "-addext", "subjectAltName=IP:127.0.0.1,DNS:localhost",
                    "-keyout", str(key), "-out", str(cert)], check=True, capture_output=True)
    (d / "data").mkdir()
    s = Server(server.binary, d / "data", server.tokens)
    s.extra_args = ["--tls_cert", str(cert), "--tls_key", str(key)]
    s.start()
    s.cert = cert
    yield s
    s.stop()


def test_tls_with_the_servers_ca(tls_server, grid, tmp_path):
    c = tetflow.Client(tls_server.address, token=TOKEN, tls=str(tls_server.cert))
    j = c.submit(grid[3], **FAST)
    assert j.wait().state == "SUCCEEDED"
    assert len(j.result().tets) > 0
    plain = tetflow.Client(tls_server.address, token=TOKEN, retry_seconds=0.5)
    with pytest.raises(tetflow.Unavailable):  # plaintext to a TLS port: no connection
        plain.jobs()
    cli = cpp_cli()
    if cli is not None:
        tok = tmp_path / "tok"
        tok.write_text(TOKEN)
        p = subprocess.run([str(cli), "list", "--server", tls_server.address, "--token-file",
                            str(tok), "--tls-ca", str(tls_server.cert), "--json"],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 0, p.stderr
        assert j.job_id in p.stdout


def test_watch_resumes_across_a_server_restart(server, tmp_path):
    """SIGTERM the server mid-watch, start it again on the same port and data: the iterator
    reconnects by sequence; no event is lost or repeated."""
    import threading
    from conftest import Server
    (tmp_path / "data").mkdir()
    s = Server(server.binary, tmp_path / "data", server.tokens)
    s.start()
    try:
        c = tetflow.Client(s.address, token=TOKEN, retry_seconds=30)
        # Big enough that 1000 rounds outlast the restart and the cancel: on n=5 the faster
        # engine finished the resumed job before the cancel reached it (SUCCEEDED).
        pts, tets, labels = meshes.cube_grid(n=12, jitter=0.2, seed=4)
        job = c.submit((pts, tets, labels), outer_iterations=1000, stop_when_stalled=False)
        seen, restarted = [], threading.Event()

        def restart():
            address = s.address
            s.stop()  # watchers get UNAVAILABLE; the running job is stored QUEUED again
            time.sleep(0.3)
            s.start(listen=address)
            restarted.set()

        t = None
        for ev in job.events():
            seen.append(ev)
            if ev.kind == "step" and t is None:
                t = threading.Thread(target=restart)
                t.start()
            if ev.kind == "step" and ev.attempt >= 2:
                job.cancel()  # running again after the restart: enough
        t.join()
        assert restarted.is_set()
        assert [e.sequence for e in seen] == list(range(1, len(seen) + 1))
        assert any(e.kind == "step" and e.attempt >= 2 for e in seen)
        assert seen[-1].kind == "state" and seen[-1].state == "CANCELLED"
    finally:
        s.stop()


def test_dashboard_example_shows_the_jobs(server, finished, token_file):
    _, job, _, _ = finished
    ex = pathlib.Path(__file__).resolve().parent.parent / "examples" / "dashboard.py"
    p = subprocess.run([sys.executable, str(ex), "--server", server.address, "--token-file",
                        str(token_file), "--all", "--once"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert job.job_id[:14] in p.stdout and "SUCCEEDED" in p.stdout
