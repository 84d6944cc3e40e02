"""Imported once by every process that job processes are forked from (the embedded backend's
fork server, an RQ worker before it forks its work horses): meshes a tiny square, packs it and
writes it in every download format, so that the lazy imports and first-call set-up of the
mesher and of the writers are done there, once, instead of in every job.

A job forked from a process that never meshed pays them again each time (about 50 ms of CPU
for a job whose meshing takes 10 ms). The writers' share is NumPy's masked-array module, which
``numpy.unique`` imports on its first call: 16 ms of every naca0012-euler job's MSH 4.1 file
(25 -> 9 ms) while only the mesher was warmed here.
"""

from __future__ import annotations

import gc
import io
import logging

import mesher_core

from ._results import pack_mesh
from ._runner import run_mesh_job

__all__ = ["warm_mesher"]

_SQUARE = {"format": "frod.geometry/1",
           "curves": [{"name": "outer", "kind": "boundary", "closed": True,
                       "points": [[0, 0], [1, 0], [1, 1], [0, 1]]}]}


def warm_mesher(engines: tuple[str, ...] = ("frod", "triangle")) -> None:
    """Mesh (and measure) a unit square with each engine, then pack and write the mesh in
    every format; failures are only logged."""
    log = logging.getLogger("service.job")
    mesh = None
    for engine in engines:
        try:
            mesh, _ = run_mesh_job(_SQUARE, engine, None, None)
        except Exception:  # noqa: BLE001 - a warm-up must never stop the process it warms
            log.warning("warming up the %s engine failed", engine, exc_info=True)
    if mesh is None:
        return
    try:
        pack_mesh(mesh)
        for fmt in mesher_core.FORMATS:
            mesher_core.write_mesh(mesh, io.BytesIO(), fmt)
    except Exception:  # noqa: BLE001 - as above
        log.warning("warming up the mesh writers failed", exc_info=True)


warm_mesher()

# Everything above now lives in the permanent generation: a job process's garbage collections
# never visit (and so never copy) the pages of the objects it inherits. Measured in a fork
# server's child up to its target (100 children, a test script as the main module): 1,620 page
# faults and 7.5 ms of CPU before, 1,120 and 6.1 ms frozen.
gc.freeze()
