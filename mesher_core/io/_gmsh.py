"""Gmsh MSH 4.1 and 2.2 ASCII writers.

Both files carry the same physical groups: curve ``i`` of the mesh (in
``mesh.boundary_edges`` order) is the 1-D physical group with tag ``i + 1`` named after
the curve, holding its boundary edges as 2-node lines; the 2-D group ``fluid`` (tag
``C + 1`` for ``C`` curves) holds every triangle. Node ``k`` of the mesh has tag
``k + 1``; triangle ``t`` has element tag ``t + 1`` and the boundary lines follow, curve
by curve, with tags ``M + 1 ...``.

MSH 4.1 also needs a model topology. It is built from the mesh itself: a geometric
point at every node where curves meet or an open curve ends, one geometric curve per
mesh curve (bounded by its end points when open) and one surface. Each node is stored
in the block of the lowest-dimensional entity it lies on, as Gmsh itself does.
"""

from __future__ import annotations

from typing import BinaryIO

import numpy as np

from .._mesh import Mesh
from ._common import BoundaryLines, boundary_lines
from ._text import write_rows, write_text

__all__ = ["write_msh22", "write_msh41"]

_LINE, _TRIANGLE = 1, 2  # Gmsh element types
FLUID_GROUP = "fluid"


def _physical_names(lines: BoundaryLines) -> str:
    rows = [f'1 {i + 1} "{name}"' for i, name in enumerate(lines.names)]
    rows.append(f'2 {len(lines.names) + 1} "{FLUID_GROUP}"')
    return f"$PhysicalNames\n{len(rows)}\n" + "\n".join(rows) + "\n$EndPhysicalNames\n"


def _element_tags(mesh: Mesh, lines: BoundaryLines) -> tuple[np.ndarray, np.ndarray]:
    n_triangles = mesh.n_triangles
    triangle_tags = np.arange(1, n_triangles + 1, dtype=np.int64)
    line_tags = np.arange(n_triangles + 1, n_triangles + len(lines.edges) + 1, dtype=np.int64)
    return triangle_tags, line_tags


# --------------------------------------------------------------------------- MSH 2.2

def write_msh22(mesh: Mesh, stream: BinaryIO) -> None:
    """Write ``mesh`` as Gmsh MSH 2.2 ASCII (see the module docstring for the tags)."""
    lines = boundary_lines(mesh)
    fluid_tag = len(lines.names) + 1
    write_text(stream, "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n" + _physical_names(lines))

    write_text(stream, f"$Nodes\n{mesh.n_points}\n")
    node_tags = np.arange(1, mesh.n_points + 1, dtype=np.int64)
    write_rows(stream, "%d %r %r 0\n", [node_tags, mesh.points])
    write_text(stream, "$EndNodes\n")

    triangle_tags, line_tags = _element_tags(mesh, lines)
    write_text(stream, f"$Elements\n{len(triangle_tags) + len(line_tags)}\n")
    # Element row: tag type n_tags physical elementary nodes...; the surface is entity 1.
    write_rows(stream, f"%d {_TRIANGLE} 2 {fluid_tag} 1 %d %d %d\n",
               [triangle_tags, mesh.triangles + 1])
    curve_tags = lines.curve_id + 1
    write_rows(stream, f"%d {_LINE} 2 %d %d %d %d\n",
               [line_tags, curve_tags, curve_tags, lines.edges + 1])
    write_text(stream, "$EndElements\n")


# --------------------------------------------------------------------------- MSH 4.1

def _corner_nodes(mesh: Mesh, lines: BoundaryLines) -> np.ndarray:
    """Sorted nodes that need a geometric point: where two curves meet, where an open
    curve ends, or where a curve branches."""
    n_points = mesh.n_points
    curves_through = np.zeros(n_points, dtype=np.int64)
    is_corner = np.zeros(n_points, dtype=bool)
    for index in range(len(lines.names)):
        edges = lines.curve_edges(index)
        if not len(edges):
            continue
        degree = np.bincount(edges.ravel(), minlength=n_points)
        is_corner |= (degree != 0) & (degree != 2)
        curves_through += degree > 0
    is_corner |= curves_through > 1
    return np.flatnonzero(is_corner)


def _bounding_box(coordinates: np.ndarray) -> list[float]:
    if not len(coordinates):
        return [0.0] * 6
    # Column by column: NumPy reduces an (n, 2) array along axis 0 about 20 times slower.
    x, y = coordinates[:, 0], coordinates[:, 1]
    return [float(x.min()), float(y.min()), 0.0, float(x.max()), float(y.max()), 0.0]


