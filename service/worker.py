"""``python -m service.worker [--burst] [--name NAME]``: an RQ worker of the ``rq`` backend.

The same as ``frod worker``; configured by the ``FROD_*`` environment (``FROD_REDIS_URL``,
``FROD_REDIS_NAMESPACE``).
"""

from __future__ import annotations

import sys

from .cli import run_worker

__all__ = ["run_worker"]

if __name__ == "__main__":
    sys.exit(run_worker(sys.argv[1:]))
