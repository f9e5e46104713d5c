"""The background worker: one process that runs the lab's heavy jobs (maps, batches,
evolution), so the server stays responsive while a 101 x 101 TN map computes.

- ``app.worker.protocol``: the typed messages between the two sides;
- ``app.worker.kinds``: the registry of job kinds (job types, runners, what a worker's death
  means for each);
- ``app.worker.child``: the worker process's loop;
- ``app.worker.parent``: ``Worker``, the server's side (start, supervise, submit, job table).
"""

from app.worker.kinds import (
    JOB_KINDS,
    BatchJob,
    BnMapJob,
    EvolveJob,
    JobKind,
    TnDimensionJob,
    TnMapJob,
    kind_of,
)
from app.worker.parent import UnknownJob, Worker, default_threads, describe_exit

__all__ = ["JOB_KINDS", "BatchJob", "BnMapJob", "EvolveJob", "JobKind", "TnDimensionJob",
           "TnMapJob", "UnknownJob", "Worker", "default_threads", "describe_exit", "kind_of"]
