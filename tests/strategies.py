"""Hypothesis strategies for ``frod.geometry/1`` documents, valid and invalid.

Valid documents (:func:`valid_geometries`) are built so that they are valid *by construction*,
without asking the loader: every loop is star-shaped about its own centre (sorted angles, every
angular gap below 180 degrees), lies inside a disc reserved for it, and the discs of siblings are
disjoint. Inside a loop, a disc smaller than the loop's inscribed circle is reserved for its
children (holes in the outer loop, islands in holes, holes in islands, ...). Wakes leave a wall
node radially: out of a hole (odd depth, fluid outside) into the band of its disc beyond the
polygon, or into the outer loop or an island (even depth, fluid inside) towards the centre,
stopping short of the children's disc; so a wake never meets another curve. On top of that come the near-degenerate features the brief asks
for: exactly collinear runs (axis-aligned sides), nearly collinear runs (points on a side nudged
by 1e-15 to 1e-6 of its length), exactly co-circular runs (lattice points of circles whose
radius is a sum of two squares in many ways, with dyadic scales), 100x finer spacing on one
side, open curves chained into the outer loop, stretched layers, ``disconnect`` pairs, and a
final scale of 1e-6 to 1e6 with an offset of up to 50 domain sizes.

Invalid documents (:func:`invalid_geometries`) take a valid one and break exactly one rule of
the format in a way that is invalid whatever the rest of the document is; they come with the
name of the rule broken, so a failure says which mutation slipped through.

:func:`json_junk` makes arbitrary JSON values and documents with random parts replaced, for
"never another exception than GeometryError".
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from hypothesis import strategies as st

__all__ = [
    "FORMAT",
    "InvalidCase",
    "LoopPlan",
    "MUTATIONS",
    "invalid_geometries",
    "json_junk",
    "lattice_circle_points",
    "valid_geometries",
]

FORMAT = "frod.geometry/1"
Document = dict[str, Any]
Point = tuple[float, float]

# Radii that are sums of two squares in many ways: their circles hold many lattice points,
# so polygons through them are exactly co-circular in floating point.
_LATTICE_RADII = (65, 325, 1105)
# A loop fills at most this fraction of its disc's radius; the band beyond is the wakes'.
_LOOP_FILL = 0.6
# A wake ends at this fraction of its loop's disc radius, short of any neighbour.
_WAKE_REACH = 0.95


# --------------------------------------------------------------------------------------------
# Geometry helpers (plain floats; no hypothesis)
# --------------------------------------------------------------------------------------------

def lattice_circle_points(radius: int) -> list[tuple[int, int]]:
    """Every integer point on the circle ``x^2 + y^2 = radius^2``, sorted by angle."""
    found = []
    for x in range(-radius, radius + 1):
        rest = radius * radius - x * x
        y = math.isqrt(rest)
        if y * y == rest:
            found.append((x, y))
            if y:
                found.append((x, -y))
    return sorted(found, key=lambda p: math.atan2(p[1], p[0]))


def _inscribed_radius(points: list[Point], centre: Point) -> float:
    """Distance from ``centre`` to the nearest side of the closed polygon ``points``."""
    p = np.asarray(points, dtype=float) - np.asarray(centre, dtype=float)
    q = np.roll(p, -1, axis=0)
    d = q - p
    t = np.clip(-(p * d).sum(axis=1) / (d * d).sum(axis=1), 0.0, 1.0)
    nearest = p + t[:, None] * d
    return float(np.sqrt((nearest * nearest).sum(axis=1)).min())


def _max_angular_gap(points: list[Point], centre: Point) -> float:
    angles = np.sort(np.arctan2([y - centre[1] for _, y in points],
                                [x - centre[0] for x, _ in points]))
    gaps = np.diff(np.concatenate((angles, angles[:1] + 2 * math.pi)))
    return float(gaps.max())


@dataclass
class LoopPlan:
    """One closed loop being planned: its polygon, the disc it owns, its children's room.

    ``points`` run counter-clockwise about ``centre``; ``room`` is the radius about ``centre``
    left free inside the polygon for children; ``depth`` is 0 for the outer loop.
    """

    points: list[Point]
    centre: Point
    disc_radius: float
    room: float
    depth: int
    kind: str = "wall"
    reversed: bool = False
    rotation: int = 0
    repeat_first: bool = False


# --------------------------------------------------------------------------------------------
# Polygons
# --------------------------------------------------------------------------------------------

@st.composite
def _star(draw, centre: Point, radius: float, *, inner: float, max_points: int = 24,
          equal_radii: bool = False) -> list[Point]:
    """Counter-clockwise star about ``centre``: one vertex per angular sector, radii in
    ``[inner * radius, radius]``. A jitter below 0.7 of a sector and at least 5 sectors keep
    every gap below 0.7 * 180 degrees, so the polygon is simple and contains ``centre``."""
    n = draw(st.integers(5, max_points))
    jitter = draw(st.lists(st.floats(0.0, 0.7), min_size=n, max_size=n))
    turn = draw(st.floats(0.0, 2 * math.pi))
    if equal_radii:  # nearly co-circular: all on one circle, up to rounding
        fractions = [1.0] * n
    else:
        fractions = draw(st.lists(st.floats(inner, 1.0), min_size=n, max_size=n))
    points = []
    for k in range(n):
        angle = turn + 2 * math.pi * (k + jitter[k]) / n
        r = radius * fractions[k]
        points.append((centre[0] + r * math.cos(angle), centre[1] + r * math.sin(angle)))
    return points


@st.composite
def _lattice_polygon(draw, centre: Point, radius: float) -> list[Point]:
    """Exactly co-circular polygon: lattice points of a circle, scaled by a power of two so
    that its radius is at most ``radius``, about a dyadic ``centre``."""
    lattice = draw(st.sampled_from(_LATTICE_RADII))
    ring = lattice_circle_points(lattice)
    scale = 2.0 ** math.floor(math.log2(radius / lattice))
    # Every stride-th lattice point from some offset; all are exactly co-circular. Keep every
    # angular gap below 90 degrees, so the polygon holds its centre with room to spare.
    stride = draw(st.integers(1, max(1, len(ring) // 10)))
    chosen = ring[draw(st.integers(0, stride - 1))::stride]
    if len(chosen) < 8 or _max_angular_gap(chosen, (0, 0)) >= math.pi / 2:
        chosen = ring[::max(1, len(ring) // 12)]
    cx, cy = _dyadic(centre[0], scale), _dyadic(centre[1], scale)
    return [(cx + x * scale, cy + y * scale) for x, y in chosen]


def _dyadic(value: float, unit: float) -> float:
    """``value`` rounded to a multiple of ``unit`` (a power of two): sums stay exact."""
    return round(value / unit) * unit


@st.composite
def _box(draw, centre: Point, radius: float) -> list[Point]:
    """Counter-clockwise rectangle whose sides carry runs of exactly collinear points."""
    half_w = radius * draw(st.floats(0.55, 0.7))
    half_h = radius * draw(st.floats(0.55, 0.7))
    x0, x1 = centre[0] - half_w, centre[0] + half_w
    y0, y1 = centre[1] - half_h, centre[1] + half_h
    counts = draw(st.lists(st.integers(1, 12), min_size=4, max_size=4))
    if draw(st.integers(0, 7)) == 0:
        # now and then one long exactly collinear run (Hilbert-ordered insertion was quadratic
        # on those)
        counts[draw(st.integers(0, 3))] = draw(st.integers(40, 160))
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    points: list[Point] = []
    for side, n in enumerate(counts):
        (ax, ay), (bx, by) = corners[side], corners[(side + 1) % 4]
        for j in range(n):
            t = j / n
            # Along a horizontal side y stays ay bit for bit (and x along a vertical one).
            x = ax if ax == bx else ax + t * (bx - ax)
            y = ay if ay == by else ay + t * (by - ay)
            points.append((x, y))
    return points


@st.composite
def _refined_side(draw, points: list[Point], *, uneven: bool) -> list[Point]:
    """``points`` with one side split into a run of nearly collinear points.

    With ``uneven`` the side gets 50 to 150 points (100x finer than the rest); the run is then
    also nudged sideways by up to 1e-15 .. 1e-6 of the side's length.
    """
    n = len(points)
    side = draw(st.integers(0, n - 1))
    pieces = draw(st.integers(50, 150)) if uneven else draw(st.integers(2, 12))
    nudge = draw(st.sampled_from([0.0, 1e-15, 1e-12, 1e-9, 1e-6]))
    (ax, ay), (bx, by) = points[side], points[(side + 1) % n]
    length = math.hypot(bx - ax, by - ay)
    nx, ny = -(by - ay) / length, (bx - ax) / length
    offsets = draw(st.lists(st.floats(-1.0, 1.0), min_size=pieces - 1, max_size=pieces - 1))
    run = [(ax + j / pieces * (bx - ax) + nudge * length * offsets[j - 1] * nx,
            ay + j / pieces * (by - ay) + nudge * length * offsets[j - 1] * ny)
           for j in range(1, pieces)]
    return points[:side + 1] + run + points[side + 1:]


@st.composite
def _polygon(draw, centre: Point, radius: float, *, outer: bool) -> list[Point]:
    """A counter-clockwise simple polygon inside the disc (centre, radius), containing centre."""
    shape = draw(st.sampled_from(["star", "star", "star", "co-circular", "box", "lattice"]))
    if shape == "star":
        inner = draw(st.floats(0.5, 0.95)) if outer else draw(st.floats(0.5, 1.0))
        points = draw(_star(centre, radius, inner=inner))
    elif shape == "co-circular":
        points = draw(_star(centre, radius, inner=1.0, equal_radii=True))
    elif shape == "box":
        points = draw(_box(centre, radius))
    else:
        points = draw(_lattice_polygon(centre, radius))
    feature = draw(st.sampled_from(["none", "none", "collinear", "uneven"]))
    if feature != "none":
        points = draw(_refined_side(points, uneven=feature == "uneven"))
    return points


# --------------------------------------------------------------------------------------------
# Nesting: holes, islands, wakes
# --------------------------------------------------------------------------------------------

@st.composite
def _children(draw, parent: LoopPlan, loops: list[LoopPlan], max_depth: int) -> None:
    """Plan loops inside ``parent``'s room, in disjoint discs, and recurse into them."""
    if parent.depth >= max_depth or parent.room <= 0:
        return
    count = draw(st.integers(0, 4 if parent.depth == 0 else 2))
    discs: list[tuple[Point, float]] = []
    for _ in range(count):
        # A disc of relative radius f at relative distance d from the centre, kept if it fits
        # in the room and misses its siblings; a miss just plans one loop fewer.
        f = draw(st.floats(0.02, 0.5))
        d = draw(st.floats(0.0, 1.0)) * (1.0 - f)
        angle = draw(st.floats(0.0, 2 * math.pi))
        rho = f * parent.room
        c = (parent.centre[0] + d * parent.room * math.cos(angle),
             parent.centre[1] + d * parent.room * math.sin(angle))
        if any(math.dist(c, other) < 1.05 * (rho + r) for other, r in discs):
            continue
        discs.append((c, rho))
        points = draw(_polygon(c, _LOOP_FILL * rho, outer=False))
        room = 0.9 * _inscribed_radius(points, c)
        kind = draw(st.sampled_from(["wall", "wall", "wall", "boundary"]))
        child = LoopPlan(points=points, centre=c, disc_radius=rho, room=room,
                         depth=parent.depth + 1, kind=kind)
        loops.append(child)
        draw(_children(child, loops, max_depth))


