"""The background mesh: boundary spacing, illicit-liaison repair, the spacing field.

Algorithm page, pipeline steps 2 and 3: the constrained triangulation of the boundary nodes
carries ``h`` (the mean length of a node's boundary faces), interpolated linearly inside each
triangle. Where a background triangle joins two curves the user wants disconnected, the fine
spacing of one would leak across the gap; background nodes at the largest ill-connecting
circumcentres break those connections. Any background edge much longer than the spacing at
both its ends (one that spans a concave pocket, or joins two bodies nobody disconnected) gets
nodes along it the same way, so that fine spacing does not run along it either, and a wall
face beside which the interpolated spacing falls far below the face's own length gets a node
off it that carries that length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._geometry import BoundaryGraph, Geometry
from .._initial import initial_triangulation
from ..kernel._cdt_cy import Triangulation
from ..wedges._law import longest_wall_face
from ._spacing_cy import GRADIENT_LIMIT, SpacingField

__all__ = ["Background", "boundary_spacing", "build_background", "limit_gradient"]

#: A background edge longer than this many times the larger spacing of its ends gets a node at
#: its middle (see :func:`_split_long_liaisons`) ...
LIAISON_RATIO = 50.0
#: ... where the spacing a disconnect repair node would get is this many times the interpolated
#: one or more ...
LIAISON_GAIN = 1.5
#: ... and at most this many in all.
MAX_LIAISON_NODES = 2000
#: Repair gives up after this many background nodes per disconnect pair (a safety net: the
#: paper needed one node between main element and flap).
MAX_REPAIR_NODES_PER_PAIR = 500


@dataclass(frozen=True, eq=False)
class Background:
    """The background mesh and its spacing field.

    Attributes
    ----------
    triangulation : Triangulation
        Boundary nodes plus repair nodes.
    h : ndarray
        Spacing at every background vertex.
    spacing : SpacingField
        ``h`` interpolated (walk location, linear or power law).
    repair_nodes : int
        Background nodes added by the illicit-liaison repair (``disconnect`` pairs).
    liaison_nodes : int
        Background nodes added in the middle of long edges (:func:`_split_long_liaisons`).
    face_nodes : int
        Background nodes added off wall faces (:func:`_honour_faces`).
    unrepaired : int
        Illicit triangles left when the repair gave up (0 normally).
    mean_gradient : float
        Area-weighted mean ``|grad h|`` of the initial triangulation.
    """

    triangulation: Triangulation
    h: np.ndarray
    spacing: SpacingField
    repair_nodes: int
    unrepaired: int
    mean_gradient: float
    liaison_nodes: int = 0
    face_nodes: int = 0

    def estimated_triangles(self) -> float:
        """About how many triangles an isotropic mesh of this spacing has.

        An equilateral triangle of side h covers sqrt(3)/4 h^2; each background triangle
        contributes its area over that, with h the mean of its corners'.
        """
        points = self.triangulation.points()
        triangles = self.triangulation.triangles()
        a, b, c = (points[triangles[:, k]] for k in range(3))
        area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                            - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
        h = self.h[triangles].mean(axis=1)
        return float(np.sum(area / (np.sqrt(3.0) / 4.0 * h * h)))


def boundary_spacing(graph: BoundaryGraph) -> np.ndarray:
    """``h`` at each boundary node: the mean length of its boundary faces."""
    seg = graph.segments
    length = np.hypot(*(graph.points[seg[:, 1]] - graph.points[seg[:, 0]]).T)
    total = np.zeros(len(graph.points))
    count = np.zeros(len(graph.points))
    np.add.at(total, seg[:, 0], length)
    np.add.at(total, seg[:, 1], length)
    np.add.at(count, seg[:, 0], 1)
    np.add.at(count, seg[:, 1], 1)
    return total / np.maximum(count, 1)


def _triangle_edges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every triangle's three edges (an interior edge twice, once each way) as ``(3T, 2)``
    vertex pairs, and the triangle's corner opposite each."""
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    opposite = np.concatenate([triangles[:, 2], triangles[:, 0], triangles[:, 1]])
    return edges, opposite


