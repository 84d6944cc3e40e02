"""The wedge builder: rows of stretched quads grown along the strings (paper section 3.1).

Row after row, every active node of a string moves out along the bisector of its wall faces'
normals by the layer height at its wall distance. A node stops where the cell would be taller
than wide, at the edge of its (possibly thinned) layer, or when the kernel refuses the new node
(outside the fluid, inside a protected wedge, on a boundary). The two triangles of each quad
between consecutive advanced nodes are protected, so later insertions never touch them and the
stretched cells keep their near-right angles. Once the isotropic rows have started from the
layer's edge, the outermost row is reopened so the seam becomes Delaunay (``outermost``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .._exceptions import LARGE_MESH_TRIANGLES, LargeMeshWarning, MeshLimitExceeded
from .._geometry import BoundaryGraph, Geometry
from .._quality import _seen_angle
from ..kernel._cdt_cy import Triangulation
from ..background._spacing_cy import GRADIENT_LIMIT
from ._law import LayerLaw, longest_wall_face
from ._quads_cy import face_widths, first_faces_hit, well_shaped_pairs
from ._strings import CORNER_SLOPE, WEDGE_MAX_ANGLE, String, build_strings

__all__ = ["WedgeLayers", "build_wedges", "RAY_SHARE_STRETCHED", "RAY_SHARE_OTHER"]

#: Share of the free distance along a node's normal that its layer may fill when the ray
#: meets another stretched (wall or wake) face: the other layer grows towards this one.
RAY_SHARE_STRETCHED = 0.45
#: ... and when it meets a boundary that grows no layer (far field, inlet, outlet).
RAY_SHARE_OTHER = 0.8
#: Where a node's normal meets another boundary within reach, the gap its layer leaves is at
#: least this many times the length of the face it meets, so that the cells on that face have
#: room: a flap's layer that filled half of a gap 5 times narrower than the main element's faces
#: across it left 157-degree cells on them, and a layer grown to within a few hundredths of a
#: far field's faces 165-degree ones.
GAP_CLEARANCE = 0.4
#: Last rows are complete within this share of a height (round-off in the running sums).
THICKNESS_SLACK = 0.25
#: A column stops where its cells would be wider than this many isotropic spacings.
SEAM_WIDTH = 2.0
#: Rays are cast in chunks of this many consecutive string nodes, against the faces near the
#: chunk: small chunks keep the (chunk x faces) arrays small where nodes cluster.
RAY_CHUNK = 64
#: Where a layer thins between close bodies, its thickness changes by at most this much per
#: unit length along the wall: an abrupt step would leave slivers at the step's corner.
THICKNESS_SLOPE = 0.5
#: Where a face is more than this many times longer than a face beside it (a wake whose first
#: face is far coarser than the trailing edge it leaves), the nodes its two columns have above
#: their last quad over it are joined by protected triangles, see :func:`_step_fan`.
STEP_FACE_RATIO = 3.0
#: ... as long as none of those triangles has an angle above this (degrees).
STEP_FAN_ANGLE = 120.0


@dataclass
class WedgeLayers:
    """What the wedge builder made.

    Attributes
    ----------
    law : LayerLaw
    slots, layers : ndarray
        Every wedge triangle's slot and layer index. Protected slots never change; only the
        reopened ``outermost`` ones may be re-triangulated.
    rows : int
        Rows of wedges built.
    nodes : int
        Nodes inserted.
    """

    law: LayerLaw
    slots: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    layers: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    rows: int = 0
    nodes: int = 0
    strings: int = 0
    #: the wedges of each column's last row: reopened once the isotropic rows are done
    outermost: list = field(default_factory=list)


def _normals(points: np.ndarray, closed: bool) -> np.ndarray:
    """Bisectors of the left normals of each node's faces (one face at open ends)."""
    d = np.diff(points, axis=0, append=points[:1]) if closed else np.diff(points, axis=0)
    length = np.linalg.norm(d, axis=1)
    length[length == 0] = 1.0
    face_normal = np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None]
    if closed:
        n = face_normal + np.roll(face_normal, 1, axis=0)
    else:
        n = np.empty_like(points)
        n[0] = face_normal[0]
        n[-1] = face_normal[-1]
        n[1:-1] = face_normal[1:] + face_normal[:-1]
    norm = np.linalg.norm(n, axis=1)
    norm[norm == 0] = 1.0
    return n / norm[:, None]