@st.composite
def _wakes(draw, host: LoopPlan) -> list[list[Point]]:
    """Up to two wakes leaving ``host``'s wall nodes radially, on the fluid's side.

    The fluid lies outside a loop of odd depth (a hole): its wakes run away from its centre,
    into the band of its disc outside the polygon. It lies inside a loop of even depth (the
    outer loop, an island): its wakes run towards the centre and stop short of the room kept
    for the loop's children.
    """
    if host.kind != "wall":
        return []
    count = draw(st.integers(0, 2))
    starts = draw(st.lists(st.integers(0, len(host.points) - 1), min_size=count,
                           max_size=count, unique=True))
    wakes = []
    for start in starts:
        px, py = host.points[start]
        ux, uy = px - host.centre[0], py - host.centre[1]
        distance = math.hypot(ux, uy)
        if host.depth % 2:
            reach = _WAKE_REACH * host.disc_radius - distance
        else:
            reach = -(distance - 1.05 * host.room)
        n = draw(st.integers(1, 10))
        growth = draw(st.floats(1.0, 1.5))
        steps = np.cumsum(growth ** np.arange(n))
        fractions = steps / steps[-1]
        wake = [(px, py)] + [(px + float(reach * t) * ux / distance,
                              py + float(reach * t) * uy / distance) for t in fractions]
        wakes.append(wake)
    return wakes


