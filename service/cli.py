"""Command line entry points: ``frod serve`` and ``frod worker`` call these."""

from __future__ import annotations

import argparse
import logging
import os
import sys

__all__ = ["run_serve", "run_worker"]


def run_serve(argv: list[str]) -> int:
    """Run the HTTP service under uvicorn.

    Parameters
    ----------
    argv : list of str
        ``[--host HOST] [--port PORT] [--workers N] [--data-dir DIR] [--log-level LEVEL]``.
        Everything else is configured through ``FROD_*`` environment variables
        (:class:`service.settings.Settings`).

    Returns
    -------
    int
        Process exit status.
    """
    parser = argparse.ArgumentParser(prog="frod serve", description="Run the meshing service.")
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on "
                        "(default 127.0.0.1; 0.0.0.0 in a container)")
    parser.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")
    parser.add_argument("--workers", type=int, default=1,
                        help="server processes (default 1); jobs run in their own processes "
                             "either way, bounded by FROD_MAX_CONCURRENT_JOBS")
    parser.add_argument("--data-dir", help="job store folder (overrides FROD_DATA_DIR)")
    parser.add_argument("--log-level", default="info",
                        choices=["critical", "error", "warning", "info", "debug"])
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be at least 1")
    if args.data_dir:
        os.environ["FROD_DATA_DIR"] = args.data_dir

    import uvicorn
    from pydantic import ValidationError

    from .settings import Settings

    try:
        Settings()  # fail here, with a readable message, rather than inside a worker
    except ValidationError as exc:
        print(f"frod serve: invalid configuration:\n{exc}", file=sys.stderr)
        return 2
    _raise_open_file_limit()
    # No Server header: it would only tell an attacker which software to look up.
    uvicorn.run("service.app:create_app", factory=True, host=args.host, port=args.port,
                workers=args.workers, log_level=args.log_level, proxy_headers=True,
                timeout_graceful_shutdown=10, server_header=False)
    return 0


def _raise_open_file_limit(wanted: int = 65536) -> None:
    """Lift the soft limit of open files towards the hard one.

    Every connection is a file descriptor, and so is every pipe and database handle of the job
    supervisor: with a soft limit of 1024, a thousand idle connections would leave no room to
    start a job.
    """
    try:
        import resource
    except ImportError:  # not on POSIX: nothing to do
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = wanted if hard == resource.RLIM_INFINITY else min(wanted, hard)
    if soft != resource.RLIM_INFINITY and soft < target:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
        except (ValueError, OSError):
            pass


def run_worker(argv: list[str]) -> int:
    """Run an RQ worker for the ``rq`` backend (``FROD_REDIS_URL``).

    Parameters
    ----------
    argv : list of str
        ``[--burst] [--name NAME]``: ``--burst`` exits once the queue is empty.

    Returns
    -------
    int
        Process exit status.
    """
    parser = argparse.ArgumentParser(prog="frod worker",
                                     description="Run a meshing worker of the rq backend.")
    parser.add_argument("--burst", action="store_true", help="exit when the queue is empty")
    parser.add_argument("--name", help="worker name (default: generated)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: "
                        "%(message)s")
    from .queue._rq import run_rq_worker
    from .settings import Settings

    return run_rq_worker(Settings(), burst=args.burst, name=args.name)
