"""``python3 -m tetflow VERB ...``: the remote verbs of the C++ ``tetflow`` command line, plus
``report``. Output and exit codes match the C++ CLI (client/cpp/cli/command.h)."""
from __future__ import annotations

import argparse
import json
import os
import sys

from . import convert, errors

# Exit codes, as client/cpp/cli/command.h.
OK, USAGE, BAD_INPUT, IO_ERROR, SERVER_ERROR, JOB_FAILED, JOB_CANCELLED, INTERNAL = 0, 2, 3, 4, 5, 6, 7, 10


def _connect(a):
    from .client import Client, read_token_file
    address = a.server or os.environ.get("TETFLOW_SERVER")
    if not address:
        raise SystemExit(_fail(a.verb, "no server: give --server HOST:PORT (or set TETFLOW_SERVER)",
                               USAGE))
    token = None
    if a.token_file:
        try:
            token = read_token_file(a.token_file)
        except OSError as e:
            raise SystemExit(_fail(a.verb, "--token-file %s: %s" % (a.token_file, e.strerror), IO_ERROR))
    elif os.environ.get("TETFLOW_TOKEN"):
        token = os.environ["TETFLOW_TOKEN"].strip()
    tls = a.tls_ca if a.tls_ca else (True if a.tls else None)
    return Client(address, token=token, tls=tls, timeout=a.deadline, retry_seconds=a.retry_seconds)


def _fail(verb, msg, code):
    print("tetflow %s: %s" % (verb, msg), file=sys.stderr)
    return code


def _error_code(e: errors.TetflowError) -> int:
    if isinstance(e, errors.JobFailed):
        return JOB_FAILED
    if isinstance(e, errors.JobCancelled):
        return JOB_CANCELLED
    if isinstance(e, (errors.InvalidArgument, errors.NotFound, errors.FailedPrecondition)):
        return BAD_INPUT
    return SERVER_ERROR


def _engine_options(extra, sets):
    """`--set name=value` and leftover `--name value` / `--name=value` flags -> options."""
    opts = {}
    for s in sets or []:
        if "=" not in s or s.startswith("="):
            raise ValueError("--set needs NAME=VALUE, not '%s'" % s)
        k, v = s.split("=", 1)
        opts[k.replace("-", "_")] = v
    i = 0
    while i < len(extra):
        f = extra[i]
        if not f.startswith("--") or len(f) <= 2:
            raise ValueError("unexpected argument '%s'" % f)
        if "=" in f:
            k, v = f[2:].split("=", 1)
        elif i + 1 < len(extra) and not extra[i + 1].startswith("--"):
            k, v = f[2:], extra[i + 1]
            i += 1
        else:
            k, v = f[2:], "true"
        opts[k.replace("-", "_")] = v
        i += 1
    return opts


def _print_event(ev, as_json):
    if as_json:
        print(json.dumps(ev.to_json()), flush=True)
    elif ev.kind == "step":
        print(convert.one_line(ev), flush=True)
    else:
        print("# %s%s%s" % (ev.state, ": " if ev.reason else "", ev.reason), flush=True)


def _watch(client, job_id, as_json, after=0, improve=False, quiet=False):
    """Prints the job's events (``improve``: only the steps, as the local `improve`)."""
    from .client import raise_for_state
    bar = None
    if not quiet and not (as_json and not improve) and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=100, unit="%", file=sys.stderr, leave=False,
                   bar_format="{percentage:3.0f}%|{bar}| {postfix}")
    try:
        for ev in client.events(job_id, after):
            if bar is not None:
                bar.clear()
            if not improve:
                _print_event(ev, as_json)
            elif ev.kind == "step":
                print(json.dumps(convert.step_json(ev)) if as_json else convert.one_line(ev),
                      flush=True)
            if bar is not None and ev.kind == "step":
                bar.update(max(0.0, 100.0 * ev.progress - bar.n))
                bar.set_postfix_str("ETA %s  %s it %d Qmin %.3f" % (
                    _duration(ev.remaining_seconds), ev.step, ev.iteration,
                    (ev.stats or {}).get("Q_min", 0)))
    finally:
        if bar is not None:
            bar.close()
    info = client.get(job_id)
    raise_for_state(info)
    return info