# --------------------------------------------------------------------------------------------
# Whole documents
# --------------------------------------------------------------------------------------------

# Name stems without dots; a dot and the curve's position make every name unique.
_NAME_STEMS = st.from_regex(r"\A[A-Za-z_][A-Za-z0-9_-]{0,12}\Z", fullmatch=True)


def _chain(points: list[Point], cuts: list[int]) -> list[list[Point]]:
    """Split the closed polygon ``points`` at the vertex indices ``cuts`` into open arcs that
    share their end points exactly."""
    cuts = sorted(set(cuts))
    arcs = []
    for k, start in enumerate(cuts):
        end = cuts[(k + 1) % len(cuts)]
        if end > start:
            arcs.append(points[start:end + 1])
        else:
            arcs.append(points[start:] + points[:end + 1])
    return arcs


@st.composite
def _transform(draw) -> tuple[float, float, float]:
    """Scale and offset: either exact (a power of two, dyadic offset) or any float."""
    if draw(st.booleans()):
        scale = 2.0 ** draw(st.integers(-20, 20))
        unit = scale / 2048
        ox = round(draw(st.floats(-50.0, 50.0)) * 2048) * unit
        oy = round(draw(st.floats(-50.0, 50.0)) * 2048) * unit
    else:
        scale = 10.0 ** draw(st.floats(-6.0, 6.0))
        ox = scale * draw(st.floats(-50.0, 50.0))
        oy = scale * draw(st.floats(-50.0, 50.0))
    if draw(st.booleans()):
        ox = oy = 0.0
    return scale, ox, oy


