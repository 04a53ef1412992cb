"""Proto messages <-> plain Python (dicts with the key names of ``tetflow stats --json``)."""
from __future__ import annotations

import dataclasses
import datetime
from typing import Dict, Optional

STATE_NAMES = {0: "UNSPECIFIED", 1: "QUEUED", 2: "RUNNING", 3: "SUCCEEDED", 4: "FAILED",
               5: "CANCELLED"}
STATE_NUMBERS = {v: k for k, v in STATE_NAMES.items()}
TERMINAL = {"SUCCEEDED", "FAILED", "CANCELLED"}


def option_text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def stats_to_dict(s) -> dict:
    """A QualityStats message as the dict ``tetflow stats --json`` prints (meshq key names)."""
    d = {
        "vertices": s.vertices, "tets": s.tets,
        "Q_min": s.q_min, "Q_max": s.q_max, "Q_avg": s.q_avg, "Q_bins": list(s.q_bins),
        "Q_lt_0.2": s.q_bins[0] if len(s.q_bins) else 0,
        "dihedral_min": s.dihedral_min, "dihedral_max": s.dihedral_max,
        "max_dihedral_gt_160": s.max_dihedral_above_160,
        "max_dihedral_gt_170": s.max_dihedral_above_170,
        "inverted": s.inverted, "edge_len_mean": s.edge_length_mean, "labels": s.labels,
        "patches": s.patches, "exterior_patches": s.exterior_patches,
        "interface_triangles": s.interface_triangles, "interface_area": s.interface_area,
        "exterior_area": s.exterior_area, "total_volume": s.total_volume,
        "label_volumes": {int(k): v.volume for k, v in sorted(s.per_label.items())},
        "label_tets": {int(k): v.tets for k, v in sorted(s.per_label.items())},
        "dihedral_histogram": list(s.dihedral_histogram),
    }
    for t, n in zip((5, 10, 15, 20), s.min_dihedral_below):
        d["min_dihedral_lt_%d" % t] = n
    return d


def _time(ts) -> Optional[datetime.datetime]:
    if ts is None or (ts.seconds == 0 and ts.nanos == 0):
        return None
    return datetime.datetime.fromtimestamp(ts.seconds + ts.nanos * 1e-9, tz=datetime.timezone.utc)


@dataclasses.dataclass
class JobInfo:
    """A job as the server describes it (proto Job), plain Python."""
    job_id: str
    state: str
    name: str
    request_id: str
    options: Dict[str, str]
    create_time: Optional[datetime.datetime]
    start_time: Optional[datetime.datetime]
    end_time: Optional[datetime.datetime]
    error: Optional[str]
    error_code: int
    input_vertices: int
    input_tets: int
    initial_stats: Optional[dict]
    final_stats: Optional[dict]
    last_sequence: int
    attempts: int
    current_step: str
    current_iteration: int
    input_format: str
    progress: float = 0.0           # 0..1, from the engine's schedule (1 once SUCCEEDED)
    remaining_seconds: float = 0.0  # RUNNING: estimated seconds left as of the latest step
    raw: object = dataclasses.field(repr=False, default=None)

    @property
    def done(self) -> bool:
        return self.state in TERMINAL

    @classmethod
    def from_proto(cls, j) -> "JobInfo":
        return cls(
            job_id=j.job_id, state=STATE_NAMES.get(j.state, str(j.state)), name=j.name,
            request_id=j.request_id, options=dict(j.options),
            create_time=_time(j.create_time), start_time=_time(j.start_time),
            end_time=_time(j.end_time),
            error=j.error.message if j.HasField("error") and (j.error.code or j.error.message) else None,
            error_code=j.error.code if j.HasField("error") else 0,
            input_vertices=j.input_vertices, input_tets=j.input_tets,
            initial_stats=stats_to_dict(j.initial_stats) if j.HasField("initial_stats") else None,
            final_stats=stats_to_dict(j.final_stats) if j.HasField("final_stats") else None,
            last_sequence=j.last_sequence, attempts=j.attempts, current_step=j.current_step,
            current_iteration=j.current_iteration, input_format=j.input_format,
            progress=j.progress, remaining_seconds=j.remaining_seconds, raw=j)


