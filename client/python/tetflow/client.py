"""The synchronous client: ``Client(address, token=None, tls=None)``.

Chunking, retries with backoff on UNAVAILABLE and watch resumption by sequence number happen
here; callers see meshes, jobs and events.
"""
from __future__ import annotations

import os
import pathlib
import random
import time
import uuid
from typing import Iterator, List, Optional, Sequence

import grpc
import numpy as np

from . import _stubs, convert, errors, meshdata
from .convert import Event, JobInfo, TERMINAL

CHUNK_BYTES = 1 << 20  # per SubmitJob / FetchResult message
RETRY_CODES = (grpc.StatusCode.UNAVAILABLE,)


def channel_credentials(tls):
    """``tls``: None/False = plaintext; True = system roots; a path or PEM bytes = that CA."""
    if tls is None or tls is False:
        return None
    if tls is True:
        return grpc.ssl_channel_credentials()
    if isinstance(tls, (bytes, bytearray)):
        return grpc.ssl_channel_credentials(root_certificates=bytes(tls))
    return grpc.ssl_channel_credentials(root_certificates=pathlib.Path(tls).read_bytes())


def read_token_file(path) -> str:
    """The first word of the first non-blank, non-comment line: the server's token file has
    lines "TOKEN [TENANT]", so one file serves both."""
    for line in pathlib.Path(path).read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            return line.split()[0]
    return ""


class Backoff:
    """Exponential backoff with jitter, bounded by a total time budget."""

    def __init__(self, budget: float, initial: float = 0.1, maximum: float = 2.0):
        self.deadline = time.monotonic() + budget
        self.initial, self.maximum, self.delay = initial, maximum, initial

    def reset(self):
        self.delay = self.initial

    def next_delay(self) -> Optional[float]:
        """Seconds to sleep before the next try, or None when the budget is spent."""
        left = self.deadline - time.monotonic()
        if left <= 0:
            return None
        d = min(self.delay * (0.8 + 0.4 * random.random()), left)
        self.delay = min(self.delay * 2, self.maximum)
        return d


def retry_delay(backoff: Backoff, e: grpc.RpcError) -> float:
    """Seconds to wait before retrying a call that failed with ``e``; raises ``e`` as a
    TetflowError when it is not retried (not UNAVAILABLE, or the backoff budget is spent).
    Shared by the synchronous and the asyncio client, which differ only in how they sleep."""
    if e.code() in RETRY_CODES:
        d = backoff.next_delay()
        if d is not None:
            return d
    raise errors.from_rpc_error(e) from None


class WatchState:
    """The watch/resume logic of ``events()``, without I/O, shared by both clients: which
    request (re)opens the stream, which events are new, when a closed stream means the job is
    over, and how long to wait before resuming."""

    def __init__(self, job_id: str, after_sequence: int, retry_seconds: float):
        self.job_id, self.last, self.retry_seconds = job_id, after_sequence, retry_seconds
        self.backoff = Backoff(retry_seconds)

    def request(self, pb2):
        return pb2.WatchJobRequest(job_id=self.job_id, after_sequence=self.last)

    def accept(self, e) -> Optional[Event]:
        """The Event to hand out for message ``e``, or None when it was already handed out."""
        if e.sequence <= self.last:
            return None  # never hand out an event twice
        self.last = e.sequence
        self.backoff.reset()
        self.backoff.deadline = time.monotonic() + self.retry_seconds
        return Event.from_proto(e)

    def finished(self, info: JobInfo) -> bool:
        """After a stream ended without a terminal event: True when there is nothing left."""
        return info.done and info.last_sequence <= self.last

    def failed(self, e: grpc.RpcError) -> None:
        """A stream broke with ``e``: raises unless it is worth resuming."""
        if e.code() not in RETRY_CODES:
            raise errors.from_rpc_error(e) from None

    def resume_delay(self) -> float:
        """Seconds to wait before resuming; raises Unavailable when the budget is spent."""
        d = self.backoff.next_delay()
        if d is None:
            raise errors.Unavailable("lost the watch of job %s and could not resume within "
                                     "%.0f s" % (self.job_id, self.retry_seconds),
                                     grpc.StatusCode.UNAVAILABLE)
        return d