@st.composite
def valid_geometries(draw, *, max_depth: int = 3, allow_layers: bool = True) -> Document:
    """A valid ``frod.geometry/1`` document (see the module docstring for what it holds)."""
    outer_points = draw(_polygon((0.0, 0.0), 1.0, outer=True))
    outer = LoopPlan(points=outer_points, centre=(0.0, 0.0), disc_radius=1.0,
                     room=0.95 * _inscribed_radius(outer_points, (0.0, 0.0)), depth=0,
                     kind=draw(st.sampled_from(["farfield", "farfield", "boundary", "wall"])))
    loops = [outer]
    draw(_children(outer, loops, max_depth))
    for loop in loops:
        loop.reversed = draw(st.booleans())
        loop.rotation = draw(st.integers(0, len(loop.points) - 1))
        loop.repeat_first = draw(st.integers(0, 9)) == 0
    # The outer loop is one closed curve or a chain of open arcs of random kinds; wakes leave
    # only whole wall loops.
    n_arcs = draw(st.sampled_from([1, 1, 1, 2, 3, 4]))
    hosts = loops if n_arcs == 1 else loops[1:]
    wakes = [w for loop in hosts for w in draw(_wakes(loop))]

    # Curves: the outer loop, then the inner loops, then the wakes (shuffled below).
    raw_curves: list[tuple[str, bool, list[Point]]] = []
    if n_arcs == 1:
        raw_curves.append((outer.kind, True, _oriented(outer)))
    else:
        cuts = draw(st.lists(st.integers(0, len(outer.points) - 1), min_size=n_arcs,
                             max_size=n_arcs, unique=True))
        for arc in _chain(_oriented(outer, closing=False), cuts):
            if draw(st.booleans()):
                arc = arc[::-1]
            raw_curves.append((draw(st.sampled_from(["farfield", "boundary", "wall"])), False,
                               arc))
    for loop in loops[1:]:
        raw_curves.append((loop.kind, True, _oriented(loop)))
    for wake in wakes:
        raw_curves.append(("wake", False, wake))
    order = draw(st.permutations(range(len(raw_curves))))
    stems = draw(st.lists(_NAME_STEMS, min_size=len(raw_curves), max_size=len(raw_curves)))
    names = [stem if draw(st.booleans()) and stems.count(stem) == 1 else f"{stem}.{k}"
             for k, stem in enumerate(stems)]

    scale, ox, oy = draw(_transform())
    curves = []
    for index, name in zip(order, names):
        kind, closed, points = raw_curves[index]
        curve: dict[str, Any] = {"name": name, "kind": kind,
                                 "points": [[_flush(scale * x + ox), _flush(scale * y + oy)]
                                            for x, y in points]}
        if kind == "wake" or not closed or draw(st.booleans()):
            curve["closed"] = closed
        curves.append(curve)

    document: Document = {"format": FORMAT, "curves": curves}
    if allow_layers and draw(st.integers(0, 3)) == 0:
        layers: dict[str, Any] = {
            "thickness": scale * draw(st.floats(0.002, 0.1)),
            "max_aspect_ratio": draw(st.sampled_from([1.0, 2.0, 10.0, 100.0, 1000.0])),
        }
        law = draw(st.sampled_from([None, "exact", "supercircle"]))
        if law is not None:
            layers["law"] = law
        document["layers"] = layers
    if len(curves) >= 2 and draw(st.integers(0, 3)) == 0:
        pairs = draw(st.lists(st.lists(st.sampled_from([c["name"] for c in curves]),
                                       min_size=2, max_size=2, unique=True),
                              min_size=1, max_size=3))
        document["disconnect"] = pairs
    if draw(st.booleans()):
        document["tolerance"] = draw(st.floats(0.5, 1.0))
    return document


