"""The comparison baseline: Shewchuk's Triangle through the optional ``triangle`` package."""

from __future__ import annotations

import numpy as np

from ._exceptions import EngineUnavailable, MeshLimitExceeded
from ._geometry import Geometry
from ._initial import initial_triangulation
from ._mesh import Mesh


def boundary_edges(geometry: Geometry) -> dict[str, np.ndarray]:
    """Boundary edges of every curve, as node pairs in the curve's direction."""
    graph = geometry.boundary_graph()
    return {curve.name: graph.segments[graph.segment_curve == k]
            for k, curve in enumerate(geometry.curves)}

__all__ = ["triangle_available", "triangle_mesh", "DEFAULT_TRIANGLE_OPTIONS"]

#: Constrained quality mesh with a 30 degree minimum angle and no Steiner points on any
#: segment ("YY"): the format's rule that boundary nodes are the user's. One "Y" keeps only
#: the segments on the domain's boundary, and Triangle split wake segments (fluid on both
#: sides), whose edges were then missing from the mesh.
DEFAULT_TRIANGLE_OPTIONS = "pq30YY"


def triangle_available() -> bool:
    try:
        import triangle  # noqa: F401
    except ImportError:
        return False
    return True


def _hole_points(geometry: Geometry) -> np.ndarray:
    """One point inside every region outside the fluid but inside the outer loop.

    Triangle eats triangles from hole points; the centroids of our own classified
    constrained triangulation's outside triangles are such points, one per triangle, which
    is more than needed but never wrong.
    """
    tri, _ = initial_triangulation(geometry)
    everything = tri.triangles(include_outside=True)
    inside = {tuple(t) for t in tri.triangles().tolist()}
    outside = np.array([t for t in everything.tolist() if tuple(t) not in inside], dtype=np.int64)
    if outside.size == 0:
        return np.empty((0, 2))
    return tri.points()[outside].mean(axis=1)


def triangle_mesh(geometry: Geometry, options: str = DEFAULT_TRIANGLE_OPTIONS,
                  max_triangles: int | None = None) -> Mesh:
    """Mesh ``geometry`` with Triangle; boundary edges keep their curve names.

    Parameters
    ----------
    geometry : Geometry
        A validated geometry.
    options : str
        Triangle switches; must include ``p`` (a planar straight line graph). ``YY`` is
        completed if missing, so no Steiner points land on any curve, wakes included.
    max_triangles : int, optional
        Fail with :class:`MeshLimitExceeded` above this many triangles.
    """
    try:
        import triangle
    except ImportError as exc:
        raise EngineUnavailable("the 'triangle' engine needs the optional package "
                                "'triangle' (pip install frod[baseline])") from exc
    if "p" not in options:
        options = "p" + options
    options += "Y" * max(0, 2 - options.count("Y"))
    graph = geometry.boundary_graph()
    data = {
        # copies: Triangle's wrapper wants writable buffers, the graph's arrays are frozen
        "vertices": np.array(graph.points, dtype=np.float64),
        "segments": np.array(graph.segments, dtype=np.int32),
        "segment_markers": (np.asarray(graph.segment_curve, dtype=np.int32) + 1).reshape(-1, 1),
    }
    holes = _hole_points(geometry)
    if len(holes):
        data["holes"] = holes
    out = triangle.triangulate(data, options)
    triangles = np.asarray(out["triangles"], dtype=np.int64)
    if max_triangles is not None and len(triangles) > max_triangles:
        raise MeshLimitExceeded(f"Triangle made {len(triangles)} triangles, more than the limit "
                                f"of {max_triangles}")
    return Mesh(
        points=out["vertices"],
        triangles=triangles,
        boundary_edges=boundary_edges(geometry),
        curve_kinds={c.name: c.kind for c in geometry.curves},
        info={"engine": "triangle", "triangle_options": options},
    )
