"""tetflow: a thin client for the tetflow mesh-improvement server.

>>> import tetflow
>>> c = tetflow.Client("localhost:50051", token="...")
>>> job = c.submit("in.mesh", outer_iterations=2)
>>> job.wait(progress=True)
>>> points, tets, labels = job.result()
>>> job.result("out.vtu")
"""
from .client import Client, Job, raise_for_state  # noqa: F401
from .convert import Event, JobInfo  # noqa: F401
from .errors import (TetflowError, InvalidArgument, Unauthenticated, PermissionDenied,  # noqa: F401
                     NotFound, FailedPrecondition, ResourceExhausted, Unavailable, JobError,
                     JobFailed, JobCancelled)
from .meshdata import MeshArrays  # noqa: F401

__version__ = "0.1.0"