def submit_header(pb2, mesh, *, name: str, format: Optional[str], request_id: Optional[str],
                  options: Optional[dict], engine_options: dict):
    """(kind, value, SubmitHeader) for ``mesh``, as both clients' ``submit`` send it."""
    kind, value = meshdata.coerce(mesh)
    opts = {k: convert.option_text(v) for k, v in dict(options or {}, **engine_options).items()}
    header = pb2.SubmitHeader(request_id=request_id or uuid.uuid4().hex, options=opts, name=name)
    if kind == "path":
        header.encoding = pb2.MESH_ENCODING_FILE
        header.file_name = os.path.basename(value)
        header.format = format or ""
        header.expected_bytes = os.path.getsize(value)
        if not name:
            header.name = os.path.basename(value)
    else:
        header.encoding = pb2.MESH_ENCODING_ARRAYS
        header.expected_bytes = value.points.size * 8 + value.tets.size * 4 + value.labels.size * 4
    return kind, value, header


def submit_requests(pb2, header, kind, value):
    """The SubmitJob request stream: the header, then the mesh in chunks."""
    yield pb2.SubmitJobRequest(header=header)
    chunks = file_chunks(pb2, value) if kind == "path" else arrays_chunks(pb2, value)
    for c in chunks:
        yield pb2.SubmitJobRequest(chunk=c)