@dataclasses.dataclass
class Event:
    """One JobEvent: a state change (kind "state") or an engine step (kind "step")."""
    job_id: str
    sequence: int
    time: Optional[datetime.datetime]
    kind: str
    # kind == "state"
    state: Optional[str] = None
    reason: str = ""
    error: Optional[str] = None
    error_code: int = 0
    # kind == "step"
    step: Optional[str] = None
    iteration: int = 0
    elapsed_seconds: float = 0.0
    step_seconds: float = 0.0
    stats: Optional[dict] = None
    volume_drift: Dict[int, float] = dataclasses.field(default_factory=dict)
    max_volume_drift: float = 0.0
    max_displacement: float = 0.0
    counters: Dict[str, int] = dataclasses.field(default_factory=dict)
    attempt: int = 0
    max_interface_distance: float = 0.0  # in input mean edge lengths
    progress: float = 0.0                # the job's, after this step (0..1)
    remaining_seconds: float = 0.0
    raw: object = dataclasses.field(repr=False, default=None)

    @property
    def terminal(self) -> bool:
        return self.kind == "state" and self.state in TERMINAL

    def step_record(self) -> dict:
        """The step's statistics plus step/iteration/drift, as plotted by the report."""
        d = dict(self.stats or {})
        d.update(step=self.step, iteration=self.iteration, elapsed_seconds=self.elapsed_seconds,
                 max_volume_drift=self.max_volume_drift, volume_drift=dict(self.volume_drift),
                 counters=dict(self.counters))
        return d

    def to_json(self) -> dict:
        """One line of ``watch --json`` (the same shape as the C++ CLI's)."""
        d = {"job_id": self.job_id, "sequence": self.sequence,
             "time": self.time.isoformat() if self.time else None}
        if self.kind == "state":
            d.update(type="state", state=self.state, reason=self.reason)
            if self.error:
                d["error"] = self.error
        else:
            s = self.stats or {}
            d.update(type="step", step=self.step, iteration=self.iteration,
                     elapsed_seconds=self.elapsed_seconds, step_seconds=self.step_seconds,
                     max_volume_drift=self.max_volume_drift,
                     max_displacement=self.max_displacement,
                     max_interface_distance_over_h=self.max_interface_distance,
                     progress=self.progress, remaining_seconds=self.remaining_seconds,
                     counters=dict(self.counters),
                     stats={k: v for k, v in s.items() if k != "dihedral_histogram"})
        return d

    @classmethod
    def from_proto(cls, e) -> "Event":
        kind = e.WhichOneof("kind")
        if kind == "state_change":
            sc = e.state_change
            has_err = sc.HasField("error") and (sc.error.code or sc.error.message)
            return cls(job_id=e.job_id, sequence=e.sequence, time=_time(e.time), kind="state",
                       state=STATE_NAMES.get(sc.state, str(sc.state)), reason=sc.reason,
                       error=sc.error.message if has_err else None,
                       error_code=sc.error.code if has_err else 0, raw=e)
        st = e.step
        return cls(job_id=e.job_id, sequence=e.sequence, time=_time(e.time), kind="step",
                   step=st.step, iteration=st.iteration, elapsed_seconds=st.elapsed_seconds,
                   step_seconds=st.step_seconds, stats=stats_to_dict(st.stats),
                   volume_drift={int(k): v for k, v in sorted(st.volume_drift.items())},
                   max_volume_drift=st.max_volume_drift, max_displacement=st.max_displacement,
                   counters=dict(st.counters), attempt=st.attempt,
                   max_interface_distance=st.max_interface_distance, progress=st.progress,
                   remaining_seconds=st.remaining_seconds, raw=e)


def one_line(ev: Event) -> str:
    """The human line of a step: the same text as the C++ CLI's (and the local `improve`'s)."""
    s = ev.stats or {}
    return ("[%2d] %-22s %7.2fs Q min %.4f avg %.4f  Q<0.2 %d  dihedral %.2f..%.2f  <10deg %d  "
            "inverted %d  dV %.2e  disp %.3g  iface dist %.3fh"
            % (ev.iteration, ev.step, ev.step_seconds, s.get("Q_min", 0), s.get("Q_avg", 0),
               s.get("Q_lt_0.2", 0), s.get("dihedral_min", 0), s.get("dihedral_max", 0),
               s.get("min_dihedral_lt_10", 0), s.get("inverted", 0), ev.max_volume_drift,
               ev.max_displacement, ev.max_interface_distance))


def step_json(ev: Event) -> dict:
    """A step as the local `improve --json` prints it (StepReportToJson's keys the wire carries)."""
    return {"step": ev.step, "iteration": ev.iteration, "elapsed_seconds": ev.elapsed_seconds,
            "step_seconds": ev.step_seconds,
            "stats": {k: v for k, v in (ev.stats or {}).items() if k != "dihedral_histogram"},
            "volume_drift": {str(k): v for k, v in ev.volume_drift.items()},
            "max_volume_drift": ev.max_volume_drift, "max_displacement": ev.max_displacement,
            "max_interface_distance_over_h": ev.max_interface_distance,
            "counters": dict(ev.counters)}