def _flush(value: float) -> float:
    """Rounding noise about zero (e.g. 1e-51) as 0: the format refuses magnitudes below 1e-40,
    and no feature of these geometries is anywhere near that small."""
    return 0.0 if abs(value) < 1e-30 else value


def _oriented(loop: LoopPlan, closing: bool = True) -> list[Point]:
    """The loop's points as they go into the document: rotated, maybe reversed, maybe with the
    first point repeated at the end (which the format accepts and drops)."""
    points = loop.points[loop.rotation:] + loop.points[:loop.rotation]
    if loop.reversed:
        points = points[::-1]
    if closing and loop.repeat_first:
        points = points + points[:1]
    return points


# --------------------------------------------------------------------------------------------
# Invalid documents
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class InvalidCase:
    """A document that breaks ``rule``, one of :data:`MUTATIONS`."""

    rule: str
    document: Document


def _loop_curves(document: Document) -> list[int]:
    return [i for i, c in enumerate(document["curves"]) if c["kind"] != "wake"]


def _closed_curves(document: Document) -> list[int]:
    return [i for i, c in enumerate(document["curves"])
            if c["kind"] != "wake" and c.get("closed", True)]


def _bounds(document: Document) -> tuple[float, float, float, float]:
    xs = [p[0] for c in document["curves"] for p in c["points"]]
    ys = [p[1] for c in document["curves"] for p in c["points"]]
    return min(xs), min(ys), max(xs), max(ys)