def _duration(seconds: float) -> str:
    t = int(round(seconds))
    return "%dm%02ds" % (t // 60, t % 60) if t >= 60 else "%ds" % t


def _job_line(j) -> str:
    q = ""
    if j.initial_stats and j.final_stats:
        q = "Qmin %.4f -> %.4f" % (j.initial_stats["Q_min"], j.final_stats["Q_min"])
    elif j.initial_stats:
        q = "Qmin %.4f" % j.initial_stats["Q_min"]
    where = "%s it %d" % (j.current_step, j.current_iteration) if j.state == "RUNNING" else ""
    created = j.create_time.strftime("%Y-%m-%dT%H:%M:%SZ") if j.create_time else ""
    return "%-34s %-10s %-24s %-20s %-26s %s" % (j.job_id, j.state, j.name, created, where, q)


def _job_json(j) -> dict:
    d = {k: v for k, v in j.__dict__.items() if k != "raw"}
    for k in ("create_time", "start_time", "end_time"):
        d[k] = d[k].isoformat() if d[k] else ""
    for k in ("initial_stats", "final_stats"):
        if d[k]:
            d[k] = {kk: vv for kk, vv in d[k].items() if kk != "dihedral_histogram"}
    return d


def cmd_submit(a, extra):
    if not os.access(a.file, os.R_OK):
        return _fail("submit", "%s: cannot read" % a.file, IO_ERROR)
    c = _connect(a)
    job = c.submit(a.file, name=a.name or "", format=a.format, request_id=a.request_id,
                   options=_engine_options(extra, a.set))
    print(json.dumps(_job_json(job._info)) if a.json else job.job_id, flush=True)
    if a.watch:
        _watch(c, job.job_id, a.json)
    return OK


def cmd_watch(a, extra):
    c = _connect(a)
    _watch(c, a.job, a.json, a.after)
    return OK


def cmd_get(a, extra):
    c = _connect(a)
    if a.out is None:
        j = c.get(a.job)
        if a.json:
            print(json.dumps(_job_json(j), indent=1))
        else:
            print(_job_line(j))
            if j.error:
                print("error: " + j.error)
        return OK
    c.job(a.job).result(a.out, format=a.out_format, binary=a.binary)
    print("tetflow get: wrote %s" % a.out, file=sys.stderr)
    return OK


def cmd_cancel(a, extra):
    c = _connect(a)
    j = c.cancel(a.job)
    if a.wait and not j.done:
        for _ in c.events(a.job, j.last_sequence):
            pass
        j = c.get(a.job)
    print(json.dumps(_job_json(j)) if a.json else "%s %s" % (j.job_id, j.state))
    return OK


def cmd_list(a, extra):
    c = _connect(a)
    states = [s.strip().upper() for s in a.state.split(",") if s.strip()] if a.state else None
    for s in states or []:
        if s not in convert.STATE_NUMBERS or s == "UNSPECIFIED":
            return _fail("list", "unknown job state '%s'" % s, BAD_INPUT)
    for job in c.jobs(states):
        print(json.dumps(_job_json(job._info)) if a.json else _job_line(job._info))
    return OK


def cmd_delete(a, extra):
    c = _connect(a)
    rc = OK
    for j in a.jobs:
        try:
            c.delete(j)
        except errors.TetflowError as e:
            rc = _fail("delete", "server: %s" % e, _error_code(e))
    return rc


def cmd_improve(a, extra):
    if not os.access(a.input, os.R_OK):
        return _fail("improve", "%s: cannot read" % a.input, IO_ERROR)
    c = _connect(a)
    job = c.submit(a.input, name=a.name or "", format=a.format, options=_engine_options(extra, a.set))
    if not a.quiet:
        print("tetflow improve: job %s on %s" % (job.job_id, c.address), file=sys.stderr)
    info = _watch(c, job.job_id, a.json, improve=True, quiet=a.quiet)
    job.result(a.output, format=a.out_format, binary=a.binary)
    if not a.quiet:
        steps = [e for e in c.events(job.job_id) if e.kind == "step"]
        s = info.final_stats or {}
        print("tetflow: wrote %s (%d vertices, %d tets, %d steps in %d rounds)"
              % (a.output, s.get("vertices", 0), s.get("tets", 0), len(steps),
                 max([e.iteration for e in steps] or [0])), file=sys.stderr)
    if not a.keep:
        job.delete()
    return OK


def cmd_report(a, extra):
    from . import report
    if a.job:
        c = _connect(a)
        paths = c.job(a.job).report(a.out, input_mesh=a.input)
    else:
        if not (a.before and a.after):
            return _fail("report", "give JOB (with --server) or --before FILE --after FILE", USAGE)
        paths = report.report_from_meshes(a.before, a.after, a.out)
    for p in paths:
        print(p)
    return OK


def _parser():
    conn = argparse.ArgumentParser(add_help=False)
    g = conn.add_argument_group("connection")
    g.add_argument("--server", help="HOST:PORT (or env TETFLOW_SERVER)")
    g.add_argument("--token-file", help="file with the bearer token (or env TETFLOW_TOKEN)")
    g.add_argument("--tls", action="store_true", help="TLS with the system roots")
    g.add_argument("--tls-ca", help="TLS trusting this CA (PEM file)")
    g.add_argument("--deadline", type=float, default=60.0, help="seconds per call")
    g.add_argument("--retry-seconds", type=float, default=30.0, help="UNAVAILABLE retry budget")
    g.add_argument("--json", action="store_true", help="machine-readable output")

    p = argparse.ArgumentParser(prog="python3 -m tetflow",
                                description="tetflow client: improve segmented tet meshes on a server")
    sub = p.add_subparsers(dest="verb", required=True)
    opt_help = "engine options: --set NAME=VALUE, or --NAME VALUE for any option the server knows"

    s = sub.add_parser("submit", parents=[conn], help="send a mesh as a new job; prints the job id",
                       epilog=opt_help)
    s.add_argument("file")
    s.add_argument("--name")
    s.add_argument("--request-id")
    s.add_argument("--format")
    s.add_argument("--watch", action="store_true")
    s.add_argument("--set", action="append")
    s.set_defaults(fn=cmd_submit)

    s = sub.add_parser("watch", parents=[conn], help="follow a job, one line per step")
    s.add_argument("job")
    s.add_argument("--after", type=int, default=0)
    s.set_defaults(fn=cmd_watch)

    s = sub.add_parser("get", parents=[conn], help="write a job's result to OUT, or show the job")
    s.add_argument("job")
    s.add_argument("out", nargs="?")
    s.add_argument("--out-format")
    s.add_argument("--binary", action="store_true")
    s.set_defaults(fn=cmd_get)

    s = sub.add_parser("cancel", parents=[conn], help="cancel a queued or running job")
    s.add_argument("job")
    s.add_argument("--wait", action="store_true")
    s.set_defaults(fn=cmd_cancel)

    s = sub.add_parser("list", parents=[conn], help="list the jobs")
    s.add_argument("--state", help="e.g. RUNNING,QUEUED")
    s.set_defaults(fn=cmd_list)

    s = sub.add_parser("delete", parents=[conn], help="delete jobs")
    s.add_argument("jobs", nargs="+")
    s.set_defaults(fn=cmd_delete)

    for name in ("improve", "improve-remote"):
        s = sub.add_parser(name, parents=[conn], help="submit, watch and fetch in one go",
                           epilog=opt_help)
        s.add_argument("input")
        s.add_argument("output")
        s.add_argument("--name")
        s.add_argument("--format")
        s.add_argument("--out-format")
        s.add_argument("--binary", action="store_true")
        s.add_argument("--keep", action="store_true", help="keep the job on the server")
        s.add_argument("--quiet", action="store_true", help="no progress on stderr")
        s.add_argument("--set", action="append")
        s.set_defaults(fn=cmd_improve)

    s = sub.add_parser("report", parents=[conn],
                       help="PNG plots of a finished job, or of two mesh files")
    s.add_argument("job", nargs="?")
    s.add_argument("--before", help="mesh file before (without JOB)")
    s.add_argument("--after", help="mesh file after (without JOB)")
    s.add_argument("--input", help="with JOB: the input mesh file, for fine histograms")
    s.add_argument("--out", default="tetflow-report", help="output directory")
    s.set_defaults(fn=cmd_report)
    return p


OPEN_VERBS = {"submit", "improve", "improve-remote"}  # verbs that take engine options


def main(argv=None) -> int:
    p = _parser()
    args, extra = p.parse_known_args(argv)
    if extra and args.verb not in OPEN_VERBS:
        p.error("unrecognized arguments: %s" % " ".join(extra))
    try:
        return args.fn(args, extra)
    except ValueError as e:
        return _fail(args.verb, str(e), USAGE)
    except errors.JobError as e:
        return _fail(args.verb, e.reason, _error_code(e))
    except errors.TetflowError as e:
        who = "server unreachable" if isinstance(e, errors.Unavailable) else "server"
        return _fail(args.verb, "%s: %s: %s" % (who, e.code.name if e.code else "ERROR", e.reason),
                     _error_code(e))
    except FileNotFoundError as e:
        return _fail(args.verb, str(e), IO_ERROR)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
