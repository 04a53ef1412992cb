"""``tetflow report``: PNG plots of what a job did to a mesh.

* ``quality_histograms.png`` — Liu-Joe Q and dihedral-angle histograms, before vs after (as the
  paper's Fig. 10), log counts so the few slivers stay visible.
* ``quality_per_step.png`` — min / mean Q and the dihedral extremes after every step of the run
  (from the job's events; only for a job).
* ``volume_drift.png`` — relative volume change per label.

Inputs are either two meshes (per-tet values measured with numpy, fine bins) or the statistics
records the server streams (its 5 Q bins and 1-degree dihedral histogram).
"""
from __future__ import annotations

import dataclasses
import pathlib
from typing import Dict, List, Optional, Sequence

import numpy as np

Q_BIN_EDGES_COARSE = np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])


@dataclasses.dataclass
class Snapshot:
    """Quality distribution of one mesh: histogram counts over fixed bin edges."""
    name: str
    q_edges: np.ndarray
    q_counts: np.ndarray
    dih_edges: np.ndarray
    dih_counts: np.ndarray
    label_volumes: Dict[int, float]
    q_min: float
    dihedral_min: float
    dihedral_max: float
    tets: int


def snapshot_from_arrays(name, points, tets, labels, q_bins: int = 50) -> Snapshot:
    from . import quality
    q = quality.liu_joe_q(points, tets)
    d = quality.dihedral_angles(points, tets)
    q_edges = np.linspace(0.0, 1.0, q_bins + 1)
    qc, _ = np.histogram(np.clip(q, 0.0, 1.0), bins=q_edges)  # Q < 0 (inverted) in the first bin
    d_edges = np.arange(0.0, 181.0, 1.0)
    dc, _ = np.histogram(d.ravel(), bins=d_edges)
    return Snapshot(name, q_edges, qc, d_edges, dc, quality.label_volumes(points, tets, labels),
                    float(q.min()) if len(q) else 0.0, float(d.min()) if len(d) else 0.0,
                    float(d.max()) if len(d) else 0.0, int(len(tets)))


def snapshot_from_stats(name, stats: dict) -> Snapshot:
    """From a statistics record (dict with the keys of ``tetflow stats --json``)."""
    hist = np.asarray(stats.get("dihedral_histogram") or [], dtype=float)
    if hist.size == 0:
        hist = np.zeros(180)
    d_edges = np.linspace(0.0, 180.0, hist.size + 1)
    lv = {int(k): float(v) for k, v in (stats.get("label_volumes") or {}).items()}
    return Snapshot(name, Q_BIN_EDGES_COARSE, np.asarray(stats.get("Q_bins", [0] * 5), dtype=float),
                    d_edges, hist, lv, float(stats.get("Q_min", 0.0)),
                    float(stats.get("dihedral_min", 0.0)), float(stats.get("dihedral_max", 0.0)),
                    int(stats.get("tets", 0)))


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


BEFORE_STYLE = dict(color="#9a9a9a", alpha=0.55)
AFTER_COLOR = "#1f6fb4"


def _hist(ax, edges, before, after, before_name, after_name, xlabel, unit_fmt):
    widths = np.diff(edges)
    ax.bar(edges[:-1], before, width=widths, align="edge", label=before_name, **BEFORE_STYLE)
    ax.bar(edges[:-1], after, width=widths, align="edge", color=AFTER_COLOR, alpha=0.35)
    ax.step(edges, np.append(after, after[-1] if len(after) else 0), where="post",
            color=AFTER_COLOR, lw=1.4, label=after_name)
    ax.set_yscale("symlog", linthresh=1.0)
    top = max(float(np.max(before)) if len(before) else 1.0, float(np.max(after)) if len(after) else 1.0)
    ax.set_ylim(0, max(top, 1.0) * 40)  # headroom for the legend above the bars
    ax.set_xlabel(xlabel)
    ax.set_ylabel("tets" if "Q" in xlabel else "angles")
    ax.grid(axis="y", alpha=0.3)
    handles, names = ax.get_legend_handles_labels()
    order = [names.index(before_name), names.index(after_name)]
    ax.legend([handles[i] for i in order], [names[i] for i in order], loc="upper left",
              fontsize=9, frameon=False, ncol=2)


