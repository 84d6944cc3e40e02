"""Imported once by every process that job processes are forked from (the embedded backend's
fork server, an RQ worker before it forks its work horses): meshes a tiny square, so that the
mesher's lazy imports and first-call set-up are done there, once, instead of in every job.

A job forked from a process that never meshed pays them again each time (about 50 ms of CPU
for a job whose meshing takes 10 ms).
"""

from __future__ import annotations

import logging

from ._runner import run_mesh_job

__all__ = ["warm_mesher"]

_SQUARE = {"format": "frod.geometry/1",
           "curves": [{"name": "outer", "kind": "boundary", "closed": True,
                       "points": [[0, 0], [1, 0], [1, 1], [0, 1]]}]}


def warm_mesher(engines: tuple[str, ...] = ("frod", "triangle")) -> None:
    """Mesh (and measure) a unit square with each engine; failures are only logged."""
    for engine in engines:
        try:
            run_mesh_job(_SQUARE, engine, None, None)
        except Exception:  # noqa: BLE001 - a warm-up must never stop the process it warms
            logging.getLogger("service.job").warning("warming up the %s engine failed",
                                                     engine, exc_info=True)


warm_mesher()
