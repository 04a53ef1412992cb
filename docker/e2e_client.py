"""The client half of docker/test-image: drives a tetflow server in a container through the
Python client (client/python, package ``tetflow``) from the host, and checks what comes back.

    python3 docker/e2e_client.py before-kill  ADDR TOKEN_FILE STATE_JSON INPUT_A INPUT_B
    python3 docker/e2e_client.py after-restart ADDR TOKEN_FILE STATE_JSON

before-kill: auth (no token -> UNAUTHENTICATED, token -> server info); submits job A (INPUT_A),
watches it to the end, fetches the result as arrays and as a .mesh file and checks it: SUCCEEDED,
no inverted tet (server statistics and recomputed from the fetched arrays), the same set of
material labels as the input, per-label tet counts consistent. Then submits job B (INPUT_B, a
longer one) and job C (queued behind B, the server runs one job at a time) and returns as soon
as the server has accepted them (state JSON written), so the caller kills the container while
B runs and C waits.

after-restart: all three jobs must still be listed; A still SUCCEEDED with the same result; B
and C are watched to a terminal state and must SUCCEED (B re-queued and run again by the
restarted server) with the same checks. Exits non-zero with a message on the first failure.
"""
import json
import pathlib
import sys
import time

import numpy as np

import tetflow
from tetflow import quality


def fail(msg):
    print("e2e_client: FAIL: " + msg, file=sys.stderr)
    sys.exit(1)


def log(msg):
    print("  " + msg, flush=True)


def check_result(client, job_id, want_labels, tag):
    job = client.job(job_id)
    info = job.info()
    if info.state != "SUCCEEDED":
        fail("%s: job %s is %s (%s)" % (tag, job_id, info.state, info.error))
    header, arrays = client.fetch(job_id)
    points, tets, labels = arrays
    if len(tets) == 0 or len(points) == 0:
        fail("%s: empty result" % tag)
    fs = header.final_stats
    if fs.inverted != 0:
        fail("%s: server reports %d inverted tets" % (tag, fs.inverted))
    vol = quality.signed_volumes(points, tets)
    sign = quality.orientation_sign(vol)
    bad = int(np.count_nonzero(vol * sign <= 0))
    if bad:
        fail("%s: %d inverted/flat tets in the fetched arrays" % (tag, bad))
    got = sorted(set(int(x) for x in np.unique(labels)))
    if got != want_labels:
        fail("%s: labels %s, input had %s" % (tag, got, want_labels))
    per = {int(k): v.tets for k, v in fs.per_label.items()}
    if sorted(per) != want_labels or sum(per.values()) != len(tets):
        fail("%s: per-label statistics %s inconsistent with %d tets" % (tag, per, len(tets)))
    log("%s: job %s SUCCEEDED: %d vertices, %d tets, labels %s, inverted 0, Q_min %.3f "
        "(input %.3f), dihedral %.1f..%.1f deg" % (
            tag, job_id, len(points), len(tets), got, fs.q_min, info_initial_qmin(client, job_id),
            fs.dihedral_min, fs.dihedral_max))
    return len(points), len(tets)


def info_initial_qmin(client, job_id):
    return client.get(job_id).raw.initial_stats.q_min


def input_labels(client, job_id):
    """The input's labels, from the server's statistics of the input (initial_stats)."""
    return sorted(int(k) for k in client.get(job_id).raw.initial_stats.per_label)


def file_labels(path):
    """The input file's labels read on the host (meshio), when meshio is installed."""
    try:
        from tetflow import meshdata
        return sorted(set(int(x) for x in np.unique(meshdata.read(path).labels)))
    except Exception as e:  # noqa: BLE001 - meshio missing or unable: the server's view is used
        log("(labels of %s not read on the host: %s)" % (path, e))
        return None


def before_kill(addr, token_file, state_file, input_a, input_b):
    token = pathlib.Path(token_file).read_text().split()[0]
    # auth: without a token every Tetflow call is refused
    try:
        tetflow.Client(addr, retry_seconds=20).server_info()
        fail("a call without a token was accepted")
    except tetflow.Unauthenticated:
        log("no token: UNAUTHENTICATED, as it should")
    c = tetflow.Client(addr, token=token, retry_seconds=30)
    si = c.server_info()
    log("server %s, auth_required=%s, formats %s" % (si.version, si.auth_required,
                                                     ",".join(si.formats)))
    t = time.monotonic()
    a = c.submit(input_a, name="docker-test A", outer_iterations=1)
    log("submitted A: %s" % a.job_id)
    steps = []
    a.wait(on_event=lambda ev: steps.append(ev.step if ev.kind == "step" else ev.state))
    log("watched A to the end in %.1f s: %s" % (time.monotonic() - t, " ".join(map(str, steps))))
    want = file_labels(input_a)
    server_view = input_labels(c, a.job_id)
    if want is not None and want != server_view:
        fail("server saw labels %s, the input file has %s" % (server_view, want))
    want = want or server_view
    nv, nt = check_result(c, a.job_id, want, "A")
    out = pathlib.Path(state_file).with_name("result-A.mesh")
    a.result(str(out))
    if out.stat().st_size == 0:
        fail("fetched result file is empty")
    log("fetched A as %s (%d bytes)" % (out.name, out.stat().st_size))

    # B runs for a while (max_running is 1), C waits behind it: the kill hits both
    b = c.submit(input_b, name="docker-test B", outer_iterations=2)
    cj = c.submit(input_a, name="docker-test C", outer_iterations=1)
    states = {"B": b.info().state, "C": cj.info().state}
    log("submitted B: %s (%s), C: %s (%s); the container is killed next" % (
        b.job_id, states["B"], cj.job_id, states["C"]))
    json.dump({"A": a.job_id, "A_vertices": nv, "A_tets": nt, "B": b.job_id, "C": cj.job_id,
               "labels": want, "states_at_kill": states}, open(state_file, "w"))


def after_restart(addr, token_file, state_file):
    token = pathlib.Path(token_file).read_text().split()[0]
    st = json.load(open(state_file))
    c = tetflow.Client(addr, token=token, retry_seconds=60)
    listed = {j.job_id: j.info().state for j in c.jobs()}
    log("after restart the server lists %s" % listed)
    for k in ("A", "B", "C"):
        if st[k] not in listed:
            fail("job %s (%s) was lost across the restart" % (k, st[k]))
    nv, nt = check_result(c, st["A"], st["labels"], "A after restart")
    if (nv, nt) != (st["A_vertices"], st["A_tets"]):
        fail("A's result changed across the restart: %s -> %s" % ((st["A_vertices"], st["A_tets"]),
                                                                   (nv, nt)))
    for k in ("B", "C"):
        t = time.monotonic()
        info = c.job(st[k]).wait(check=False)
        was = st["states_at_kill"][k]
        log("%s (%s when the kill came) ended %s %.1f s later, attempts %d%s" % (
            k, was, info.state, time.monotonic() - t, info.attempts,
            " (re-queued and run again)" if info.attempts > 1 else ""))
        check_result(c, st[k], st["labels"], k + " after restart")


if __name__ == "__main__":
    if len(sys.argv) >= 7 and sys.argv[1] == "before-kill":
        before_kill(*sys.argv[2:7])
    elif len(sys.argv) >= 5 and sys.argv[1] == "after-restart":
        after_restart(*sys.argv[2:5])
    else:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
