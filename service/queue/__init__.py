"""Job queues of the meshing service.

:class:`JobQueue` is the interface the HTTP layer uses; :func:`create_queue` builds the backend
named by :attr:`Settings.backend`: :class:`EmbeddedJobQueue` (default, no other service needed)
or ``RQJobQueue`` (Redis and RQ workers).
"""

from __future__ import annotations

from ..settings import Settings
from ._base import (DURATION_BUCKETS, JOB_STATUSES, TERMINAL_STATUSES, IdempotencyConflict,
                    JobNotFinished, JobPage, JobQueue, JobRecord, QueueStats, QueueUnavailable,
                    ResultCorrupted, StorageFull, SubmitOutcome, TooManyActiveJobs)
from ._embedded import EmbeddedJobQueue
from ._runner import run_mesh_job

__all__ = [
    "DURATION_BUCKETS",
    "JOB_STATUSES",
    "TERMINAL_STATUSES",
    "EmbeddedJobQueue",
    "IdempotencyConflict",
    "JobNotFinished",
    "JobPage",
    "JobQueue",
    "JobRecord",
    "QueueStats",
    "QueueUnavailable",
    "ResultCorrupted",
    "StorageFull",
    "SubmitOutcome",
    "TooManyActiveJobs",
    "create_queue",
    "run_mesh_job",
]


def create_queue(settings: Settings) -> JobQueue:
    """The job queue of the configured backend (not started yet)."""
    if settings.backend == "rq":
        from ._rq import RQJobQueue

        return RQJobQueue(settings)
    return EmbeddedJobQueue(settings)