def _mean_faces(points: np.ndarray, closed: bool) -> np.ndarray:
    """The boundary spacing at each string node: the mean length of its faces."""
    if closed:
        d = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
        return 0.5 * (d + np.roll(d, 1))
    d = np.linalg.norm(np.diff(points, axis=0), axis=1)
    h = np.empty(len(points))
    h[0] = d[0]
    h[-1] = d[-1]
    h[1:-1] = 0.5 * (d[1:] + d[:-1])
    return h


def _limit_slope(thickness: np.ndarray, points: np.ndarray, closed: bool) -> np.ndarray:
    """Lower thicknesses until neighbours differ by at most THICKNESS_SLOPE per length."""
    t = thickness.copy()
    step = np.linalg.norm(np.diff(points, axis=0, append=points[:1]), axis=1) * THICKNESS_SLOPE
    n = len(t)
    for _ in range(2 if closed else 1):
        for i in range(1, n + (1 if closed else 0)):
            j, k = i % n, i - 1
            t[j] = min(t[j], t[k] + step[k])
        for i in range(n - 2, -1 if not closed else -2, -1):
            j, k = i % n, (i + 1) % n
            t[j] = min(t[j], t[k] + step[j])
    return t


def _ends_without_column(string: String, kinds: np.ndarray) -> tuple[bool, bool]:
    """Which ends of ``string`` are wall nodes that never grow a column, beside which the
    layer must start gently: a corner where the string split (``String.corner_ends``), or
    the end of an open wall where it meets an inlet, outlet or far field (a channel's
    bottom). A wake's free end is neither: its string turns round it.

    At a channel's end the column beside the end node stood at the layer's full height, and
    the end node's fan to its ladder of nodes met the outlet's coarser nodes in slivers
    (122.7 degrees on channel-bump-ns; 104.8 with the cap and the protected fan).
    """
    return tuple(bool(corner) or (not string.closed and kinds[string.curves[at]] == "wall")
                 for corner, at in zip(string.corner_ends, (0, -1)))


def _corner_cap(points: np.ndarray, capped_ends: tuple[bool, bool]) -> np.ndarray:
    """The largest layer thickness at each node of a string: CORNER_SLOPE times its distance
    to the end for the node beside an end that grows no column (``_ends_without_column``),
    infinite elsewhere (the columns beyond step down to it one row each, as wherever a layer
    stops)."""
    cap = np.full(len(points), np.inf)
    if len(points) < 3:
        return cap
    if capped_ends[0]:
        cap[1] = CORNER_SLOPE * float(np.linalg.norm(points[1] - points[0]))
    if capped_ends[1]:
        cap[-2] = min(cap[-2], CORNER_SLOPE * float(np.linalg.norm(points[-2] - points[-1])))
    return cap


def _protect_made(tri: Triangulation, cells: list[tuple[int, int, int]]):
    """Protect those of the triangles ``cells`` (vertex triples) the triangulation made (a
    node that came nearer may have made others instead); returns their slots and their
    indices in ``cells``."""
    if not cells:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    corners = np.asarray(cells, dtype=np.int64)
    # a triangle is a quad with a repeated corner: quad_triangles finds its one slot
    found = tri.quad_triangles(np.column_stack([corners, corners[:, 2]]))[:, 0]
    made = found >= 0
    tri.protect(found[made])
    return found[made], np.flatnonzero(made).astype(np.int64)


def _fan(points: np.ndarray, left: int, right: int, left_side: list[int],
         right_side: list[int], limit: float = 180.0) -> list[tuple[int, int, int]]:
    """Triangles that close the gap between two neighbouring columns above the edge
    ``left`` -> ``right``, given the nodes each column has higher up (``left_side``,
    ``right_side``, lowest first): each joins the edge reached so far to the next node of one
    side, the one that makes the smaller largest angle, until none is left or both would make
    an angle above ``limit``."""
    cells: list[tuple[int, int, int]] = []
    i = j = 0
    while i < len(left_side) or j < len(right_side):
        options = [side for side, left_over in ((0, i < len(left_side)),
                                                (1, j < len(right_side))) if left_over]
        apexes = [left_side[i] if side == 0 else right_side[j] for side in options]
        best = 0
        # (one side left and no limit, as for a corner's fan: the rest as it comes)
        if len(options) > 1 or limit < 180.0:
            p = points[np.array([[left, right, apex] for apex in apexes])]
            largest = np.max([_seen_angle(p[:, k], p[:, (k + 1) % 3], p[:, (k + 2) % 3])
                              for k in range(3)], axis=0)
            best = int(np.argmin(largest))
            if largest[best] > limit:
                break
        cells.append((left, right, apexes[best]))
        if options[best] == 0:
            left, i = apexes[best], i + 1
        else:
            right, j = apexes[best], j + 1
    return cells