def _repair_spacing(h_min, radius, gradient: float):
    """The spacing of a repair node (algorithm page, step 3): the finest spacing it separates,
    grown by half the mean gradient over ``radius``."""
    return h_min + 0.5 * gradient * radius


def _circumcircles(points: np.ndarray, triangles: np.ndarray):
    a, b, c = (points[triangles[:, k]] for k in range(3))
    bx, by = (b - a).T
    cx, cy = (c - a).T
    d = 2.0 * (bx * cy - by * cx)
    b2 = bx * bx + by * by
    c2 = cx * cx + cy * cy
    ux = (cy * b2 - by * c2) / d
    uy = (bx * c2 - cx * b2) / d
    centre = a + np.column_stack([ux, uy])
    return centre, np.hypot(ux, uy)


def _mean_gradient(points: np.ndarray, triangles: np.ndarray, h: np.ndarray) -> float:
    a, b, c = (points[triangles[:, k]] for k in range(3))
    ha, hb, hc = (h[triangles[:, k]] for k in range(3))
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    gx = ((hb - ha) * (c[:, 1] - a[:, 1]) - (hc - ha) * (b[:, 1] - a[:, 1])) / det
    gy = ((hc - ha) * (b[:, 0] - a[:, 0]) - (hb - ha) * (c[:, 0] - a[:, 0])) / det
    area = 0.5 * np.abs(det)
    return float(np.sum(np.hypot(gx, gy) * area) / max(np.sum(area), 1e-300))


def _illicit(triangles: np.ndarray, membership: np.ndarray, pairs) -> np.ndarray:
    """Triangles with an edge that joins the two curves of a disconnect pair.

    A node on both curves (a wake starting on its wall) joins nothing: its edges are the
    curves' own, not a liaison across a gap.
    """
    bad = np.zeros(len(triangles), dtype=bool)
    for i, j in pairs:
        only_i = membership[:, i] & ~membership[:, j]
        only_j = membership[:, j] & ~membership[:, i]
        for u, v in ((0, 1), (1, 2), (2, 0)):
            a = triangles[:, u]
            b = triangles[:, v]
            bad |= (only_i[a] & only_j[b]) | (only_j[a] & only_i[b])
    return bad


def limit_gradient(points: np.ndarray, triangles: np.ndarray, h: np.ndarray,
                   limit: float = GRADIENT_LIMIT, keep: int = 0) -> np.ndarray:
    """Lower ``h`` until ``h[j] <= h[i] + limit * |x_i - x_j|`` along every background edge,
    then give the first ``keep`` vertices their own values back.

    Vertex values that grow faster than ``limit`` between neighbours (a repair node next to a
    trailing edge) would make the interpolated spacing jump within a few cells. Relaxation
    over the edges converges in as many sweeps as the longest chain of corrections.

    The kept vertices are the boundary nodes: their ``h`` is the user's own spacing (the mean
    of their faces). Lowered, the end of a coarse face beside fine ones (a blunt base, the flat
    back of a D-shaped body) took the fine spacing of its neighbours, so did the whole region
    in front of the face, and the fronts ran along it at a fraction of its length, leaving a
    fan of flat cells on the face (which is never split). The nodes the background adds are
    still limited from the lowered field, as before.
    """
    given = np.array(h, dtype=np.float64)
    h = given.copy()
    if not np.isfinite(limit) or len(triangles) == 0:
        return h
    edges, _ = _triangle_edges(triangles)
    length = np.hypot(*(points[edges[:, 1]] - points[edges[:, 0]]).T)
    for _ in range(len(h)):
        before = h.copy()
        np.minimum.at(h, edges[:, 1], h[edges[:, 0]] + limit * length)
        np.minimum.at(h, edges[:, 0], h[edges[:, 1]] + limit * length)
        if np.array_equal(before, h):
            break
    if keep:
        h[:keep] = given[:keep]
    return h


