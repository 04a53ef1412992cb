#!/usr/bin/python3
"""A live terminal dashboard of a tetflow server: every queued or running job, its progress and
its latest quality figures, refreshed as events stream in (asyncio: one watch per job).

    /usr/bin/python3 client/python/examples/dashboard.py --server HOST:PORT [--token-file F]
        [--interval 2] [--all] [--once]

New jobs are picked up by polling the job list every --interval seconds; each job's events come
from its own WatchJob stream. --all also shows finished jobs; --once prints one table and exits.
Ctrl-C quits.
"""
import argparse
import asyncio
import datetime
import os
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))  # run from the repo

import tetflow  # noqa: E402
from tetflow import aio  # noqa: E402

STEPS = ["curve_fairing", "curve_regularization", "patch_fairing", "patch_regularization",
         "interior_smoothing", "topology"]


class Row:
    def __init__(self, info):
        self.info = info
        self.step = info.current_step or ""
        self.iteration = info.current_iteration
        self.q_min0 = (info.initial_stats or {}).get("Q_min")
        self.q_min = (info.final_stats or info.initial_stats or {}).get("Q_min")
        self.dih = None
        self.elapsed = 0.0
        self.outer = int(info.options.get("outer_iterations", 0) or 0) or 6

    def apply(self, ev):
        if ev.kind == "state":
            self.info.state = ev.state
            if ev.error:
                self.info.error = ev.error
            return
        s = ev.stats or {}
        self.step, self.iteration, self.elapsed = ev.step, ev.iteration, ev.elapsed_seconds
        if ev.step == "input":
            self.q_min0 = s.get("Q_min")
        self.q_min = s.get("Q_min")
        self.dih = (s.get("dihedral_min"), s.get("dihedral_max"))

    def fraction(self):
        if self.info.state == "SUCCEEDED" or self.step == "final":
            return 1.0
        if not self.step or self.step == "input":
            return 0.0
        k = STEPS.index(self.step) + 1 if self.step in STEPS else 6
        return min(0.99, (max(1, self.iteration) - 1 + k / 6) / self.outer)


def bar(f, width=20):
    n = int(round(f * width))
    return "█" * n + "·" * (width - n)


def render(rows, address):
    now = datetime.datetime.now().strftime("%H:%M:%S")
    out = ["\x1b[H\x1b[2J" if sys.stdout.isatty() else "",
           "tetflow dashboard  %s  %s  (%d jobs)\n" % (address, now, len(rows)),
           "%-14s %-18s %-10s %-22s %-24s %-17s %-13s %6s\n" % (
               "job", "name", "state", "progress", "step", "Q min", "dihedral", "time")]
    for r in rows.values():  # jobs seen finishing stay, so their outcome can be read
        q = ("%.3f → %.3f" % (r.q_min0, r.q_min)) if r.q_min0 is not None and r.q_min is not None \
            else ""
        d = "%.1f–%.1f" % r.dih if r.dih and None not in r.dih else ""
        out.append("%-14s %-18.18s %-10s %s %3d%% %-24s %-17s %-13s %5.1fs\n" % (
            r.info.job_id[:14], r.info.name, r.info.state, bar(r.fraction()),
            int(100 * r.fraction()), ("%s #%d" % (r.step, r.iteration)) if r.step else "", q, d,
            r.elapsed))
        if r.info.error:
            out.append("    └ %s\n" % r.info.error[:100])
    sys.stdout.write("".join(out))
    sys.stdout.flush()


async def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--server", default=os.environ.get("TETFLOW_SERVER", "127.0.0.1:50051"))
    ap.add_argument("--token-file")
    ap.add_argument("--interval", type=float, default=2.0)
    ap.add_argument("--all", action="store_true", help="also show finished jobs")
    ap.add_argument("--once", action="store_true", help="print one table and exit")
    a = ap.parse_args()
    token = (pathlib.Path(a.token_file).read_text().strip() if a.token_file
             else os.environ.get("TETFLOW_TOKEN"))
    rows, watchers = {}, {}
    changed = asyncio.Event()

    async with aio.Client(a.server, token=token) as c:
        async def watch(job_id, after):
            try:
                async for ev in c.events(job_id, after):
                    rows[job_id].apply(ev)
                    changed.set()
            except tetflow.TetflowError as e:
                rows[job_id].info.error = "watch: %s" % e.reason
                changed.set()

        while True:
            states = None if a.all else ["QUEUED", "RUNNING"]
            try:
                infos = await c.jobs(states)
            except tetflow.TetflowError as e:
                print("tetflow dashboard: %s" % e, file=sys.stderr)
                return 5
            for info in infos:
                if info.job_id not in rows:
                    rows[info.job_id] = Row(info)
                    if not info.done:  # replay this job's events to fill in its figures
                        watchers[info.job_id] = asyncio.ensure_future(watch(info.job_id, 0))
            render(rows, a.server)
            if a.once:
                for w in watchers.values():
                    w.cancel()
                return 0
            try:
                await asyncio.wait_for(changed.wait(), timeout=a.interval)
            except asyncio.TimeoutError:
                pass
            changed.clear()


if __name__ == "__main__":
    try:
        sys.exit(asyncio.run(main()))
    except KeyboardInterrupt:
        sys.exit(0)