def _fresh_name(document: Document, stem: str) -> str:
    names = {c["name"] for c in document["curves"]}
    k = 0
    while f"{stem}{k}" in names:
        k += 1
    return f"{stem}{k}"


def _bowtie(cx: float, cy: float, half: float) -> list[list[float]]:
    return [[cx - half, cy - half], [cx + half, cy + half], [cx + half, cy - half],
            [cx - half, cy + half]]


@st.composite
def invalid_geometries(draw, rule: str | None = None) -> InvalidCase:
    """A valid document with exactly one rule of the format broken: ``rule`` (one of
    :data:`MUTATIONS`), or any of them."""
    document = copy.deepcopy(draw(valid_geometries(max_depth=2)))
    curves = document["curves"]
    if rule is None:
        rule = draw(st.sampled_from(MUTATIONS))
    elif rule not in MUTATIONS:
        raise ValueError(f"unknown rule {rule!r}")
    pick = lambda items: items[draw(st.integers(0, len(items) - 1))]  # noqa: E731
    any_curve = pick(range(len(curves)))
    curve = curves[any_curve]
    point = pick(range(len(curve["points"])))
    x0, y0, x1, y1 = _bounds(document)
    size = max(x1 - x0, y1 - y0)

    if rule == "non-finite coordinate":
        curve["points"][point][draw(st.integers(0, 1))] = draw(
            st.sampled_from([math.nan, math.inf, -math.inf]))
    elif rule == "coordinate beyond 1e100":
        curve["points"][point][draw(st.integers(0, 1))] = draw(
            st.sampled_from([1e101, -1e300, 10 ** 400]))
    elif rule == "coordinate not a number":
        curve["points"][point][draw(st.integers(0, 1))] = draw(
            st.sampled_from(["1.0", None, True, [1.0], {"x": 1}]))
    elif rule == "point not a pair":
        curve["points"][point] = draw(st.sampled_from([[1.0], [1.0, 2.0, 3.0], 1.0, "xy", {}]))
    elif rule == "points not a list":
        curve["points"] = draw(st.sampled_from([None, "[[0,0]]", 3, {"0": [0, 0]}]))
    elif rule == "duplicate name":
        other = pick([i for i in range(len(curves))] if len(curves) > 1 else [0])
        if other == any_curve:
            curves.append(copy.deepcopy(curve))  # a copy also crosses: still invalid
        else:
            curves[other]["name"] = curve["name"]
    elif rule == "invalid name":
        curve["name"] = draw(st.sampled_from(["", "1abc", "a b", "a/b", "ä", "x" * 65, 7, None]))
    elif rule == "unknown kind":
        curve["kind"] = draw(st.sampled_from(["Wall", "inlet", "", 3, None]))
    elif rule == "unknown field":
        where = draw(st.sampled_from(["top", "curve", "layers"]))
        if where == "top":
            document["extra"] = 1
        elif where == "curve":
            curve["colour"] = "red"
        else:
            document["layers"] = {"thickness": 0.1 * size, "max_aspect_ratio": 10, "rows": 3}
    elif rule == "missing field":
        where = draw(st.sampled_from(["format", "curves", "name", "kind", "points"]))
        if where in ("format", "curves"):
            del document[where]
        else:
            del curve[where]
    elif rule == "wrong format":
        document["format"] = draw(st.sampled_from(["frod.geometry/2", "", None, 1,
                                                   "FROD.GEOMETRY/1"]))
    elif rule == "not an object":
        document = draw(st.sampled_from([[], [document], "frod", 1, None]))  # type: ignore
    elif rule == "curves not a list":
        document["curves"] = draw(st.sampled_from([{}, "curves", 1, None]))
    elif rule == "no curves":
        document["curves"] = []
        document.pop("disconnect", None)
    elif rule == "only wakes":
        document["curves"] = [{"name": "w", "kind": "wake", "points": [[0, 0], [1, 0]]}]
        document.pop("disconnect", None)
    elif rule == "zero-length segment":
        position = min(point, len(curve["points"]) - 2) if len(curve["points"]) > 1 else 0
        curve["points"].insert(position + 1, list(curve["points"][position]))
    elif rule == "too few points":
        closed = curve.get("closed", curve["kind"] != "wake")
        curve["points"] = curve["points"][:2 if closed else 1]
    elif rule == "self-crossing curve":
        index = pick(_closed_curves(document) or [any_curve])
        curves[index]["points"] = _bowtie(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.01 * size)
        curves[index]["closed"] = True
        if curves[index]["kind"] == "wake":
            curves[index]["kind"] = "wall"
    elif rule == "bowtie curve added":
        curves.append({"name": _fresh_name(document, "bowtie"), "kind": "wall",
                       "points": _bowtie(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.01 * size)})
    elif rule == "loop crosses the outer boundary":
        # A small star centred on a node of a loop curve: that curve passes through its
        # inside and also runs outside it, so the two must cross.
        host = curves[pick(_loop_curves(document))]
        cx, cy = host["points"][pick(range(len(host["points"])))]
        reach = 0.25 * _shortest_segment(host)
        curves.append({"name": _fresh_name(document, "crossing"), "kind": "wall",
                       "points": [[cx + reach * math.cos(a), cy + reach * math.sin(a)]
                                  for a in np.linspace(0.1, 2 * math.pi + 0.1, 7)[:-1]]})
    elif rule == "loop touches a node":
        # A triangle with one corner exactly on another curve's node, the rest outside.
        host = curves[pick(_loop_curves(document))]
        cx, cy = host["points"][pick(range(len(host["points"])))]
        curves.append({"name": _fresh_name(document, "touching"), "kind": "wall",
                       "points": [[cx, cy], [x1 + size, y1 + size],
                                  [x1 + size, y1 + 2 * size]]})
    elif rule == "loop outside the domain":
        curves.append({"name": _fresh_name(document, "stray"), "kind": "wall",
                       "points": [[x1 + size, y0], [x1 + 2 * size, y0],
                                  [x1 + 1.5 * size, y1]]})
    elif rule == "open curve does not chain":
        closed = _closed_curves(document)
        if closed:
            target = curves[pick(closed)]
            target["closed"] = False
            if target["points"][0] == target["points"][-1]:
                # Its repeated first point would chain the open curve to itself.
                target["points"].pop()
        else:
            # The outer loop is a chain of open arcs: cut one arc short of its partner.
            target = curves[pick(_loop_curves(document))]
            target["points"].pop()
    elif rule == "closed wake":
        curves.append({"name": _fresh_name(document, "wake"), "kind": "wake", "closed": True,
                       "points": [[x0, y0], [x1, y0], [x1, y1]]})
    elif rule == "wake outside the fluid":
        curves.append({"name": _fresh_name(document, "wake"), "kind": "wake",
                       "points": [[x1 + size, y0], [x1 + 2 * size, y0]]})
    elif rule == "wake crossing a curve":
        curves.append({"name": _fresh_name(document, "wake"), "kind": "wake",
                       "points": [[0.5 * (x0 + x1), 0.5 * (y0 + y1)], [x1 + size, y1 + size]]})
    elif rule == "wake starting on a non-wall node":
        host = curves[pick(_loop_curves(document))]
        start = host["points"][pick(range(len(host["points"])))]
        if host["kind"] == "wall":
            host["kind"] = "boundary"
        curves.append({"name": _fresh_name(document, "wake"), "kind": "wake",
                       "points": [list(start), [x1 + size, y1 + size]]})
    elif rule == "bad tolerance":
        document["tolerance"] = draw(st.one_of(
            st.floats(-1e9, 0.4999), st.floats(1.0001, 1e9),
            st.sampled_from([math.nan, math.inf, "0.6", None, True, [0.6]])))
    elif rule == "bad layers":
        document["layers"] = draw(st.sampled_from([
            {"thickness": 0.0, "max_aspect_ratio": 10}, {"thickness": -1.0, "max_aspect_ratio": 10},
            {"thickness": math.nan, "max_aspect_ratio": 10},
            {"thickness": 0.1, "max_aspect_ratio": 0.5},
            {"thickness": 0.1, "max_aspect_ratio": math.inf},
            {"thickness": "0.1", "max_aspect_ratio": 10}, {"thickness": 0.1},
            {"max_aspect_ratio": 10}, {"thickness": 0.1, "max_aspect_ratio": 10, "law": "cubic"},
            [0.1, 10], "thick", 3]))
    elif rule == "bad disconnect":
        names = [c["name"] for c in curves]
        document["disconnect"] = draw(st.sampled_from([
            [[names[0], names[0]]], [[names[0], "no such curve!"]], [[names[0]]],
            [names[0]], "all", [[names[0], 1]], {"a": "b"}]))
    elif rule == "closed not a boolean":
        curve["closed"] = draw(st.sampled_from(["true", 1, 0, None]))
    return InvalidCase(rule=rule, document=document)


