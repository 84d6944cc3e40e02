"""Last resort for the few obtuse cells that closing rows cannot refine.

A closing row refines a cell above the closing angle by its circumcentre. That fails where the
circumcentre lies across a boundary face or inside a protected wedge: a cell whose long edge is
a boundary face (a blunt trailing edge, a wake face much longer than the spacing beside it), or
one squeezed against a layer's edge. No node may be added on a boundary, so what can change is
the obtuse corner itself: when it is a free isotropic node, it is moved to whichever of a few
positions (its neighbours' centroid, or the long edge's perpendicular bisector at a few
heights) leaves the smallest largest angle in the cells around it, then the least excess over
the limit. By the excess alone, a move that made one cell flatter than the worst it started
from but its neighbours better was kept, and the smoothing could not take it back (a wake
whose first face is 20x the trailing edge's: 117.0 degrees at AR 100, 109.7 judged by the
largest angle first). The kernel re-triangulates each move and refuses moves out of the
fluid, onto a constraint or into a protected cell.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FLAT_CORNER_ANGLE", "FLAT_CORNER_CLEANUP_ANGLE", "MIN_ANGLE_KEPT", "RELIEF_HEIGHTS",
           "relieve_obtuse_cells", "remove_flat_corners", "remove_spikes"]

#: Trial heights of the obtuse corner above its long edge's midpoint, in edge lengths: the
#: apex angles are about 120, 96, 80 and 60 degrees.
RELIEF_HEIGHTS = (0.29, 0.45, 0.6, 0.87)
#: A move may not make an angle around it smaller than this (degrees), unless one already was.
MIN_ANGLE_KEPT = 20.0
#: Cells above this angle (degrees) after the layers' seam reopened have their removable
#: corners tried for removal (:func:`remove_flat_corners`).
FLAT_CORNER_ANGLE = 130.0
#: Then cells above this lose a corner too, where that also leaves no cell around its
#: neighbours with a larger angle than they had: the cells at the foot of a backward step,
#: along a thin cusped tail and at 20x spacing jumps (120-129 degrees) that no relief move or
#: smoothing reaches. Without that guard, trading several such cells for one worse cell made
#: some meshes worse (a blunt trailing edge at AR 1000: 133.6 -> 137.2).
FLAT_CORNER_CLEANUP_ANGLE = 120.0


def _fan(tri, v: int) -> np.ndarray:
    ring = tri.vertex_neighbours(v)
    if len(ring) < 3 or (ring < 0).any():
        return np.empty((0, 3), dtype=np.int64)
    return np.column_stack([np.full(len(ring), v), ring, np.roll(ring, -1)])


def _angles(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(n, 3) angles (degrees) of the cells at each of their corners."""
    p = points[cells]
    angles = np.empty((len(cells), 3))
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        w = p[:, (k + 2) % 3] - p[:, k]
        cos = (u * w).sum(axis=1) / np.sqrt((u * u).sum(axis=1) * (w * w).sum(axis=1))
        angles[:, k] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return angles


def _judge(tri, v: int, vertices, limit: float) -> tuple[float, float, float]:
    """Largest angle and excess over the triangles around ``vertices``, and the smallest
    angle around ``v``.

    The excess is the sum of squares of the degrees by which each triangle's largest angle
    exceeds ``limit``. A move re-triangulates the moved node's old and new stars, so the
    region to judge is every triangle touching the node or one of its neighbours; the
    smallest angle is that of the node's own star (a stretched layer nearby has small angles
    by design). The kernel walks the fans itself: a geometry with many obtuse cells (a
    cusped trailing edge) judges hundreds of trial positions.
    """
    return tri.star_excess(v, vertices, limit)


def relieve_obtuse_cells(tri, slots, first_free: int, limit: float) -> int:
    """Move the free obtuse corners of the triangle ``slots`` above ``limit`` degrees (from
    ``FrontalRows.obtuse_triangles``); returns the moves made.

    ``first_free`` is the first vertex id the isotropic rows inserted: lower ids (boundary and
    wedge nodes) never move.
    """
    if len(slots) == 0:
        return 0
    # the slots' corners now: a move re-triangulates around it, so slots are not kept
    triangles = tri.slot_vertices(slots)
    points = tri.points()
    angles = _angles(points, triangles)
    largest, corner = angles.max(axis=1), angles.argmax(axis=1)
    obtuse = np.flatnonzero(largest > limit)
    moved = 0
    for t in obtuse[np.argsort(-largest[obtuse])]:
        # the obtuse corner first; where it cannot move (a boundary or wedge node), the others
        for k in (corner[t], (corner[t] + 1) % 3, (corner[t] + 2) % 3):
            v = int(triangles[t, k])
            if v < first_free:
                continue
            result = _move_to_best(tri, points, v, int(triangles[t, (k + 1) % 3]),
                                   int(triangles[t, (k + 2) % 3]), limit)
            if result is not None:
                moved += 1
                if result == 0.0:
                    break
    return moved