def plot_histograms(before: Snapshot, after: Snapshot, path) -> pathlib.Path:
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6), constrained_layout=True)
    _hist(a1, before.q_edges, before.q_counts, after.q_counts,
          "%s (min %.3f)" % (before.name, before.q_min), "%s (min %.3f)" % (after.name, after.q_min),
          "Liu-Joe quality Q (1 = regular tet)", "%.3f")
    a1.set_xlim(0, 1)
    a1.set_title("Tet quality")
    _hist(a2, before.dih_edges, before.dih_counts, after.dih_counts,
          "%s (%.1f° – %.1f°)" % (before.name, before.dihedral_min, before.dihedral_max),
          "%s (%.1f° – %.1f°)" % (after.name, after.dihedral_min, after.dihedral_max),
          "dihedral angle (degrees)", "%.1f")
    a2.set_xlim(0, 180)
    a2.set_xticks(range(0, 181, 30))
    for x in (70.53,):  # the regular tet's dihedral angle
        a2.axvline(x, color="k", lw=0.6, ls=":")
    a2.set_title("Dihedral angles (dotted: regular tet, 70.5°)")
    fig.suptitle("Before vs after: %d → %d tets" % (before.tets, after.tets), fontsize=11)
    path = pathlib.Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_steps(steps: Sequence[dict], path) -> pathlib.Path:
    """``steps``: one dict per step event with keys step, iteration, Q_min, Q_avg, dihedral_min,
    dihedral_max, Q_lt_0.2 and (optionally) max_volume_drift. Four panels, each autoscaled, so
    small gains on the worst tet stay visible; dotted lines separate the outer iterations."""
    plt = _plt()
    x = np.arange(len(steps))
    names = ["%s%s" % (s["step"], "" if s.get("iteration", 0) == 0 or s["step"] in ("input", "final")
                       else " #%d" % s["iteration"]) for s in steps]
    fig, axes = plt.subplots(2, 2, figsize=(max(11, 0.5 * len(steps) + 5), 8), sharex=True,
                             constrained_layout=True)
    panels = [
        (axes[0][0], "Q_min", "worst tet quality (min Q)", "#c0392b", "%.4f"),
        (axes[0][1], "Q_avg", "mean quality (Q)", AFTER_COLOR, "%.4f"),
        (axes[1][0], "dihedral_min", "smallest dihedral angle (°)", "#c0392b", "%.2f°"),
        (axes[1][1], "dihedral_max", "largest dihedral angle (°)", "#8e44ad", "%.2f°"),
    ]
    bounds = [k for k in range(1, len(steps)) if steps[k].get("iteration", 0) != steps[k - 1].get("iteration", 0)]
    for ax, key, title, color, fmt in panels:
        y = np.array([float(s.get(key, 0.0)) for s in steps])
        ax.plot(x, y, "o-", color=color, lw=1.6, ms=4)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        for b in bounds:
            ax.axvline(b - 0.5, color="k", lw=0.5, ls=":")
        if len(y):
            lo, hi = float(y.min()), float(y.max())
            pad = (hi - lo) * 0.15 or max(abs(hi) * 0.05, 1e-6)
            ax.set_ylim(lo - pad, hi + pad)
            ax.annotate(fmt % y[0], (x[0], y[0]), textcoords="offset points", xytext=(4, 6), fontsize=8)
            ax.annotate(fmt % y[-1], (x[-1], y[-1]), textcoords="offset points", xytext=(-10, 6),
                        fontsize=8, ha="right", color=color, weight="bold")
    twin = axes[0][1].twinx()
    twin.plot(x, [s.get("Q_lt_0.2", 0) for s in steps], "^--", color="#7f7f7f", ms=4)
    twin.set_ylabel("tets with Q < 0.2 (grey)", color="#555555", fontsize=9)
    for ax in axes[1]:
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=50, ha="right", fontsize=8)
    fig.suptitle("Quality after every step (%d steps)" % len(steps), fontsize=11)
    path = pathlib.Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_volume_drift(before: Dict[int, float], after: Dict[int, float], path,
                      drift: Optional[Dict[int, float]] = None) -> pathlib.Path:
    """Relative volume change per label, (V_after - V_before) / V_before. ``drift`` may be given
    directly (the server's per-label figures) instead of the two volume maps."""
    plt = _plt()
    if drift is None:
        drift = {k: (after.get(k, 0.0) - v) / v if v else 0.0 for k, v in before.items()}
    labels = sorted(drift)
    vals = np.array([drift[k] for k in labels]) * 100.0
    fig, ax = plt.subplots(figsize=(max(7, 0.18 * len(labels) + 3), 4.2), constrained_layout=True)
    colors = np.where(vals >= 0, AFTER_COLOR, "#c0392b")
    ax.bar(np.arange(len(labels)), vals, color=colors)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(np.arange(len(labels)))
    ax.set_xticklabels([str(k) for k in labels], fontsize=7 if len(labels) > 20 else 9,
                       rotation=90 if len(labels) > 20 else 0)
    ax.set_xlabel("label")
    ax.set_ylabel("volume change (%)")
    worst = float(np.max(np.abs(vals))) if len(vals) else 0.0
    lim = max(worst * 1.2, 1e-4)
    ax.set_ylim(-lim, lim)
    ax.set_title("Volume change per label (largest |change| %.4f %%)" % worst)
    ax.grid(axis="y", alpha=0.3)
    path = pathlib.Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def report_from_meshes(before, after, out_dir, names=("before", "after")) -> List[pathlib.Path]:
    """``before``/``after``: paths, meshio meshes or (points, tets, labels)."""
    from . import meshdata
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    snaps = []
    for name, m in zip(names, (before, after)):
        kind, val = meshdata.coerce(m)
        arr = meshdata.read(val) if kind == "path" else val
        snaps.append(snapshot_from_arrays(name, arr.points, arr.tets, arr.labels))
    return [plot_histograms(snaps[0], snaps[1], out / "quality_histograms.png"),
            plot_volume_drift(snaps[0].label_volumes, snaps[1].label_volumes, out / "volume_drift.png")]