def _shortest_segment(curve: dict) -> float:
    p = np.asarray(curve["points"], dtype=float)
    closed = curve.get("closed", curve["kind"] != "wake")
    following = np.roll(p, -1, axis=0) if closed else p[1:]
    leading = p if closed else p[:-1]
    return float(np.hypot(*(following - leading).T).min())


MUTATIONS = (
    "non-finite coordinate", "coordinate beyond 1e100", "coordinate not a number",
    "point not a pair", "points not a list", "duplicate name", "invalid name", "unknown kind",
    "unknown field", "missing field", "wrong format", "not an object", "curves not a list",
    "no curves", "only wakes", "zero-length segment", "too few points", "self-crossing curve",
    "bowtie curve added", "loop crosses the outer boundary", "loop touches a node",
    "loop outside the domain", "open curve does not chain", "closed wake",
    "wake outside the fluid", "wake crossing a curve", "wake starting on a non-wall node",
    "bad tolerance", "bad layers", "bad disconnect", "closed not a boolean",
)


# --------------------------------------------------------------------------------------------
# Arbitrary JSON
# --------------------------------------------------------------------------------------------

_SCALARS = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True),
                     st.text(max_size=8))


def _json_values(max_leaves: int = 30) -> st.SearchStrategy[Any]:
    return st.recursive(_SCALARS, lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)),
        max_leaves=max_leaves)