def _move_to_best(tri, points: np.ndarray, v: int, a: int, b: int, limit: float):
    """Move ``v`` (the corner opposite edge a -> b) to its best trial position.

    Returns the excess left around it after a move, or None when it stayed.
    """
    ring = tri.vertex_neighbours(v)
    if len(ring) < 3 or (ring < 0).any():
        return None
    region = np.append(ring, v)
    before_worst, before, before_min = _judge(tri, v, region, limit)
    if before == 0.0:
        return None               # an earlier move already relieved this corner
    home = points[v].copy()
    edge = points[b] - points[a]
    length = float(np.hypot(*edge))
    # the corner is to the left of a -> b (triangles are counter-clockwise)
    normal = np.array([-edge[1], edge[0]]) / length
    middle = 0.5 * (points[a] + points[b])
    trials = [middle + h * length * normal for h in RELIEF_HEIGHTS]
    trials.append(points[ring].mean(axis=0))
    best, best_at = (before_worst, before), None
    for x, y in trials:
        if not tri.move_point(v, float(x), float(y)):
            continue
        points[v] = (x, y)
        after_worst, after, after_min = _judge(
            tri, v, np.union1d(region, tri.vertex_neighbours(v)), limit)
        if (after_worst, after) < best and after_min >= min(before_min, MIN_ANGLE_KEPT):
            best, best_at = (after_worst, after), (x, y)
        if not tri.move_point(v, float(home[0]), float(home[1])):
            # The kernel would not take the node back (its new fan is not removable, e.g.
            # it touches the hull): it stays at this valid place.
            return after
        points[v] = home
    if best_at is not None and tri.move_point(v, float(best_at[0]), float(best_at[1])):
        points[v] = best_at
        return best[1]
    return None


def remove_spikes(tri, triangles: np.ndarray, first_free: int) -> int:
    """Remove the interior nodes joined to only three others; returns how many.

    Such a node sits inside the triangle of its neighbours, and one of its three cells has a
    corner of at least 120 degrees there. One is left where the layer's outermost wedges,
    reopened at the end, flip across a narrow gap to the layer on the other side (146.9
    degrees in a 0.005 slot between a main element and its flap). It goes only where the
    triangle it leaves is better than the worst of its cells, and only where the kernel may
    remove it (an unconstrained node whose cells are not protected). ``triangles``: the
    triangulation's cells as vertex triples (what the mesh is made of); ``first_free``:
    vertex ids below it (boundary nodes) stay.
    """
    degree = np.bincount(triangles.ravel(), minlength=tri.n_vertices)
    candidates = np.flatnonzero(degree == 3)
    candidates = candidates[candidates >= first_free]
    if not len(candidates):
        return 0
    points = tri.points()
    removed = 0
    for v in candidates.tolist():
        ring = tri.vertex_neighbours(v)
        if len(ring) != 3 or (ring < 0).any():
            continue
        star = _angles(points, _fan(tri, v)).max()
        left = _angles(points, ring[None, :]).max()
        if left < star and tri.remove_point(v):
            removed += 1
    return removed


def remove_flat_corners(tri, first_free: int, limit: float = FLAT_CORNER_ANGLE, *,
                        keep_worst: bool = False, at_wedges_above: float = 0.0) -> int:
    """Remove nodes at the corners of cells above ``limit`` degrees where that leaves the
    cells around them better; returns how many.

    Between the layers of close bodies (a flap under its main element, a slat's trailing
    edge above the main's nose) the outermost wedges, reopened, and the one or two isotropic
    cells left in the gap make flat cells whose corners are all layer nodes, so no relief
    move applies: 140-146 degrees in 0.005-0.01 slots. Taking out one corner (a reopened
    wedge node or a free node; the kernel refuses boundary nodes, protected wedges and
    constraints) re-triangulates the gap from its neighbours; the kernel keeps a removal only
    where the summed squared excess over ``limit`` of the cells around the neighbours drops,
    and puts the node back otherwise; with ``keep_worst``, also where the largest angle of
    those cells grew. ``first_free``: vertex ids below it stay. With ``at_wedges_above``
    (degrees, 0: off), only cells above it whose wide corner is a node from ``first_free``
    on and which have a protected wedge's corner (a layer column's top) are looked at; their
    excess is still measured over ``limit``.
    """
    return tri.remove_flat_corners(limit, first_free, keep_worst, at_wedges_above)
