"""Strings: the ordered node chains along which stretched wedges grow.

Each wall face, oriented with the fluid on its left, and each wake face twice (once per side)
is a directed face. A string follows directed faces end to start; where several leave a node
(a wake at a trailing edge), the one met first turning clockwise from the way back is the next,
so a wake continues its wall's string: one string runs along one side of the wake, around the
body and back along the other side. Strings split at convex corners, where the method reverts
to isotropy, and at sharp concave ones, where a column along the bisector would lean too far.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._geometry import BoundaryGraph, Geometry

__all__ = ["String", "build_strings", "CONCAVE_CORNER_TURNS",
           "CORNER_SLOPE", "CORNER_TURN_DEGREES", "WEDGE_MAX_ANGLE"]

#: A string splits where it turns convexly (away from the fluid) by more than this.
CORNER_TURN_DEGREES = 60.0
#: Turns within this of the limit (degrees) count as at it: a regular hexagon's corners,
#: computed from rounded coordinates, came out a hair over or under 60 and split at random.
TURN_ROUNDING = 1e-6
#: Beside a corner where its string was split (convex, or sharply concave), a column is at most
#: this many times its distance to the corner tall. It otherwise stood at the layer's full height
#: (the corner node never grows, and a string's ends count as growing for the rule that steps a
#: layer down one row per column): its side, a ladder of nodes as finely spaced as the first cells,
#: faced the corner node and one or two isotropic nodes, which fanned out to it, and where one fan
#: handed over to the next a cell reached 126-131 degrees (sharp trailing edges, square corners, at
#: aspect ratios 10 and 1000). A node on that side at height y, seen from the corner at distance x
#: along the wall, makes a cell of about 90 + atan(y / x) degrees: 0.5 keeps it near 117. The rows
#: the cap takes off are the outermost, nearly isotropic ones (heights grow geometrically), so the
#: first cells stay, and the columns beyond step up one row each.
CORNER_SLOPE = 0.5
#: A quad of wedges is built only while it is convex with no corner above this (degrees):
#: where rows from two faces of a concave corner (a blunt base and the wake leaving it)
#: converge, the next quad folds flat, and protecting it would keep a 178-degree cell. (The
#: shared geometries' layers have no quad corner above it.)
WEDGE_MAX_ANGLE = 130.0
#: A string also splits where it turns concavely (towards the fluid) by more than the first and
#: less than the second of these (degrees). A column grown from such a corner along its bisector
#: leans from both faces' normals by half the turn, so its first cells, as thin as the wall's,
#: have a corner of about 90 + turn / 2 degrees whichever diagonal splits them (a blunt base and
#: the wake leaving it 108 degrees apart: 125.7; a star's 110-degree notches: 124.8). Split,
#: the corner grows no column: the columns beside it are capped and fanned as at a convex
#: corner, whose cells stay near 90 + atan(CORNER_SLOPE) degrees, better than the leaning
#: column's above the first turn (104.3 and 110.8 in those two). Above the second, the leaning
#: column's first quads have a corner over WEDGE_MAX_ANGLE and are never built (nor were they at
#: it: a NACA 0012 base at 10 degrees incidence, its wake leaving the upper corner level, turns
#: 80 degrees there, and split it went from 109.9 to 115.1 degrees at AR 1000): the layer steps
#: down one row per column to the corner instead, which where the quality sweep's blunt bases
#: meet their wakes (turns of 87-100 degrees) left worst cells of 103.4-110.3 degrees, where
#: fans left 108.8-116.8.
CONCAVE_CORNER_TURNS = (2.0 * math.degrees(math.atan(CORNER_SLOPE)),
                        2.0 * (WEDGE_MAX_ANGLE - 90.0))


@dataclass(frozen=True, eq=False)
class String:
    """One chain of boundary nodes with the fluid on its left.

    Attributes
    ----------
    nodes : (n,) int64 array
        Boundary node ids in order (a closed string does not repeat its first node).
    closed : bool
        Whether the last node connects back to the first.
    curves : (n,) int64 array
        Curve index of the face leaving each node (of the face arriving, for the last node).
    corner_ends : (bool, bool)
        Whether the first and the last node are a corner where the string was split (convex,
        or concave within CONCAVE_CORNER_TURNS), rather than the end of the wall
        or wake itself, where it meets another boundary.
    """

    nodes: np.ndarray
    closed: bool
    curves: np.ndarray
    corner_ends: tuple[bool, bool] = (False, False)


def _fluid_sides(fluid_triangles: np.ndarray) -> set[tuple[int, int]]:
    """Directed edges (u, v) with a fluid triangle on their left."""
    t = fluid_triangles
    return set(zip(t[:, 0].tolist(), t[:, 1].tolist())) | set(
        zip(t[:, 1].tolist(), t[:, 2].tolist())) | set(zip(t[:, 2].tolist(), t[:, 0].tolist()))


def build_strings(geometry: Geometry, graph: BoundaryGraph,
                  fluid_triangles: np.ndarray) -> list[String]:
    """The strings of every ``wall`` and ``wake`` curve, split at corners."""
    kinds = [c.kind for c in geometry.curves]
    left = _fluid_sides(fluid_triangles)
    faces: list[tuple[int, int, int]] = []
    for (a, b), k in zip(graph.segments.tolist(), graph.segment_curve.tolist()):
        if kinds[k] not in ("wall", "wake"):
            continue
        if (a, b) in left:
            faces.append((a, b, k))
        if (b, a) in left:
            faces.append((b, a, k))
    pts = graph.points
    xy = pts.tolist()          # plain floats: the loops below look at one face at a time
    leaving: dict[int, list[int]] = {}
    for f, (a, _, _) in enumerate(faces):
        leaving.setdefault(a, []).append(f)
    following = {}
    for f, (a, b, _) in enumerate(faces):
        back = math.atan2(xy[a][1] - xy[b][1], xy[a][0] - xy[b][0])
        best, best_turn = None, None
        for g in leaving.get(b, []):
            c = faces[g][1]
            if c == a:
                continue  # the other side of the same wake face
            out = math.atan2(xy[c][1] - xy[b][1], xy[c][0] - xy[b][0])
            clockwise = (back - out) % (2 * math.pi)
            if best_turn is None or clockwise < best_turn:
                best, best_turn = g, clockwise
        if best is not None:
            following[f] = best
    has_previous = set(following.values())
    starts = [f for f in range(len(faces)) if f not in has_previous]
    used: set[int] = set()
    chains: list[tuple[list[int], bool]] = []
    for f in starts + list(range(len(faces))):
        if f in used:
            continue
        chain = []
        g = f
        closed = False
        while g is not None and g not in used:
            used.add(g)
            chain.append(g)
            g = following.get(g)
            if g == f:
                closed = True
                break
        chains.append((chain, closed))
    strings = []
    for chain, closed in chains:
        strings.extend(_split_at_corners(chain, closed, faces, pts))
    return strings


def _turns(pts, nodes) -> np.ndarray:
    """Signed turn at each node of a closed chain from the face arriving to the face leaving,
    in degrees; negative turns right (convex corner), positive left (concave)."""
    p = pts[np.asarray(nodes)]
    u = p - np.roll(p, 1, axis=0)
    v = np.roll(p, -1, axis=0) - p
    return np.degrees(np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0], (u * v).sum(axis=1)))


def _split_at_corners(chain, closed, faces, pts) -> list[String]:
    nodes = [faces[f][0] for f in chain]
    curves = [faces[f][2] for f in chain]
    if not closed:
        nodes.append(faces[chain[-1]][1])
        curves.append(faces[chain[-1]][2])
    n = len(nodes)
    turns = _turns(pts, nodes)
    least, most = CONCAVE_CORNER_TURNS
    split = ((turns < -(CORNER_TURN_DEGREES + TURN_ROUNDING))
             | ((turns > least + TURN_ROUNDING) & (turns < most - TURN_ROUNDING)))
    if not closed:
        split[0] = split[-1] = False     # the ends are the string's ends anyway
    corners = np.flatnonzero(split).tolist()
    if not corners:
        return [String(np.array(nodes, dtype=np.int64), closed, np.array(curves, dtype=np.int64))]
    pieces = []
    if closed:
        # rotate so that the string starts at a corner, then cut at every corner
        r = corners[0]
        nodes = nodes[r:] + nodes[:r] + [nodes[r]]
        curves = curves[r:] + curves[:r] + [curves[r]]
        corners = [c - r for c in corners] + [n]
    else:
        corners = [0] + corners + [n - 1]
    last = len(nodes) - 1
    for lo, hi in zip(corners[:-1], corners[1:]):
        if hi - lo >= 1:
            # a closed chain's pieces end at corners only; an open one's first and last
            # nodes are where its wall meets another boundary
            ends = (closed or lo != 0, closed or hi != last)
            pieces.append(String(np.array(nodes[lo:hi + 1], dtype=np.int64), False,
                                 np.array(curves[lo:hi + 1], dtype=np.int64), ends))
    return pieces