def _replace_somewhere(draw, value: Any, replacement: Any) -> Any:
    """``value`` with one randomly chosen nested item (or itself) replaced."""
    if not isinstance(value, (list, dict)) or not value or draw(st.integers(0, 3)) == 0:
        return replacement
    if isinstance(value, list):
        index = draw(st.integers(0, len(value) - 1))
        return value[:index] + [_replace_somewhere(draw, value[index], replacement)] + \
            value[index + 1:]
    key = draw(st.sampled_from(sorted(value, key=str)))
    changed = dict(value)
    changed[key] = _replace_somewhere(draw, value[key], replacement)
    return changed


@st.composite
def json_junk(draw) -> Any:
    """Arbitrary JSON, a document with keys of the format over random values, or a valid
    document with one nested part replaced by random JSON."""
    how = draw(st.sampled_from(["any", "shaped", "mutated"]))
    if how == "any":
        return draw(_json_values())
    if how == "shaped":
        curve = st.fixed_dictionaries({}, optional={
            "name": _json_values(3), "kind": st.one_of(st.sampled_from(
                ["wall", "farfield", "wake", "boundary"]), _json_values(3)),
            "closed": _json_values(2), "points": _json_values(12)})
        return draw(st.fixed_dictionaries({"format": st.just(FORMAT)}, optional={
            "curves": st.one_of(st.lists(curve, max_size=3), _json_values(5)),
            "layers": _json_values(4), "disconnect": _json_values(4),
            "tolerance": _json_values(2)}))
    document = draw(valid_geometries(max_depth=1, allow_layers=True))
    return _replace_somewhere(draw, document, draw(_json_values(10)))