def _add_stretched_rim(tri: Triangulation, geometry: Geometry, graph: BoundaryGraph,
                       h: list) -> int:
    """Background nodes at the edge of the stretched layer (algorithm page, step 4).

    Each initial triangle on a wall or wake face whose circumradius reaches the layer thickness
    gets a node at that distance from the face. It carries the size of the outermost wedges
    there, ``max(h, H)`` (``H`` the longest wall face, which the layer law grows the cells to):
    the isotropic spacing then starts growing at the layer's edge rather than at the wall, so
    the isotropic cells meet the outermost wedges at their size, and a trailing edge's fine
    faces do not seed fine spots a layer thickness away.
    """
    delta = geometry.layers.thickness
    kinds = np.array([c.kind for c in geometry.curves])
    longest = longest_wall_face(kinds, graph)
    if longest is None:
        return 0
    points = tri.points()
    triangles = tri.triangles()
    _, radius = _circumcircles(points, triangles)
    # Wall and wake faces, both ways, as keys a * n + b of directed edges; every edge of each
    # triangle big enough, in triangle order then edge order (the order the nodes go in).
    n = np.int64(len(points))
    faces = graph.segments[np.isin(kinds[graph.segment_curve], ["wall", "wake"])].astype(np.int64)
    face_keys = np.concatenate([faces[:, 0] * n + faces[:, 1], faces[:, 1] * n + faces[:, 0]])
    u = triangles.astype(np.int64)
    v = np.roll(u, -1, axis=1)
    on_face = np.isin(u * n + v, face_keys) & (radius >= delta)[:, None]
    tails, heads = u[on_face], v[on_face]
    pu, pv = points[tails], points[heads]
    d = pv - pu
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
    nodes = 0.5 * (pu + pv) + delta * normal   # a layer thickness into the triangle (CCW)
    added = 0
    for (x, y), a, b in zip(nodes.tolist(), tails.tolist(), heads.tolist()):
        if tri.insert_point(x, y) >= 0:
            h.append(max(0.5 * (h[a] + h[b]), longest))
            added += 1
    return added


def _split_long_liaisons(tri: Triangulation, h: list, gradient: float) -> int:
    """Background nodes in the middle of edges much longer than the spacing at their ends.

    Such an edge joins distant parts of the boundary that are both finely spaced (the leading
    and trailing edge of an aerofoil across the pocket of a concave lower surface, the blades
    of a cascade, two elements of a high-lift set without ``disconnect``). Interpolated along
    it, ``h`` stays as fine as its ends all the way across: the fronts filled a strip of the
    fluid with cells of the trailing edge's size (2-9 times the triangles). The node gets the
    spacing an illicit liaison's repair node gets (algorithm page, step 3), and is only added
    where that is well above the interpolated spacing; splitting repeats until no such edge
    is left.
    """
    added = 0
    refused: set[tuple[int, int]] = set()  # on a boundary face: never split
    while added < MAX_LIAISON_NODES:
        points = tri.points()
        triangles = tri.triangles()
        h_array = np.asarray(h)
        edges, _ = _triangle_edges(triangles)
        edges = edges[edges[:, 0] < edges[:, 1]]  # an interior edge once (a face maybe not)
        length = np.hypot(*(points[edges[:, 1]] - points[edges[:, 0]]).T)
        ends = h_array[edges]
        long = np.flatnonzero(length > LIAISON_RATIO * ends.max(axis=1))
        long = np.array([k for k in long.tolist() if tuple(edges[k]) not in refused],
                        dtype=np.int64)
        if long.size == 0:
            break
        middle = 0.5 * (points[edges[long, 0]] + points[edges[long, 1]])
        grown = _repair_spacing(ends[long].min(axis=1), 0.5 * length[long], gradient)
        interpolated = SpacingField(tri, h_array)(middle)
        # Only where the field is much finer there than the repair's value: elsewhere (a body
        # joined to a finely spaced far field 50 spacings away) a node would change nothing.
        coarser = grown > LIAISON_GAIN * interpolated
        if not coarser.any():
            break
        long, middle, h_new = long[coarser], middle[coarser], grown[coarser]
        # Longest first: splitting them shortens the others around them.
        order = np.argsort(-length[long])[:MAX_LIAISON_NODES - added]
        for k, (x, y), value in zip(long[order].tolist(), middle[order].tolist(),
                                    h_new[order].tolist()):
            if tri.insert_point(x, y) >= 0:
                h.append(value)
                added += 1
            else:
                refused.add(tuple(edges[k]))
    return added


