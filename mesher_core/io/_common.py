"""What every writer needs from a mesh: validation and the boundary edges as one table."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._mesh import Mesh

__all__ = ["BoundaryLines", "boundary_lines", "check_writable"]


@dataclass(frozen=True, eq=False)
class BoundaryLines:
    """The boundary edges of all curves, concatenated in the mesh's curve order.

    Attributes
    ----------
    names, kinds : tuple of str
        Curve names and kinds; curve ``i`` is ``names[i]``.
    edges : (E, 2) int64 array
        Node index pairs of every boundary edge.
    curve_id : (E,) int64 array
        Index of the curve each edge belongs to.
    offsets : (C + 1,) int64 array
        Curve ``i`` owns ``edges[offsets[i]:offsets[i + 1]]``.
    """

    names: tuple[str, ...]
    kinds: tuple[str, ...]
    edges: np.ndarray
    curve_id: np.ndarray
    offsets: np.ndarray

    def curve_edges(self, index: int) -> np.ndarray:
        """Edges of curve ``index``."""
        return self.edges[self.offsets[index]:self.offsets[index + 1]]


def boundary_lines(mesh: Mesh) -> BoundaryLines:
    """Gather ``mesh.boundary_edges`` into one table (see :class:`BoundaryLines`)."""
    names = tuple(mesh.boundary_edges)
    per_curve = [mesh.boundary_edges[name] for name in names]
    counts = np.array([len(e) for e in per_curve], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    edges = (np.concatenate(per_curve).astype(np.int64) if per_curve
             else np.empty((0, 2), dtype=np.int64))
    curve_id = np.repeat(np.arange(len(names), dtype=np.int64), counts)
    kinds = tuple(str(mesh.curve_kinds[name]) for name in names)
    return BoundaryLines(names, kinds, edges, curve_id, offsets)


def check_writable(mesh: Mesh) -> None:
    """Refuse meshes no format can represent faithfully.

    Raises
    ------
    TypeError
        If ``mesh`` is not a :class:`~mesher_core.Mesh`.
    ValueError
        If a coordinate is not finite, a triangle or edge names a node that does not
        exist, or a curve name is empty or contains a quote, newline or control
        character (it would break the Gmsh and legacy VTK files).
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"expected a Mesh, got {type(mesh).__name__}")
    if not np.isfinite(mesh.points).all():
        bad = int(np.flatnonzero(~np.isfinite(mesh.points).all(axis=1))[0])
        raise ValueError(f"node {bad} has a non-finite coordinate: {mesh.points[bad].tolist()}")
    n_points = mesh.n_points
    tables = {"triangles": mesh.triangles,
              **{f"boundary_edges[{name!r}]": e for name, e in mesh.boundary_edges.items()}}
    for what, table in tables.items():
        if table.size and (table.min() < 0 or table.max() >= n_points):
            raise ValueError(f"{what} refers to nodes outside 0..{n_points - 1}")
    for name in mesh.boundary_edges:
        if not name or '"' in name or any(ord(c) < 32 for c in name):
            raise ValueError(f"curve name {name!r} cannot be written: it must be non-empty and "
                             "contain no quote or control character")