def arrays_chunks(pb2, m: meshdata.MeshArrays, chunk_bytes: int = CHUNK_BYTES):
    """MeshChunk messages of about ``chunk_bytes`` each; arrays are split anywhere."""
    coords = m.points.reshape(-1)
    tv = m.tets.reshape(-1)
    tl = m.labels.reshape(-1)
    per = max(1, chunk_bytes // 8)
    for i in range(0, len(coords), per):
        yield pb2.MeshChunk(coordinates=coords[i:i + per].tolist())
    per = max(1, chunk_bytes // 4)
    for i in range(0, len(tv), per):
        yield pb2.MeshChunk(tet_vertices=tv[i:i + per].tolist())
    for i in range(0, len(tl), per):
        yield pb2.MeshChunk(tet_labels=tl[i:i + per].tolist())


def file_chunks(pb2, path: str, chunk_bytes: int = CHUNK_BYTES):
    with open(path, "rb") as f:
        while True:
            b = f.read(chunk_bytes)
            if not b:
                return
            yield pb2.MeshChunk(file_data=b)


class Client:
    """A connection to a tetflow server.

    ``token``: the bearer token (sent as ``authorization: Bearer TOKEN``); ``tls``: see
    :func:`channel_credentials`; ``timeout``: deadline in seconds of each unary call;
    ``retry_seconds``: how long UNAVAILABLE is retried (with backoff) before giving up.
    """

    def __init__(self, address: str, token: Optional[str] = None, tls=None,
                 timeout: float = 60.0, retry_seconds: float = 30.0, channel=None):
        self.pb2, self.pb2_grpc = _stubs.load()
        self.address = address
        self.timeout = timeout
        self.retry_seconds = retry_seconds
        self._metadata = (("authorization", "Bearer " + token),) if token else ()
        opts = [("grpc.max_receive_message_length", 16 << 20)]
        if channel is not None:
            self._channel = channel
        else:
            creds = channel_credentials(tls)
            self._channel = (grpc.secure_channel(address, creds, options=opts) if creds
                             else grpc.insecure_channel(address, options=opts))
        self.stub = self.pb2_grpc.TetflowStub(self._channel)

    def close(self):
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- plumbing
    def _call(self, method, request, timeout=None):
        """A unary call, retried on UNAVAILABLE; errors become TetflowError subclasses."""
        backoff = Backoff(self.retry_seconds)
        while True:
            try:
                return method(request, timeout=timeout or self.timeout, metadata=self._metadata)
            except grpc.RpcError as e:
                time.sleep(retry_delay(backoff, e))

    # -- server
    def server_info(self):
        return self._call(self.stub.GetServerInfo, self.pb2.GetServerInfoRequest())

    def options(self) -> List[dict]:
        """Every engine option: dicts with name, type, default, min, max, choices, doc."""
        r = self._call(self.stub.DescribeOptions, self.pb2.DescribeOptionsRequest())
        types = {0: "unspecified", 1: "bool", 2: "int", 3: "double", 4: "choice"}
        return [dict(name=o.name, type=types.get(o.type, str(o.type)), default=o.default_value,
                     min=o.min, max=o.max, choices=list(o.choices), doc=o.doc) for o in r.options]

    # -- jobs
    def submit(self, mesh, *, name: str = "", format: Optional[str] = None,
               request_id: Optional[str] = None, options: Optional[dict] = None,
               **engine_options) -> "Job":
        """Submits ``mesh`` (a path, a meshio.Mesh, (points, tets, labels) or MeshArrays).

        Engine options are keyword arguments by their names (``outer_iterations=1``) or a dict
        in ``options``; the server validates them. Retried on UNAVAILABLE with one request id,
        so a retry never makes a second job.
        """
        kind, value, header = submit_header(self.pb2, mesh, name=name, format=format,
                                            request_id=request_id, options=options,
                                            engine_options=engine_options)
        backoff = Backoff(self.retry_seconds)
        while True:
            try:
                job = self.stub.SubmitJob(submit_requests(self.pb2, header, kind, value),
                                          timeout=None, metadata=self._metadata)
                return Job(self, job.job_id, JobInfo.from_proto(job))
            except grpc.RpcError as e:
                time.sleep(retry_delay(backoff, e))

    def job(self, job_id: str) -> "Job":
        return Job(self, job_id)

    def get(self, job_id: str) -> JobInfo:
        return JobInfo.from_proto(self._call(self.stub.GetJob, self.pb2.GetJobRequest(job_id=job_id)))

    def jobs(self, states: Optional[Sequence[str]] = None) -> List["Job"]:
        """This tenant's jobs (oldest first), all pages; ``states`` e.g. ["RUNNING", "QUEUED"]."""
        out, token = [], ""
        nums = [convert.STATE_NUMBERS[s.upper()] for s in (states or [])]
        while True:
            r = self._call(self.stub.ListJobs, self.pb2.ListJobsRequest(
                page_size=1000, page_token=token, states=nums))
            out.extend(Job(self, j.job_id, JobInfo.from_proto(j)) for j in r.jobs)
            token = r.next_page_token
            if not token:
                return out

    def cancel(self, job_id: str) -> JobInfo:
        return JobInfo.from_proto(self._call(self.stub.CancelJob,
                                             self.pb2.CancelJobRequest(job_id=job_id)))

    def delete(self, job_id: str) -> None:
        self._call(self.stub.DeleteJob, self.pb2.DeleteJobRequest(job_id=job_id))

    def events(self, job_id: str, after_sequence: int = 0) -> Iterator[Event]:
        """Every event of the job with sequence > after_sequence, then live ones, until the job
        is terminal. Reconnects (from the last sequence seen) when the server goes away."""
        w = WatchState(job_id, after_sequence, self.retry_seconds)
        while True:
            try:
                stream = self.stub.WatchJob(w.request(self.pb2), metadata=self._metadata)
                try:
                    for e in stream:
                        ev = w.accept(e)
                        if ev is None:
                            continue
                        yield ev
                        if ev.terminal:
                            return
                finally:
                    stream.cancel()  # the caller stopped early (or we are done): free the call
                # The stream ended without a terminal event (server shutting down): resume.
                if w.finished(self.get(job_id)):
                    return
            except grpc.RpcError as e:
                w.failed(e)
            time.sleep(w.resume_delay())

    def fetch(self, job_id: str, *, encoding: str = "arrays", format: str = "", binary=False,
              gzip=False):
        """(ResultHeader, payload): payload is MeshArrays or the file's bytes."""
        req = self.pb2.FetchResultRequest(
            job_id=job_id, encoding=(self.pb2.MESH_ENCODING_FILE if encoding == "file"
                                     else self.pb2.MESH_ENCODING_ARRAYS),
            format=format, binary=binary, gzip=gzip)
        backoff = Backoff(self.retry_seconds)
        while True:
            header, coords, tv, tl, data = None, [], [], [], []
            try:
                for r in self.stub.FetchResult(req, metadata=self._metadata):
                    if r.WhichOneof("part") == "header":
                        header = r.header
                    else:
                        c = r.chunk
                        if c.coordinates:
                            coords.append(np.asarray(c.coordinates, dtype=np.float64))
                        if c.tet_vertices:
                            tv.append(np.asarray(c.tet_vertices, dtype=np.int32))
                        if c.tet_labels:
                            tl.append(np.asarray(c.tet_labels, dtype=np.int32))
                        if c.file_data:
                            data.append(c.file_data)
                break
            except grpc.RpcError as e:
                time.sleep(retry_delay(backoff, e))
        if encoding == "file":
            return header, b"".join(data)
        cat = lambda parts, dt: np.concatenate(parts) if parts else np.zeros(0, dt)
        return header, meshdata.MeshArrays(cat(coords, np.float64).reshape(-1, 3),
                                           cat(tv, np.int32).reshape(-1, 4), cat(tl, np.int32))


def _duration(seconds: float) -> str:
    t = int(round(seconds))
    if t >= 3600:
        return "%dh%02dm" % (t // 3600, t // 60 % 60)
    return "%dm%02ds" % (t // 60, t % 60) if t >= 60 else "%ds" % t


def _format_for_path(path: str) -> str:
    p = path[:-3] if path.endswith(".gz") else path
    return pathlib.Path(p).suffix.lstrip(".").lower() or "mesh"


class Job:
    """A handle on one job of a Client."""

    def __init__(self, client: Client, job_id: str, info: Optional[JobInfo] = None):
        self.client = client
        self.job_id = job_id
        self._info = info

    def __repr__(self):
        return "Job(%r, state=%s)" % (self.job_id, self._info.state if self._info else "?")

    def info(self) -> JobInfo:
        """The job as the server has it now."""
        self._info = self.client.get(self.job_id)
        return self._info

    @property
    def state(self) -> str:
        return self.info().state

    def events(self, after_sequence: int = 0) -> Iterator[Event]:
        return self.client.events(self.job_id, after_sequence)

    def wait(self, progress: bool = False, check: bool = True, on_event=None) -> JobInfo:
        """Watches until the job is terminal. ``progress``: a tqdm bar in percent of the job's
        work, with the server's estimate of the time left (from the engine's schedule). With
        ``check``, a failed or cancelled job raises JobFailed / JobCancelled carrying the
        server's reason."""
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=100, unit="%", desc=self.job_id[:12], leave=True,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {postfix}")
        try:
            for ev in self.events():
                if on_event:
                    on_event(ev)
                if bar is not None:
                    if ev.kind == "step":
                        s = ev.stats or {}
                        bar.update(max(0.0, 100.0 * ev.progress - bar.n))
                        bar.set_postfix_str("ETA %s  %s Qmin %.3f dih %.1f..%.1f" % (
                            _duration(ev.remaining_seconds) if ev.progress < 1 else "0s", ev.step,
                            s.get("Q_min", 0), s.get("dihedral_min", 0), s.get("dihedral_max", 0)))
                    else:
                        bar.set_description("%s %s" % (self.job_id[:12], ev.state))
        finally:
            if bar is not None:
                bar.close()
        info = self.info()
        if check:
            raise_for_state(info)
        return info

    def result(self, path=None, *, meshio: bool = False, format: Optional[str] = None,
               binary: bool = False, gzip: Optional[bool] = None):
        """The result mesh: written to ``path`` (format from its extension, or ``format``) and
        the path returned; else MeshArrays (points, tets, labels), or a meshio.Mesh. TetGen
        (``x.node`` / ``x.ele``, two files the server cannot send as one) is written here from
        the arrays: ``x.node`` and ``x.ele``, the .node path returned."""
        if path is not None and (format in ("tetgen", "node", "ele") or
                                 (format is None and meshdata.is_tetgen_path(path))):
            _, arrays = self.client.fetch(self.job_id)
            return meshdata.write_tetgen(arrays, path)
        if path is not None:
            path = str(path)
            fmt = format or _format_for_path(path)
            gz = path.endswith(".gz") if gzip is None else gzip
            _, data = self.client.fetch(self.job_id, encoding="file", format=fmt, binary=binary,
                                        gzip=gz)
            tmp = path + ".part"
            with open(tmp, "wb") as f:
                f.write(data)
            os.replace(tmp, path)
            return path
        _, arrays = self.client.fetch(self.job_id)
        return arrays.to_meshio() if meshio else arrays

    def cancel(self) -> JobInfo:
        self._info = self.client.cancel(self.job_id)
        return self._info

    def delete(self) -> None:
        self.client.delete(self.job_id)

    def step_records(self) -> List[dict]:
        return [e.step_record() for e in self.events() if e.kind == "step"]

    def report(self, out_dir, input_mesh=None, fine: bool = True):
        """PNG plots of this finished job (see tetflow.report). With ``input_mesh`` and
        ``fine``, the histograms are per-tet from the input and the fetched result."""
        from . import report
        records = self.step_records()
        after = self.result() if (input_mesh is not None and fine) else None
        return report.report_from_events(records, out_dir, before_mesh=input_mesh if fine else None,
                                         after_mesh=after,
                                         volume_drift=records[-1].get("volume_drift") if records else None)


def raise_for_state(info: JobInfo):
    if info.state == "FAILED":
        raise errors.JobFailed("job %s failed: %s" % (info.job_id, info.error or "no reason given"),
                               job=info, code=errors.code_from_number(info.error_code))
    if info.state == "CANCELLED":
        raise errors.JobCancelled("job %s was cancelled%s" % (
            info.job_id, (": " + info.error) if info.error else ""), job=info,
            code=errors.code_from_number(info.error_code))