def _write_entities(stream: BinaryIO, mesh: Mesh, lines: BoundaryLines,
                    corners: np.ndarray, point_tag_of: np.ndarray) -> None:
    n_curves = len(lines.names)
    write_text(stream, f"$Entities\n{len(corners)} {n_curves} 1 0\n")
    # Point row: tag x y z n_physical_tags (the points belong to no physical group).
    write_rows(stream, "%d %r %r 0 0\n",
               [np.arange(1, len(corners) + 1, dtype=np.int64), mesh.points[corners]])

    curve_rows = []
    for index in range(n_curves):
        edges = lines.curve_edges(index)
        box = " ".join(repr(v) for v in _bounding_box(mesh.points[np.unique(edges)]))
        bounding_points = []
        if len(edges) and edges[0, 0] != edges[-1, 1]:
            start, end = point_tag_of[edges[0, 0]], point_tag_of[edges[-1, 1]]
            # Gmsh's convention: the end point carries a minus sign.
            bounding_points = [p for p in (int(start), -int(end)) if p != 0]
        curve_rows.append(f"{index + 1} {box} 1 {index + 1} {len(bounding_points)}"
                          + "".join(f" {p}" for p in bounding_points))
    surface_box = " ".join(repr(v) for v in _bounding_box(mesh.points))
    # A wake lies inside the fluid: it is embedded in the surface, not part of its border.
    border = [i + 1 for i, kind in enumerate(lines.kinds) if kind != "wake"]
    surface_row = (f"1 {surface_box} 1 {n_curves + 1} {len(border)}"
                   + "".join(f" {c}" for c in border))
    write_text(stream, "".join(row + "\n" for row in curve_rows) + surface_row
               + "\n$EndEntities\n")


def _node_blocks(mesh: Mesh, lines: BoundaryLines, corners: np.ndarray
                 ) -> list[tuple[int, int, np.ndarray]]:
    """``(dim, entity tag, nodes)`` for every non-empty node block."""
    n_points = mesh.n_points
    assigned = np.zeros(n_points, dtype=bool)
    blocks = [(0, i + 1, corners[i:i + 1]) for i in range(len(corners))]
    assigned[corners] = True
    for index in range(len(lines.names)):
        nodes = np.unique(lines.curve_edges(index))
        nodes = nodes[~assigned[nodes]]
        assigned[nodes] = True
        if len(nodes):
            blocks.append((1, index + 1, nodes))
    rest = np.flatnonzero(~assigned)
    if len(rest):
        blocks.append((2, 1, rest))
    return blocks


def _write_nodes(stream: BinaryIO, mesh: Mesh, blocks) -> None:
    n_points = mesh.n_points
    write_text(stream, f"$Nodes\n{len(blocks)} {n_points} {min(1, n_points)} {n_points}\n")
    for dim, tag, nodes in blocks:
        write_text(stream, f"{dim} {tag} 0 {len(nodes)}\n")
        write_rows(stream, "%d\n", [nodes + 1])
        write_rows(stream, "%r %r 0\n", [mesh.points[nodes]])
    write_text(stream, "$EndNodes\n")


def _write_elements(stream: BinaryIO, mesh: Mesh, lines: BoundaryLines) -> None:
    triangle_tags, line_tags = _element_tags(mesh, lines)
    blocks = []
    if len(triangle_tags):
        blocks.append((2, 1, _TRIANGLE, triangle_tags, mesh.triangles))
    for index in range(len(lines.names)):
        lo, hi = lines.offsets[index], lines.offsets[index + 1]
        if hi > lo:
            blocks.append((1, index + 1, _LINE, line_tags[lo:hi], lines.edges[lo:hi]))
    n_elements = len(triangle_tags) + len(line_tags)
    write_text(stream, f"$Elements\n{len(blocks)} {n_elements} {min(1, n_elements)} {n_elements}\n")
    for dim, entity, element_type, tags, nodes in blocks:
        write_text(stream, f"{dim} {entity} {element_type} {len(tags)}\n")
        template = "%d" + " %d" * nodes.shape[1] + "\n"
        write_rows(stream, template, [tags, nodes + 1])
    write_text(stream, "$EndElements\n")


def write_msh41(mesh: Mesh, stream: BinaryIO) -> None:
    """Write ``mesh`` as Gmsh MSH 4.1 ASCII (see the module docstring for the layout)."""
    lines = boundary_lines(mesh)
    corners = _corner_nodes(mesh, lines)
    point_tag_of = np.zeros(mesh.n_points, dtype=np.int64)  # 0: not a geometric point
    point_tag_of[corners] = np.arange(1, len(corners) + 1)

    write_text(stream, "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n" + _physical_names(lines))
    _write_entities(stream, mesh, lines, corners, point_tag_of)
    _write_nodes(stream, mesh, _node_blocks(mesh, lines, corners))
    _write_elements(stream, mesh, lines)