def _corner_fan(tri: Triangulation, points: np.ndarray, corner: int, ladder: list[int]):
    """Protect the triangles joining a string's end node that grows no column (a corner
    where the string split, a wall's end at an inlet or outlet) to consecutive nodes of the
    column beside it; returns their slots and layer indices.

    Left open, the column's side was shared out between the corner and the isotropic nodes
    the rows later put near its top, and a cell where one took over from the other was
    obtuse (each fan is fine on its own, the hand-over is not). Held, the corner serves the
    whole side, whose height :data:`CORNER_SLOPE` bounds, and the isotropic mesh meets one
    edge from the corner to the column's top. Triangles the triangulation did not make (a
    node across the corner came nearer) are left to it.
    """
    if len(ladder) < 2:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    return _protect_made(tri, _fan(points, corner, ladder[0], [], ladder[1:]))


def _step_fan(tri: Triangulation, points: np.ndarray, top: np.ndarray, left_side: list[int],
              right_side: list[int]) -> np.ndarray:
    """Protect the triangles that close a step of the layer above a long face; returns
    their slots.

    Above a face far longer than the one beside it (a wake's first face, 40 times the
    trailing edge's), the column at the fine side stops low (its cells would be taller than
    wide) and the last quad over the long face ends there, while the column at its other
    end goes on up a row or more: a ladder of nodes a cell's height apart at the end of a
    long flat edge. The cell the isotropic rows put on that edge has its apex above the
    edge's middle, which the ladder's nodes see under about 90 + atan(half the face / the
    apex's height) degrees; the trailing edge's fine nodes, close above, made it worse, and
    the cells there reached 125-134.5 degrees, their circumcentres inside the layer, where
    no closing row reaches. Joined to the top of the lower column (thin triangles of about
    90 degrees), the ladder is gone and the isotropic mesh meets one edge from column top to
    column top.
    These triangles are not reopened: the frontal rows see their outer face as a face kept
    for good (``FrontalRows(reopened=...)``).
    """
    slots, _ = _protect_made(tri, _fan(points, int(top[0]), int(top[1]), left_side,
                                       right_side, STEP_FAN_ANGLE))
    return slots


def _long_faces(points: np.ndarray, closed: bool) -> np.ndarray:
    """Which of a string's faces (face k from node k to node k + 1) are more than
    STEP_FACE_RATIO times as long as a face beside them."""
    ends = np.vstack([points, points[:1]]) if closed else points
    faces = np.linalg.norm(np.diff(ends, axis=0), axis=1)
    before = np.roll(faces, 1) if closed else np.concatenate([[np.inf], faces[:-1]])
    after = np.roll(faces, -1) if closed else np.concatenate([faces[1:], [np.inf]])
    return faces > STEP_FACE_RATIO * np.minimum(before, after)


def _in_a_pair(pairs: np.ndarray, left: np.ndarray, right: np.ndarray, n: int) -> np.ndarray:
    """Which of ``n`` string nodes are an end of a neighbour pair ``(left[k], right[k])``
    marked in ``pairs``."""
    ends = np.zeros(n, dtype=bool)
    ends[left[pairs]] = True
    ends[right[pairs]] = True
    return ends


def _free_distance(origins: np.ndarray, normals: np.ndarray, own: np.ndarray,
                   graph: BoundaryGraph, stretched_segment: np.ndarray, reach: float):
    """Distance along each normal ray to the first boundary face, whether that face is
    stretched, and its length.

    Faces incident to the ray's own node are skipped. Nodes are handled in spatially compact
    chunks (they come in string order) against the faces near the chunk only.
    """
    free, face = first_faces_hit(origins, normals, own, graph.segments, graph.points, reach,
                                 RAY_CHUNK)
    found = face >= 0
    pts = graph.points
    lengths = np.linalg.norm(pts[graph.segments[face[found], 1]]
                             - pts[graph.segments[face[found], 0]], axis=1)
    hit_length = np.zeros(len(origins))
    hit_length[found] = lengths
    return free, found & stretched_segment[np.maximum(face, 0)], hit_length


