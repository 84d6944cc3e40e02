"""``generate``: one entry point over the meshing engines."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

from ._baseline import DEFAULT_TRIANGLE_OPTIONS, triangle_available, triangle_mesh
from ._exceptions import EngineUnavailable
from ._geometry import Geometry, load_geometry
from ._frod import SMOOTHING_SWEEPS, frod_mesh
from ._mesh import Mesh

__all__ = ["ENGINES", "Progress", "available_engines", "generate"]

ENGINES = ("frod", "triangle")


@dataclass(frozen=True)
class Progress:
    """A progress report: the stage, frontal rows done, nodes inserted, triangles so far."""

    stage: str
    rows: int = 0
    nodes: int = 0
    triangles: int = 0


ProgressCallback = Callable[[Progress], None]


def available_engines() -> tuple[str, ...]:
    """The engines that can run here (``triangle`` only when its package is installed)."""
    return tuple(e for e in ENGINES if e != "triangle" or triangle_available())


def generate(geometry, engine: str = "frod", *, progress: ProgressCallback | None = None,
             should_cancel: Callable[[], bool] | None = None,
             max_triangles: int | None = None, **options) -> Mesh:
    """Mesh a geometry.

    Parameters
    ----------
    geometry : Geometry, dict, str or path
        A validated :class:`Geometry`, or anything :func:`load_geometry` accepts.
    engine : {"frod", "triangle"}
        ``"frod"``: the Frontal Delaunay Method. ``"triangle"``: Shewchuk's Triangle with
        ``pq30`` (the baseline; needs the optional ``triangle`` package).
    progress : callable, optional
        Called with :class:`Progress` after each stage and each frontal row.
    should_cancel : callable, optional
        Polled between frontal rows; when it returns True, :class:`MeshingCancelled` is raised.
    max_triangles : int, optional
        Budget; exceeding it raises :class:`MeshLimitExceeded`.
    **options
        Engine options: for ``frod``, ``spacing_exponent`` (1: linear spacing interpolation,
        q < 1 a power law) and ``smoothing_sweeps`` (default 2; 0: off); for ``triangle``,
        ``triangle_options`` (switches string).

    Returns
    -------
    Mesh
    """
    if not isinstance(geometry, Geometry):
        geometry = load_geometry(geometry)
    started = time.perf_counter()
    if engine == "triangle":
        mesh = triangle_mesh(geometry, options.get("triangle_options", DEFAULT_TRIANGLE_OPTIONS),
                             max_triangles=max_triangles)
    elif engine == "frod":
        mesh = frod_mesh(geometry, progress=progress, should_cancel=should_cancel,
                         max_triangles=max_triangles,
                         spacing_exponent=options.get("spacing_exponent", 1.0),
                         smoothing_sweeps=options.get("smoothing_sweeps", SMOOTHING_SWEEPS))
    else:
        raise EngineUnavailable(f"unknown engine {engine!r}; expected one of {', '.join(ENGINES)}")
    info = dict(mesh.info)
    info["seconds"] = time.perf_counter() - started
    mesh = Mesh(mesh.points, mesh.triangles, mesh.boundary_edges, mesh.curve_kinds,
                mesh.cell_data, info)
    if progress is not None:
        progress(Progress("done", rows=int(mesh.info.get("rows", 0)), nodes=mesh.n_points,
                          triangles=mesh.n_triangles))
    return mesh