#: Off each boundary face, at the apex height of an equilateral cell on it ...
FACE_APEX = 0.87
#: ... the spacing may not be below this share of the face's length: else a node goes there.
FACE_SHARE = 0.5


def _honour_faces(tri: Triangulation, graph: BoundaryGraph, kinds: np.ndarray,
                  h: list) -> int:
    """Background nodes off the wall faces whose neighbourhood interpolates a much finer spacing.

    A trailing edge's background triangles fan out from its node over the faces beside it
    (slivers, where a cambered aerofoil's lower surface is concave, and all along a cusp's thin
    tail): inside them ``h`` falls from the faces' length to the trailing edge's within a
    fraction of a face, and the cells on those faces, 3-4 times finer than the faces, came out
    at 120-139 degrees. A node at the apex of an equilateral cell on such a face carries the
    face's length. It goes no further than half way across the fluid straight off the face
    (:meth:`Triangulation.ray_reach`: up to the next boundary, another body across a gap), so
    that it never jumps a narrow gap; bounding it by the third corner of the face's own
    background triangle instead put it on the face itself wherever that triangle is a sliver,
    which is where it is needed (a cusped Joukowski aerofoil: 129.7 -> 102.5 degrees). Only
    walls: a far field's or an inlet's long faces may well have finer cells beside them.
    """
    points = tri.points()
    triangles = tri.triangles()
    on_wall = np.flatnonzero(kinds[graph.segment_curve] == "wall")
    if not len(on_wall) or not len(triangles):
        return 0
    seg = graph.segments[on_wall]
    # The fluid side of each face: the third corner of the background triangle(s) on it.
    n = np.int64(len(points))
    edges, third = _triangle_edges(triangles)
    keys = np.minimum(edges[:, 0], edges[:, 1]) * n + np.maximum(edges[:, 0], edges[:, 1])
    order = np.argsort(keys)
    keys, third = keys[order], third[order]
    wanted = np.minimum(seg[:, 0], seg[:, 1]) * n + np.maximum(seg[:, 0], seg[:, 1])
    first, last = np.searchsorted(keys, wanted, "left"), np.searchsorted(keys, wanted, "right")
    face = np.flatnonzero(last > first)   # a wall has the fluid on one side
    corner = third[first[face]]
    a, b = points[seg[face, 0]], points[seg[face, 1]]
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None]
    middle = 0.5 * (a + b)
    # the fluid's side of each face: towards the third corner of its background triangle
    offset = np.einsum("ij,ij->i", points[corner] - middle, normal)
    keep = offset != 0
    faces, middle, length = seg[face][keep], middle[keep], length[keep]
    into_fluid = np.sign(offset)[keep][:, None] * normal[keep]
    field = SpacingField(tri, np.asarray(h))
    # Only the faces where the spacing at the equilateral apex is too fine look further: how
    # far the fluid reaches straight off them.
    finer = field(middle + FACE_APEX * length[:, None] * into_fluid) < FACE_SHARE * length
    if not finer.any():
        return 0
    faces, middle, length, into_fluid = faces[finer], middle[finer], length[finer], \
        into_fluid[finer]
    reach = np.nan_to_num(tri.ray_reach(faces, into_fluid, 2.0 * FACE_APEX * length), nan=0.0)
    height = np.minimum(FACE_APEX * length, 0.5 * reach)
    targets = middle + height[:, None] * into_fluid
    finer = (height > 0) & (field(targets) < FACE_SHARE * length)
    added = 0
    for (x, y), value in zip(targets[finer].tolist(), length[finer].tolist()):
        if tri.insert_point(x, y) >= 0:
            h.append(value)
            added += 1
    return added