def build_wedges(tri: Triangulation, geometry: Geometry, graph: BoundaryGraph,
                 spacing=None, max_triangles: int | None = None) -> WedgeLayers:
    """Grow the stretched wedges of ``geometry.layers`` into ``tri`` (classified, initial).

    ``spacing`` (the background spacing field), when given, stops a column whose cells grow
    wider than ``SEAM_WIDTH`` isotropic spacings (a fan around a leading edge), so that the
    outermost wedges meet isotropic cells of about their own size.

    ``max_triangles``, when given, is checked before the first row against the wedges the
    law asks for (two triangles per layer and string node) and after every row.
    """
    layers = geometry.layers
    kinds = np.array([c.kind for c in geometry.curves])
    longest = longest_wall_face(kinds, graph)
    if longest is None:
        # nothing to grow layers on: the mesh is isotropic
        return WedgeLayers(LayerLaw(layers.thickness, layers.max_aspect_ratio, 0.0, layers.law))
    law = LayerLaw(layers.thickness, layers.max_aspect_ratio, longest, layers.law)
    result = WedgeLayers(law)
    if law.n_layers == 0:
        return result
    strings = build_strings(geometry, graph, tri.triangles())
    result.strings = len(strings)
    string_nodes = sum(len(s.nodes) for s in strings)
    wanted = 2 * law.n_layers * string_nodes
    if max_triangles is not None and wanted > max_triangles:
        raise MeshLimitExceeded(f"the stretched layers alone would need about {wanted} "
                                f"triangles ({law.n_layers} layers), more than the limit of "
                                f"{max_triangles}")
    if max_triangles is None and wanted > LARGE_MESH_TRIANGLES:
        warnings.warn(
            f"the layer law asks for {law.n_layers} layers on {string_nodes} "
            f"wall and wake nodes, about {wanted:.3g} triangles in the layers alone (a layer "
            f"{layers.thickness:g} thick whose first cell is the longest wall face, "
            f"{longest:.3g}, over max_aspect_ratio {layers.max_aspect_ratio:g}). Longer wall "
            f"faces, a thinner layer or a smaller max_aspect_ratio make fewer; a max_triangles "
            f"budget stops such a mesh at once.", LargeMeshWarning, stacklevel=4)
    stretched_segment = np.isin(kinds[graph.segment_curve], ["wall", "wake"])
    fronts = []
    for s in strings:
        base = graph.points[s.nodes]
        normals = _normals(base, s.closed)
        free, stretched, hit_length = _free_distance(base, normals, s.nodes, graph,
                                                     stretched_segment, 2.0 * layers.thickness)
        share = np.where(stretched, RAY_SHARE_STRETCHED, RAY_SHARE_OTHER)
        room = np.maximum(free - GAP_CLEARANCE * hit_length, 0.0)
        thickness = _limit_slope(np.minimum(layers.thickness, share * room), base, s.closed)
        active = np.ones(len(s.nodes), dtype=bool)
        passive = np.zeros(len(s.nodes), dtype=bool)
        if not s.closed:
            # string ends meet other boundaries or are corners: the layer starts beside them
            active[0] = active[-1] = False
            passive[0] = passive[-1] = True
        ends = _ends_without_column(s, kinds)
        fronts.append({"string": s, "ids": s.nodes.copy(), "pos": base.copy(),
                       "face": _mean_faces(base, s.closed),
                       # the neighbour pairs over faces much longer than one beside them
                       "long_pairs": np.flatnonzero(_long_faces(base, s.closed)),
                       "d": np.zeros(len(s.nodes)), "scale": thickness / layers.thickness,
                       "active": active, "passive": passive, "normals": normals,
                       "h": np.zeros(len(s.nodes)), "h_at": np.full(len(s.nodes), np.inf),
                       "cap": _corner_cap(base, ends),
                       # the nodes of the column beside each such end, wall node first
                       "ladders": {end: [int(s.nodes[end])] for end, at_corner
                                   in zip((1, len(s.nodes) - 2), ends)
                                   if at_corner and len(s.nodes) > 3}})
    wedge_slots: list[np.ndarray] = []
    wedge_rows: list[np.ndarray] = []
    top_pairs: list[np.ndarray] = []
    top_base = [0]
    for f in fronts:
        f["top"] = np.full(len(f["ids"]), -1, dtype=np.int64)
        f["top_row"] = np.full(len(f["ids"]), -1, dtype=np.int64)
        # per neighbour pair: the two nodes at the top of its last quad
        f["top_nodes"] = np.full((len(f["ids"]), 2), -1, dtype=np.int64)
        # nodes that advanced beside a pair over a long face that built no quad in that row,
        # as arrays of (pair, side: 0 its left node, 1 its right node, row, node)
        f["steps"] = []
    for row in range(law.n_layers + 2):
        inserted_any = False
        for fi, f in enumerate(fronts):
            s, pos, act = f["string"], f["pos"], f["active"]
            if not act.any():
                continue
            # The wall's own normals, kept for every row: recomputing them from a front where
            # some nodes stopped would fan the layer out around those nodes.
            normals = f["normals"]
            widths = face_widths(pos, s.closed)
            v = law.height(f["d"], f["scale"], f["face"])
            limit = f["scale"] * layers.thickness
            # A node only grows while both neighbours grew in the last row (string ends count
            # as growing): where the layer stops, it steps down one row per column instead of
            # leaving single columns standing, whose sides would be slivers.
            support = act | f["passive"]
            if s.closed:
                neighbours = np.roll(support, 1) & np.roll(support, -1)
            else:
                neighbours = np.concatenate([[False], support[:-2] & support[2:], [False]])
            # Unlike ``limit`` (a thinned layer, whose heights shrink with it), the corner cap
            # cuts rows off: the first cells keep their heights up to the corner.
            go = (act & neighbours & (v <= widths) & (f["d"] + THICKNESS_SLACK * v < limit)
                  & (f["d"] + v <= f["cap"]) & (f["scale"] > 0))
            new_pos = pos + v[:, None] * normals
            if spacing is not None and go.any():
                top_width = face_widths(new_pos, s.closed)
                going = np.flatnonzero(go)
                # h changes at most about GRADIENT_LIMIT per unit length: look it up again only
                # where the test could come out otherwise with the h last looked up
                h, seen_at = f["h"], f["h_at"]
                moved = np.abs(f["d"][going] + v[going] - seen_at[going])
                lowest = h[going] - 2.0 * GRADIENT_LIMIT * moved
                stale = going[~(top_width[going] <= SEAM_WIDTH * lowest)]
                if len(stale):
                    h[stale] = spacing(new_pos[stale])
                    seen_at[stale] = f["d"][stale] + v[stale]
                go[going] = top_width[going] <= SEAM_WIDTH * h[going]
            n = len(pos)
            left = np.arange(n if s.closed else n - 1)
            right = (left + 1) % n
            # A node goes only with a neighbour that goes too and whose quad with it would be
            # well shaped: a lone node would make no quad, only a spike whose sides are
            # slivers against the wedges beside it.
            shaped = well_shaped_pairs(pos, new_pos, go, s.closed, WEDGE_MAX_ANGLE)
            go &= _in_a_pair(shaped, left, right, n)
            new_ids = np.full(len(pos), -1)
            moving = np.flatnonzero(go)
            new_ids[moving] = np.maximum(tri.insert_each(new_pos[moving]), -1)
            advanced = new_ids >= 0
            result.nodes += int(advanced.sum())
            inserted_any |= bool(advanced.any())
            # protect the quads between neighbours that both advanced
            both = advanced[left] & advanced[right] & shaped
            quads = np.column_stack([f["ids"][left[both]], f["ids"][right[both]],
                                     new_ids[right[both]], new_ids[left[both]]])
            if len(quads):
                found = tri.quad_triangles(quads)
                whole = np.all(found >= 0, axis=1)
                # A quad whose diagonal is missing (bodies so close that its circumcircle
                # reaches the other layer, whose nodes the triangulation joined across the gap
                # instead) leaves both its nodes with one open side: the cells there, from the
                # node to the layer across, came out flat (176 degrees). Those nodes stop, and
                # their other quads with them.
                pairs_built = np.flatnonzero(both)
                broken = pairs_built[~whole]
                if len(broken):
                    open_side = _in_a_pair(broken, left, right, n)
                    whole &= ~open_side[left[pairs_built]] & ~open_side[right[pairs_built]]
                slots = found[whole].reshape(-1)
                tri.protect(slots)
                wedge_slots.append(slots)
                wedge_rows.append(np.full(len(slots), row, dtype=np.int64))
                # the column's latest wedges, by the column's left node
                columns = f["top"]
                columns[left[both][whole]] = np.arange(len(slots) // 2) + top_base[0]
                f["top_row"][left[both][whole]] = row
                built = left[both][whole]
                f["top_nodes"][built, 0] = new_ids[built]
                f["top_nodes"][built, 1] = new_ids[right[both][whole]]
                top_pairs.append(found[whole])
                top_base[0] += len(slots) // 2
            else:
                whole = np.zeros(0, dtype=bool)
            # A node in no whole quad (its neighbours were refused, or it had an open side)
            # would stand alone beside the wedges: take it out.
            in_quad = np.zeros(len(left), dtype=bool)   # per neighbour pair
            in_quad[both] = whole
            for i in np.flatnonzero(advanced & ~_in_a_pair(in_quad, left, right, n)):
                if tri.remove_point(int(new_ids[i])):
                    advanced[i] = False
                    result.nodes -= 1
            long_pairs = f["long_pairs"]
            stopped = ~in_quad[long_pairs]
            # (most rows build every quad over the long faces: nothing to look at)
            for side, ends in ((0, long_pairs), (1, (long_pairs + 1) % n)) if stopped.any() else ():
                step = stopped & advanced[ends]
                if step.any():
                    f["steps"].append(np.column_stack([
                        long_pairs[step], np.full(step.sum(), side), np.full(step.sum(), row),
                        new_ids[ends[step]]]))
            f["d"] = np.where(advanced, f["d"] + v, f["d"])
            f["pos"] = np.where(advanced[:, None], new_pos, pos)
            f["ids"] = np.where(advanced, new_ids, f["ids"])
            f["active"] = advanced
            for end, ladder in f["ladders"].items():
                if advanced[end]:
                    ladder.append(int(f["ids"][end]))
        if not inserted_any:
            break
        result.rows = row + 1
        if max_triangles is not None and 2 * tri.n_vertices > max_triangles:
            raise MeshLimitExceeded(f"the mesh would exceed the limit of {max_triangles} "
                                    f"triangles (about {2 * tri.n_vertices} after {row + 1} "
                                    "rows of wedges)")
    fan_tops = []
    points = tri.points()
    for f in fronts:
        if not f["steps"]:
            continue
        pair, side, row, node = np.concatenate(f["steps"]).T
        # only the nodes above the pair's last quad
        last = f["top_row"][pair]
        above = (last >= 0) & (row > last)
        order = np.lexsort((row[above], pair[above]))
        pair, side, node = pair[above][order], side[above][order], node[above][order]
        starts = np.flatnonzero(np.diff(pair, prepend=-1))
        for p, sides, nodes in zip(pair[starts], np.split(side, starts[1:]),
                                   np.split(node, starts[1:])):
            slots = _step_fan(tri, points, f["top_nodes"][p], nodes[sides == 0].tolist(),
                              nodes[sides == 1].tolist())
            wedge_slots.append(slots)
            wedge_rows.append(f["top_row"][p] + 1 + np.arange(len(slots), dtype=np.int64))
    for f in fronts:
        for end, ladder in f["ladders"].items():
            corner = int(f["string"].nodes[0 if end == 1 else -1])
            slots, rows = _corner_fan(tri, points, corner, ladder)
            if not len(slots):
                continue
            wedge_slots.append(slots)
            wedge_rows.append(rows)
            # The fan's outer edge is a seam like the columns' tops: its last triangle is
            # reopened with them, even a fan of one (the wall face under it is the corner's,
            # which had no layer cell before either): a face beside the corner longer than the
            # spacing there made a long outer edge, and a flat isotropic cell on it (127).
            fan_tops.append(int(slots[-1]))
    if wedge_slots:
        result.slots = np.concatenate(wedge_slots)
        result.layers = np.concatenate(wedge_rows)
        pairs = np.concatenate(top_pairs)
        # A column of a single wedge keeps it: reopening it would leave that wall no layer.
        latest = np.concatenate([f["top"][f["top_row"] >= 1] for f in fronts])
        result.outermost = np.concatenate([pairs[latest].reshape(-1),
                                           np.asarray(fan_tops, dtype=np.int64)])
    return result
