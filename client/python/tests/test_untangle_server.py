"""Tangled input through a real tetflow-server (issue 17): refused at submit with the reason and
the option that repairs it; with untangle=True the job untangles it (no inverted tet, every
label kept with its volume), reporting the inverted count as it falls; a cancel of a running
untangle job ends it CANCELLED (whether it lands in the untangling or after it: the job is
polled, not timed; a cancel within the untangling itself is tested in
tests/core/untangle_test.cc). Every wait has a deadline (the job is polled, the watch runs in a
thread that is joined with a timeout)."""
import threading
import time

import numpy as np
import pytest

import meshes
import tetflow

N = 4  # grid cells per side: the box is [0, N]^3, labels 1 | 2 at x = N/2
WAIT_SECONDS = 120


def idx(i, j, k):
    return (i * (N + 1) + j) * (N + 1) + k


def signed_volumes(pts, tets):
    p = pts[tets]
    return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6


def label_volumes(pts, tets, labels):
    v = signed_volumes(pts, tets)
    return {int(l): float(v[labels == l].sum()) for l in np.unique(labels)}


def push(pts, tets, v):
    """Pushes vertex v through the face opposite it in its first tet, to 30 % of its distance
    beyond that face's plane (as a bad smoother leaves it)."""
    t = tets[np.nonzero((tets == v).any(axis=1))[0][0]]
    a, b, c = [pts[w] for w in t if w != v]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    pts[v] = pts[v] - 1.3 * np.dot(pts[v] - a, n) * n


@pytest.fixture(scope="module")
def meshes_before_and_after():
    pts, tets, labels = meshes.cube_grid(n=N, jitter=0.1, seed=3)
    # The material interface flat (x = N/2): a vertex pushed off a randomly jittered interface
    # cannot be put back where it was (its neighbours do not say where that was); the untangler's
    # handling of curved interfaces is measured in tests/core/untangle_test.cc.
    pts[np.round(pts[:, 0]) == N // 2, 0] = N / 2
    assert (signed_volumes(pts, tets) > 0).all()
    tangled = pts.copy()
    # Two interior vertices (one per label) and one on the material interface x = 2, no two in
    # one tet.
    for v in (idx(1, 1, 1), idx(3, 1, 3), idx(2, 3, 2)):
        push(tangled, tets, v)
    assert (signed_volumes(tangled, tets) <= 0).sum() >= 3
    return pts, tangled, tets, labels


def wait_terminal(job, seconds=WAIT_SECONDS):
    """Polls the job (each call has the client's deadline) until it is terminal; cancels it and
    fails the test past `seconds`."""
    deadline = time.time() + seconds
    while time.time() < deadline:
        info = job.info()
        if info.state in ("SUCCEEDED", "FAILED", "CANCELLED"):
            return info
        time.sleep(0.2)
    job.cancel()
    pytest.fail("job %s not finished after %ss" % (job.job_id, seconds))


def all_events(job, seconds=60):
    """The job's events (it is terminal, so the watch ends at the terminal event), read in a
    thread joined with a timeout."""
    out, done = [], threading.Event()

    def read():
        for ev in job.events():
            out.append(ev)
        done.set()

    threading.Thread(target=read, daemon=True).start()
    assert done.wait(seconds), "the watch of a finished job did not end within %ss" % seconds
    return out


def test_tangled_mesh_is_refused_naming_the_tangle_and_the_option(client, meshes_before_and_after):
    _, tangled, tets, labels = meshes_before_and_after
    with pytest.raises(tetflow.InvalidArgument) as e:
        client.submit((tangled, tets, labels), outer_iterations=1)
    reason = e.value.reason
    assert "tangled" in reason, reason
    assert "inverted" in reason, reason
    assert "untangle=true" in reason, reason


def test_tangled_mesh_is_untangled_with_the_option(client, meshes_before_and_after):
    pts, tangled, tets, labels = meshes_before_and_after
    job = client.submit((tangled, tets, labels), untangle=True, outer_iterations=1)
    info = wait_terminal(job)
    assert info.state == "SUCCEEDED", (info.state, info.error)
    steps = [e for e in all_events(job) if e.kind == "step"]
    untangle = [e for e in steps if e.step.startswith("untangle")]
    assert untangle, [e.step for e in steps]
    assert untangle[0].counters["inverted"] >= 3
    assert untangle[-1].counters["inverted"] == 0
    assert untangle[-1].counters["folded_faces"] == 0
    assert untangle[-1].counters["moved_corners"] == 0
    assert steps.index(untangle[-1]) < [e.step for e in steps].index("input")

    r = job.result()
    assert r.points.shape == pts.shape
    vol = signed_volumes(r.points, r.tets)
    assert (vol > 0).all(), "%d inverted tets in the result" % (vol <= 0).sum()
    # No overlap left: positive tets that fill the box exactly once (its faces are flat, so
    # their vertices stay on them).
    assert vol.sum() == pytest.approx(N ** 3, rel=1e-9)
    # Labels kept, each with the volume it had before the mesh was tangled.
    before = label_volumes(pts, tets, labels)
    after = label_volumes(r.points, r.tets, r.labels)
    assert set(after) == set(before)
    for l, v in before.items():
        assert after[l] == pytest.approx(v, rel=2e-3), (l, after[l], v)


def test_cancel_of_a_running_untangle_job_ends_cancelled(client, meshes_before_and_after):
    _, tangled, tets, labels = meshes_before_and_after
    job = client.submit((tangled, tets, labels), untangle=True, outer_iterations=1000,
                        stop_when_stalled=False)
    deadline = time.time() + WAIT_SECONDS
    while job.info().state == "QUEUED" and time.time() < deadline:
        time.sleep(0.05)
    job.cancel()
    info = wait_terminal(job)
    assert info.state == "CANCELLED", (info.state, info.error)
    with pytest.raises(tetflow.FailedPrecondition):
        job.result()
    job.delete()