def build_background(geometry: Geometry, exponent: float = 1.0) -> Background:
    """Build the background mesh and its spacing field for ``geometry``.

    Parameters
    ----------
    geometry : Geometry
        Validated geometry; its ``disconnect`` pairs drive the liaison repair.
    exponent : float
        1 for linear interpolation of ``h``; q < 1 interpolates ``h**q`` (a power law that
        carries fine spacing further in).
    """
    tri, graph = initial_triangulation(geometry)
    h = list(boundary_spacing(graph))
    n_boundary = len(graph.points)
    points = tri.points()
    triangles = tri.triangles()
    gradient = _mean_gradient(points, triangles, np.asarray(h))
    names = {c.name: k for k, c in enumerate(geometry.curves)}
    pairs = [(names[a], names[b]) for a, b in geometry.disconnect]
    rim = _add_stretched_rim(tri, geometry, graph, h) if geometry.layers is not None else 0
    repair = 0
    unrepaired = 0
    if pairs:
        membership = np.zeros((n_boundary, len(geometry.curves)), dtype=bool)
        for k, nodes in enumerate(graph.curve_nodes):
            membership[nodes, k] = True
        budget = MAX_REPAIR_NODES_PER_PAIR * len(pairs)
        refused: set[tuple[int, int, int]] = set()
        while True:
            triangles = tri.triangles()
            points = tri.points()
            extended = np.zeros((len(points), membership.shape[1]), dtype=bool)
            extended[:n_boundary] = membership
            bad = np.flatnonzero(_illicit(triangles, extended, pairs))
            bad = np.array([t for t in bad if tuple(sorted(triangles[t])) not in refused],
                           dtype=np.int64)
            if bad.size == 0 or repair >= budget:
                unrepaired = int(bad.size)
                break
            centre, radius = _circumcircles(points, triangles[bad])
            radius = np.where(np.isfinite(radius) & np.all(np.isfinite(centre), axis=1),
                              radius, -1.0)
            k = int(np.argmax(radius))
            corners = triangles[bad[k]]
            field = SpacingField(tri, np.asarray(h))
            inserted = False
            # The circumcentre is equidistant from the ill-connected curves; if it falls outside
            # the fluid (a very obtuse triangle), the centroid still breaks the connection.
            for x, y in (centre[k], points[corners].mean(axis=0)):
                if not (np.isfinite(x) and np.isfinite(y)):
                    continue
                h_interp = float(field([[x, y]])[0])
                h_new = max(_repair_spacing(min(h[c] for c in corners), max(radius[k], 0.0),
                                            gradient), h_interp)
                if not (np.isfinite(h_new) and h_new > 0):
                    continue
                v = tri.insert_point(float(x), float(y))
                if v >= 0:
                    h.append(h_new)
                    repair += 1
                    inserted = True
                    break
            if not inserted:
                refused.add(tuple(sorted(corners)))
    liaisons = _split_long_liaisons(tri, h, gradient)
    faces = _honour_faces(tri, graph, np.array([c.kind for c in geometry.curves]), h)
    h_array = limit_gradient(tri.points(), tri.triangles(), np.asarray(h, dtype=np.float64),
                             keep=n_boundary)
    return Background(tri, h_array, SpacingField(tri, h_array, exponent), repair, unrepaired,
                      gradient, liaisons, faces)
