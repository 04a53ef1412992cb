"""The asyncio flavour (grpc.aio), for dashboards that watch many jobs at once.

>>> async with tetflow.aio.Client("localhost:50051", token=t) as c:
...     job = await c.submit("in.mesh", outer_iterations=1)
...     async for ev in c.events(job.job_id):
...         print(ev.step, ev.stats["Q_min"])

Same behaviour as the synchronous client: retries with backoff on UNAVAILABLE, watches resumed
by sequence number, exceptions carrying the server's reason.
"""
from __future__ import annotations

import asyncio
from typing import AsyncIterator, List, Optional, Sequence

import grpc
import grpc.aio

from . import _stubs, convert, meshdata
from .client import (Backoff, WatchState, channel_credentials, raise_for_state, retry_delay,
                     submit_header, submit_requests)
from .convert import Event, JobInfo


class Client:
    def __init__(self, address: str, token: Optional[str] = None, tls=None, timeout: float = 60.0,
                 retry_seconds: float = 30.0):
        self.pb2, self.pb2_grpc = _stubs.load()
        self.address = address
        self.timeout = timeout
        self.retry_seconds = retry_seconds
        self._metadata = (("authorization", "Bearer " + token),) if token else ()
        creds = channel_credentials(tls)
        opts = [("grpc.max_receive_message_length", 16 << 20)]
        self._channel = (grpc.aio.secure_channel(address, creds, options=opts) if creds
                         else grpc.aio.insecure_channel(address, options=opts))
        self.stub = self.pb2_grpc.TetflowStub(self._channel)

    async def close(self):
        await self._channel.close()

    async def __aenter__(self):
        return self

    async def __aexit__(self, *exc):
        await self.close()

    async def _call(self, method, request):
        backoff = Backoff(self.retry_seconds)
        while True:
            try:
                return await method(request, timeout=self.timeout, metadata=self._metadata)
            except grpc.aio.AioRpcError as e:
                await asyncio.sleep(retry_delay(backoff, e))

    async def submit(self, mesh, *, name: str = "", format: Optional[str] = None,
                     request_id: Optional[str] = None, options: Optional[dict] = None,
                     **engine_options) -> JobInfo:
        kind, value, header = submit_header(self.pb2, mesh, name=name, format=format,
                                            request_id=request_id, options=options,
                                            engine_options=engine_options)
        backoff = Backoff(self.retry_seconds)
        while True:
            try:
                job = await self.stub.SubmitJob(submit_requests(self.pb2, header, kind, value),
                                                metadata=self._metadata)
                return JobInfo.from_proto(job)
            except grpc.aio.AioRpcError as e:
                await asyncio.sleep(retry_delay(backoff, e))

    async def get(self, job_id: str) -> JobInfo:
        return JobInfo.from_proto(await self._call(self.stub.GetJob,
                                                   self.pb2.GetJobRequest(job_id=job_id)))

    async def jobs(self, states: Optional[Sequence[str]] = None) -> List[JobInfo]:
        out, token = [], ""
        nums = [convert.STATE_NUMBERS[s.upper()] for s in (states or [])]
        while True:
            r = await self._call(self.stub.ListJobs, self.pb2.ListJobsRequest(
                page_size=1000, page_token=token, states=nums))
            out.extend(JobInfo.from_proto(j) for j in r.jobs)
            token = r.next_page_token
            if not token:
                return out

    async def cancel(self, job_id: str) -> JobInfo:
        return JobInfo.from_proto(await self._call(self.stub.CancelJob,
                                                   self.pb2.CancelJobRequest(job_id=job_id)))

    async def delete(self, job_id: str) -> None:
        await self._call(self.stub.DeleteJob, self.pb2.DeleteJobRequest(job_id=job_id))

    async def events(self, job_id: str, after_sequence: int = 0) -> AsyncIterator[Event]:
        """Events with sequence > after_sequence until the job is terminal; resumes by sequence
        when the server goes away."""
        w = WatchState(job_id, after_sequence, self.retry_seconds)
        while True:
            try:
                call = self.stub.WatchJob(w.request(self.pb2), metadata=self._metadata)
                async for e in call:
                    ev = w.accept(e)
                    if ev is None:
                        continue
                    yield ev
                    if ev.terminal:
                        return
                if w.finished(await self.get(job_id)):
                    return
            except grpc.aio.AioRpcError as e:
                w.failed(e)
            await asyncio.sleep(w.resume_delay())

    async def wait(self, job_id: str, check: bool = True, on_event=None) -> JobInfo:
        async for ev in self.events(job_id):
            if on_event:
                on_event(ev)
        info = await self.get(job_id)
        if check:
            raise_for_state(info)
        return info

    async def result(self, job_id: str) -> meshdata.MeshArrays:
        import numpy as np
        backoff = Backoff(self.retry_seconds)
        while True:
            coords, tv, tl = [], [], []
            try:
                call = self.stub.FetchResult(self.pb2.FetchResultRequest(job_id=job_id),
                                             metadata=self._metadata)
                async for r in call:
                    if r.WhichOneof("part") == "chunk":
                        coords.extend(r.chunk.coordinates)
                        tv.extend(r.chunk.tet_vertices)
                        tl.extend(r.chunk.tet_labels)
                return meshdata.MeshArrays(np.asarray(coords, np.float64).reshape(-1, 3),
                                           np.asarray(tv, np.int32).reshape(-1, 4),
                                           np.asarray(tl, np.int32))
            except grpc.aio.AioRpcError as e:
                await asyncio.sleep(retry_delay(backoff, e))