def report_from_events(step_stats: Sequence[dict], out_dir, before_mesh=None, after_mesh=None,
                       volume_drift: Optional[Dict[int, float]] = None) -> List[pathlib.Path]:
    """From a finished job's step records (first = input, last = final). With the input and result
    meshes, the histograms use fine per-tet bins; otherwise the records' own bins."""
    from . import meshdata
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not step_stats:
        raise ValueError("the job has no step events to report on")
    if before_mesh is not None and after_mesh is not None:
        snaps = []
        for name, m in (("input", before_mesh), ("result", after_mesh)):
            kind, val = meshdata.coerce(m)
            arr = meshdata.read(val) if kind == "path" else val
            snaps.append(snapshot_from_arrays(name, arr.points, arr.tets, arr.labels))
        before, after = snaps
    else:
        before = snapshot_from_stats("input", step_stats[0])
        after = snapshot_from_stats("result", step_stats[-1])
    paths = [plot_histograms(before, after, out / "quality_histograms.png"),
             plot_steps(step_stats, out / "quality_per_step.png")]
    if volume_drift:
        paths.append(plot_volume_drift({}, {}, out / "volume_drift.png", drift=volume_drift))
    else:
        paths.append(plot_volume_drift(before.label_volumes, after.label_volumes,
                                       out / "volume_drift.png"))
    return paths
