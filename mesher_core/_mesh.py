"""The immutable triangular mesh every engine returns and every writer reads."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

__all__ = ["Mesh"]


def _frozen(array: np.ndarray, dtype) -> np.ndarray:
    out = np.array(array, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Mesh:
    """A 2-D triangular mesh with named boundaries.

    Parameters
    ----------
    points : (N, 2) float64 array
        Node coordinates. The first nodes are the geometry's boundary nodes, in curve order.
    triangles : (M, 3) int64 array
        Node indices of each triangle, counter-clockwise.
    boundary_edges : mapping of str to (E, 2) int64 array
        For each curve name, its edges as node index pairs in the curve's direction.
    curve_kinds : mapping of str to str
        For each curve name, its kind (``wall``, ``farfield``, ``wake``, ``boundary``).
    cell_data : mapping of str to (M,) array
        Optional per-triangle data; engines may add ``layer`` (stretched layer index, -1 outside
        the layers) and ``protected`` (1 for cells where the Delaunay proofs do not apply).
    info : mapping
        Free-form facts about how the mesh was made (engine, timings, counters).

    All arrays are copied and made read-only: a ``Mesh`` never changes after construction.
    """

    points: np.ndarray
    triangles: np.ndarray
    boundary_edges: Mapping[str, np.ndarray]
    curve_kinds: Mapping[str, str]
    cell_data: Mapping[str, np.ndarray] = field(default_factory=dict)
    info: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        points = _frozen(self.points, np.float64)
        triangles = _frozen(self.triangles, np.int64)
        if points.ndim != 2 or points.shape[1] != 2:
            raise ValueError("points must have shape (N, 2)")
        if triangles.ndim != 2 or triangles.shape[1] != 3:
            raise ValueError("triangles must have shape (M, 3)")
        edges = {name: _frozen(np.asarray(e).reshape(-1, 2), np.int64)
                 for name, e in self.boundary_edges.items()}
        cells = {name: _frozen(v, np.asarray(v).dtype) for name, v in self.cell_data.items()}
        for name, values in cells.items():
            if values.shape[0] != triangles.shape[0]:
                raise ValueError(f"cell_data[{name!r}] has {values.shape[0]} values, "
                                 f"expected {triangles.shape[0]}")
        if set(self.curve_kinds) != set(edges):
            raise ValueError("curve_kinds and boundary_edges must name the same curves")
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "triangles", triangles)
        object.__setattr__(self, "boundary_edges", MappingProxyType(edges))
        object.__setattr__(self, "curve_kinds", MappingProxyType(dict(self.curve_kinds)))
        object.__setattr__(self, "cell_data", MappingProxyType(cells))
        object.__setattr__(self, "info", MappingProxyType(dict(self.info)))

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def curve_names(self) -> tuple[str, ...]:
        return tuple(self.boundary_edges)

    def areas(self) -> np.ndarray:
        """Signed area of every triangle (positive for counter-clockwise)."""
        p = self.points[self.triangles]
        d1 = p[:, 1] - p[:, 0]
        d2 = p[:, 2] - p[:, 0]
        return 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
