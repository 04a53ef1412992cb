"""Exceptions of the tetflow client. Every one carries the server's reason in ``reason``."""
from __future__ import annotations

import grpc


class TetflowError(Exception):
    """An RPC failed. ``code`` is the grpc.StatusCode (or None), ``reason`` the server's text."""

    def __init__(self, reason: str, code=None):
        super().__init__(reason if code is None else "%s: %s" % (code.name, reason))
        self.reason = reason
        self.code = code


class InvalidArgument(TetflowError):
    """The mesh or an option was refused (INVALID_ARGUMENT); ``reason`` names what is wrong."""


class Unauthenticated(TetflowError):
    """No token or a wrong one (UNAUTHENTICATED)."""


class PermissionDenied(TetflowError):
    pass


class NotFound(TetflowError):
    """Unknown job, or one of another tenant."""


class FailedPrecondition(TetflowError):
    """E.g. fetching the result of a job that did not succeed."""


class ResourceExhausted(TetflowError):
    """Queue full or input too large."""


class Unavailable(TetflowError):
    """The server could not be reached (after the retries)."""


class JobError(TetflowError):
    """A job ended without a result. ``job`` is the final JobInfo."""

    def __init__(self, reason: str, job=None, code=None):
        super().__init__(reason, code)
        self.job = job


class JobFailed(JobError):
    pass


class JobCancelled(JobError):
    pass


_BY_CODE = {
    grpc.StatusCode.INVALID_ARGUMENT: InvalidArgument,
    grpc.StatusCode.UNAUTHENTICATED: Unauthenticated,
    grpc.StatusCode.PERMISSION_DENIED: PermissionDenied,
    grpc.StatusCode.NOT_FOUND: NotFound,
    grpc.StatusCode.FAILED_PRECONDITION: FailedPrecondition,
    grpc.StatusCode.RESOURCE_EXHAUSTED: ResourceExhausted,
    grpc.StatusCode.UNAVAILABLE: Unavailable,
}


def from_rpc_error(e: grpc.RpcError) -> TetflowError:
    code = e.code() if hasattr(e, "code") else None
    reason = e.details() if hasattr(e, "details") else str(e)
    return _BY_CODE.get(code, TetflowError)(reason or str(code), code)


def code_from_number(n: int):
    for c in grpc.StatusCode:
        if c.value[0] == n:
            return c
    return None
