"""The initial triangulation: constrained Delaunay triangulation of the boundary nodes.

It is both FroD's starting mesh and its background mesh (algorithm page, pipeline step 1).
"""

from __future__ import annotations

import numpy as np

from ._exceptions import GeometryError, TriangulationError
from ._geometry import BoundaryGraph, Geometry
from .kernel._cdt_cy import Triangulation

__all__ = ["initial_triangulation"]


def initial_triangulation(geometry: Geometry) -> tuple[Triangulation, BoundaryGraph]:
    """Triangulate the boundary nodes, recover every segment and flag the outside.

    Vertex ``i`` of the returned triangulation is boundary node ``i`` of
    ``geometry.boundary_graph()``; curve id ``k`` on a constrained edge is ``geometry.curves[k]``.

    Raises
    ------
    GeometryError
        When the boundary cannot be triangulated as given (crossing or touching segments that
        the loader did not catch), naming the curve and point.
    """
    graph = geometry.boundary_graph()
    tri = Triangulation()
    ids = tri.insert_points(graph.points)
    if not np.array_equal(ids, np.arange(len(ids))):
        raise TriangulationError("boundary nodes must be distinct")
    try:
        tri.insert_segments(graph.segments, graph.segment_curve)
    except TriangulationError as exc:
        segment = getattr(exc, "segment", None)
        if segment is None:
            raise
        curve_index = int(graph.segment_curve[segment])
        curve = geometry.curves[curve_index]
        first = graph.segments[segment, 0]
        point = int(np.flatnonzero(graph.curve_nodes[curve_index] == first)[0])
        raise GeometryError(f"segment {point} cannot be part of the mesh: it {exc.reason} "
                            "another boundary", curve=curve.name, point=point,
                            pointer=f"/curves/{curve_index}/points/{point}") from exc
    tri.classify([curve.kind != "wake" for curve in geometry.curves])
    return tri, graph
