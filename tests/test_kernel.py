"""Properties of the constrained Delaunay kernel, checked with exact arithmetic.

Every geometric verdict of these tests (orientation, in-circle, areas, point in polygon) is
computed exactly: all coordinates of one triangulation are doubles, hence dyadic rationals, so
multiplying them by their largest denominator turns them into Python integers without rounding
(:class:`ExactPoints`). Integer arithmetic on those is exact rational arithmetic with the
common denominator factored out; numpy object arrays only batch the Python-integer operations.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mesher_core import TriangulationError
from mesher_core.kernel._cdt_cy import Triangulation, brio_order, hilbert_order

INSERTED_DUPLICATE = -1
OUTSIDE = -2
ON_CONSTRAINT = -3
BLOCKED = -4
PROTECTED_FLAG = 2
OUTSIDE_FLAG = 4

KERNEL_SETTINGS = settings(max_examples=200, deadline=None,
                           suppress_health_check=[HealthCheck.too_slow])



# ============================================================================ exact geometry


class ExactPoints:
    """Coordinates of a point set as exact integers ``x * 2**k`` with one ``k`` for all."""

    def __init__(self, points: np.ndarray) -> None:
        exact = [Fraction(float(value)) for value in np.asarray(points, dtype=np.float64).ravel()]
        self.denominator = max((value.denominator for value in exact), default=1)
        ints = [int(value * self.denominator) for value in exact]
        self.x = np.array(ints[0::2], dtype=object)
        self.y = np.array(ints[1::2], dtype=object)

    def orient(self, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Twice the signed areas of the triangles (a, b, c), vectorised over index arrays."""
        x, y = self.x, self.y
        return (x[a] - x[c]) * (y[b] - y[c]) - (y[a] - y[c]) * (x[b] - x[c])

    def incircle(self, a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
        """> 0 where d lies strictly inside the circle through counter-clockwise a, b, c."""
        x, y = self.x, self.y
        adx, ady = x[a] - x[d], y[a] - y[d]
        bdx, bdy = x[b] - x[d], y[b] - y[d]
        cdx, cdy = x[c] - x[d], y[c] - y[d]
        return ((adx * adx + ady * ady) * (bdx * cdy - cdx * bdy)
                + (bdx * bdx + bdy * bdy) * (cdx * ady - adx * cdy)
                + (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady))


def twice_hull_area(xs: Sequence[int], ys: Sequence[int]) -> int:
    """Twice the area of the convex hull of integer points (Andrew's monotone chain)."""
    pts = sorted(set(zip(xs, ys)))

    def cross(o: tuple[int, int], a: tuple[int, int], b: tuple[int, int]) -> int:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def chain(sequence: list[tuple[int, int]]) -> list[tuple[int, int]]:
        out: list[tuple[int, int]] = []
        for p in sequence:
            while len(out) >= 2 and cross(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    hull = chain(pts)[:-1] + chain(pts[::-1])[:-1]
    return twice_polygon_area(hull)


def twice_polygon_area(vertices: Sequence[tuple[int, int]]) -> int:
    """Twice the signed (shoelace) area of a polygon with integer vertices."""
    n = len(vertices)
    return sum(vertices[i][0] * vertices[(i + 1) % n][1] - vertices[(i + 1) % n][0] * vertices[i][1]
               for i in range(n))


# ============================================================================ mesh checks


class Edges:
    """Directed edges of a triangle array with their opposite vertex and their twin."""

    def __init__(self, triangles: np.ndarray, n_vertices: int) -> None:
        t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        self.triangles = t
        self.tail = t[:, [1, 2, 0]].ravel()
        self.head = t[:, [2, 0, 1]].ravel()
        self.opposite = t.ravel()
        self.owner = np.repeat(np.arange(len(t)), 3)
        self.n = max(n_vertices, 1)
        keys = self.tail * self.n + self.head
        order = np.argsort(keys)
        sorted_keys = keys[order]
        assert not np.any(sorted_keys[1:] == sorted_keys[:-1]), \
            "a directed edge belongs to two triangles: the triangles overlap"
        self.has_twin = np.zeros(len(keys), dtype=bool)
        self.twin = np.full(len(keys), -1)
        if len(keys):
            twin_keys = self.head * self.n + self.tail
            pos = np.minimum(np.searchsorted(sorted_keys, twin_keys), len(keys) - 1)
            self.has_twin = sorted_keys[pos] == twin_keys
            self.twin = np.where(self.has_twin, order[pos], -1)

    def undirected_keys(self) -> np.ndarray:
        lo, hi = np.minimum(self.tail, self.head), np.maximum(self.tail, self.head)
        return np.unique(lo * self.n + hi)


def edge_keys(pairs: np.ndarray, n_vertices: int) -> set[int]:
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    lo, hi = pairs.min(axis=1), pairs.max(axis=1)
    return set((lo * max(n_vertices, 1) + hi).tolist())


def assert_ccw(exact: ExactPoints, triangles: np.ndarray) -> None:
    areas = exact.orient(triangles[:, 0], triangles[:, 1], triangles[:, 2])
    assert (areas > 0).all(), f"{int((areas <= 0).sum())} triangles are not counter-clockwise"


def assert_locally_delaunay(exact: ExactPoints, triangles: np.ndarray,
                            constrained: np.ndarray | None = None) -> None:
    """No vertex across an unconstrained interior edge lies strictly inside a circumcircle."""
    edges = Edges(triangles, len(exact.x))
    inner = edges.has_twin.copy()
    if constrained is not None and len(constrained):
        fixed = edge_keys(constrained[:, :2], edges.n)
        lo = np.minimum(edges.tail, edges.head)
        hi = np.maximum(edges.tail, edges.head)
        inner &= ~np.isin(lo * edges.n + hi, list(fixed))
    t = edges.triangles[edges.owner[inner]]
    far = edges.opposite[edges.twin[inner]]
    det = exact.incircle(t[:, 0], t[:, 1], t[:, 2], far)
    bad = np.flatnonzero(det > 0)
    assert bad.size == 0, (f"{bad.size} edges are not locally Delaunay, e.g. triangle "
                           f"{t[bad[0]].tolist()} has vertex {int(far[bad[0]])} in its circle")


def assert_valid_delaunay(tr: Triangulation, points: np.ndarray, ids: np.ndarray) -> None:
    """The full set of checks for an unconstrained triangulation of ``points``."""
    assert tr.check()
    triangles = tr.triangles()
    vertices = tr.points()
    exact = ExactPoints(vertices)
    assert_ccw(exact, triangles)
    assert_locally_delaunay(exact, triangles)

    # every input point is a vertex, duplicates share the vertex of an equal point
    assert ids.shape == (len(points),)
    np.testing.assert_array_equal(vertices[ids], points)
    used = np.unique(triangles)
    assert set(ids.tolist()) == set(used.tolist())
    assert len(used) == len({(float(x), float(y)) for x, y in points})

    # the triangles tile the convex hull: exact area, and a disc-like complex (V - E + F = 1)
    twice_area = exact.orient(triangles[:, 0], triangles[:, 1], triangles[:, 2]).sum()
    assert twice_area == twice_hull_area(exact.x[used].tolist(), exact.y[used].tolist())
    edges = Edges(triangles, len(vertices))
    assert len(used) - len(edges.undirected_keys()) + len(triangles) == 1


def triangulate(points: np.ndarray, spatial_sort: bool = True) -> tuple[Triangulation, np.ndarray]:
    tr = Triangulation()
    return tr, tr.insert_points(points, spatial_sort=spatial_sort)


def exactly_collinear(points: np.ndarray) -> bool:
    """True when no three distinct points of the set span a triangle (fewer than 3 included)."""
    exact = ExactPoints(points)
    first_copy = {}
    for i, key in enumerate(zip(exact.x.tolist(), exact.y.tolist())):
        first_copy.setdefault(key, i)
    distinct = np.array(sorted(first_copy.values()), dtype=np.int64)
    if len(distinct) < 3:
        return True
    a, b, rest = distinct[0], distinct[1], distinct[2:]
    return bool((exact.orient(np.full(len(rest), a), np.full(len(rest), b), rest) == 0).all())


# ============================================================================ point sets


def as_points(values: Sequence[tuple[float, float]] | np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).reshape(-1, 2)


# Non-zero coordinates stay above 1e-30: with subnormal coordinate differences the products in
# the predicates underflow and no floating-point predicate is exact (see test_predicates.py).
unit = st.one_of(st.just(0.0), st.floats(min_value=1e-30, max_value=1.0))
seeds = st.integers(min_value=0, max_value=2 ** 32 - 1)


@st.composite
def uniform_points(draw: st.DrawFn) -> np.ndarray:
    return as_points(draw(st.lists(st.tuples(unit, unit), min_size=3, max_size=120)))


@st.composite
def clustered_points(draw: st.DrawFn) -> np.ndarray:
    rng = np.random.default_rng(draw(seeds))
    n_clusters = draw(st.integers(1, 5))
    spread = draw(st.sampled_from([1e-2, 1e-5, 1e-9]))
    centres = rng.random((n_clusters, 2))
    sizes = rng.integers(3, 40, n_clusters)
    return as_points(np.concatenate([c + spread * rng.standard_normal((k, 2))
                                     for c, k in zip(centres, sizes)]))


@st.composite
def grid_points(draw: st.DrawFn) -> np.ndarray:
    """Square grids (every unit square is four co-circular points), optionally thinned."""
    nx, ny = draw(st.integers(2, 14)), draw(st.integers(2, 14))
    spacing = draw(st.sampled_from([1.0, 0.1, 0.25, 3.0]))
    origin = draw(st.sampled_from([0.0, -7.0, 100.0]))
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pts = as_points(np.stack([origin + spacing * i.ravel(), origin + spacing * j.ravel()], 1))
    rng = np.random.default_rng(draw(seeds))
    keep = rng.random(len(pts)) < draw(st.sampled_from([1.0, 0.7]))
    keep[0] = True
    return rng.permutation(pts[keep])


@st.composite
def collinear_runs(draw: st.DrawFn) -> np.ndarray:
    """A few exactly straight runs of integer points, plus a few strays."""
    rng = np.random.default_rng(draw(seeds))
    runs = []
    for _ in range(draw(st.integers(1, 4))):
        start = rng.integers(-20, 20, 2)
        step = rng.integers(-3, 4, 2)
        if not step.any():
            step = np.array([1, 0])
        runs.append(start + np.outer(np.arange(rng.integers(3, 30)), step))
    runs.append(rng.integers(-20, 20, (draw(st.integers(0, 4)), 2)))
    return as_points(rng.permutation(np.concatenate(runs)))


def square_boundary(per_side: int, half: float = 1.0) -> np.ndarray:
    """``4 * per_side`` nodes evenly spaced along the sides of a square, in order round it."""
    t = np.linspace(-half, half, per_side + 1)[:-1]
    return np.concatenate([np.column_stack((t, np.full(per_side, -half))),
                           np.column_stack((np.full(per_side, half), t)),
                           np.column_stack((-t, np.full(per_side, half))),
                           np.column_stack((np.full(per_side, -half), -t))])


@st.composite
def square_boundaries(draw: st.DrawFn) -> np.ndarray:
    """Long exactly collinear runs: the integer nodes round a square (many co-circular
    quadruples too), in order round it or shuffled, maybe with a few interior strays."""
    per_side = draw(st.integers(2, 300))
    pts = as_points(square_boundary(per_side, per_side / 2) + per_side / 2)
    rng = np.random.default_rng(draw(seeds))
    if draw(st.booleans()):
        pts = rng.permutation(pts)
    strays = rng.integers(1, per_side, (draw(st.integers(0, 3)), 2))
    return np.concatenate([pts, as_points(strays)])


@st.composite
def with_duplicates(draw: st.DrawFn) -> np.ndarray:
    base = draw(st.one_of(uniform_points(), grid_points()))
    rng = np.random.default_rng(draw(seeds))
    copies = base[rng.integers(0, len(base), rng.integers(1, 2 * len(base) + 1))]
    return as_points(rng.permutation(np.concatenate([base, copies])))


# Radii whose circle holds many integer points: 1105 = 5 * 13 * 17 has 108 of them.
LATTICE_RADII = [5, 25, 65, 325, 1105]


@st.composite
def circle_points(draw: st.DrawFn) -> np.ndarray:
    """Integer points on one circle (exactly co-circular), or a rounded circle, maybe a centre."""
    if draw(st.booleans()):
        r = draw(st.sampled_from(LATTICE_RADII))
        xs = np.arange(-r, r + 1)
        pts = [(x, y) for x in xs for y in (-math.isqrt(r * r - x * x), math.isqrt(r * r - x * x))
               if x * x + y * y == r * r]
        pts = as_points(sorted(set(pts)))
    else:
        n = draw(st.integers(3, 150))
        angles = 2 * np.pi * np.arange(n) / n
        pts = as_points(np.stack([np.cos(angles), np.sin(angles)], 1))
    if draw(st.booleans()):
        pts = np.concatenate([pts, [[0.0, 0.0]]])
    rng = np.random.default_rng(draw(seeds))
    return rng.permutation(pts)


@st.composite
def rescaled(draw: st.DrawFn) -> np.ndarray:
    """Any point set at micro or mega scale and far from the origin (rounding everything)."""
    base = draw(st.one_of(uniform_points(), grid_points(), circle_points(), collinear_runs()))
    lo, hi = base.min(axis=0), base.max(axis=0)
    base = (base - lo) / max(float((hi - lo).max()), 1.0)
    scale = draw(st.sampled_from([1e-6, 1e6]))
    offset = draw(st.sampled_from([0.0, 1.0, -3.7e3, 2.5e6]))
    return base * scale + offset


any_point_set = st.one_of(uniform_points(), clustered_points(), grid_points(), collinear_runs(),
                          with_duplicates(), circle_points(), rescaled())


# ============================================================================ Delaunay tests


POINT_SETS = {
    "uniform": uniform_points(),
    "clustered": clustered_points(),
    "grid": grid_points(),
    "collinear-runs": collinear_runs(),
    "square-boundary": square_boundaries(),
    "duplicates": with_duplicates(),
    "circle": circle_points(),
    "rescaled": rescaled(),
}


@pytest.mark.parametrize("kind", POINT_SETS)
@KERNEL_SETTINGS
@given(data=st.data(), spatial_sort=st.booleans())
def test_delaunay_of_point_sets(kind: str, data: st.DataObject, spatial_sort: bool) -> None:
    points = data.draw(POINT_SETS[kind], label="points")
    if exactly_collinear(points):
        with pytest.raises(TriangulationError, match="collinear"):
            triangulate(points, spatial_sort)
        return
    tr, ids = triangulate(points, spatial_sort)
    assert_valid_delaunay(tr, points, ids)


@settings(max_examples=100, deadline=None)
@given(start=st.tuples(st.integers(-50, 50), st.integers(-50, 50)),
       step=st.tuples(st.integers(-5, 5), st.integers(-5, 5)).filter(lambda s: s != (0, 0)),
       n=st.integers(1, 60), scale=st.sampled_from([1.0, 0.1, 1e-6, 1e6]),
       repeat=st.booleans())
def test_all_collinear_input_is_refused(start: tuple[int, int], step: tuple[int, int], n: int,
                                        scale: float, repeat: bool) -> None:
    k = np.arange(n)
    pts = as_points(np.stack([start[0] + k * step[0], start[1] + k * step[1]], 1) * scale)
    if repeat:
        pts = np.concatenate([pts, pts[::-1]])
    # scaling by 0.1 rounds: only ask for the error when the rounded points stay collinear
    assume(exactly_collinear(pts))
    with pytest.raises(TriangulationError, match="collinear"):
        Triangulation().insert_points(pts)


def test_single_point_and_identical_points_are_refused() -> None:
    for pts in ([[1.0, 2.0]], [[1.0, 2.0]] * 5):
        with pytest.raises(TriangulationError, match="collinear"):
            Triangulation().insert_points(pts)


def test_empty_input_is_a_no_op() -> None:
    tr = Triangulation()
    assert tr.insert_points(np.zeros((0, 2))).shape == (0,)
    assert tr.triangles().shape == (0, 3)
    assert tr.n_vertices == 0


def test_non_finite_points_are_refused() -> None:
    with pytest.raises(TriangulationError, match="finite"):
        Triangulation().insert_points([[0.0, 0.0], [1.0, 0.0], [0.0, math.nan]])


@KERNEL_SETTINGS
@given(first=uniform_points(), second=st.one_of(uniform_points(), grid_points()))
def test_two_batches_give_the_delaunay_triangulation_of_the_union(first: np.ndarray,
                                                                  second: np.ndarray) -> None:
    assume(not exactly_collinear(first))
    tr = Triangulation()
    ids = np.concatenate([tr.insert_points(first), tr.insert_points(second)])
    assert_valid_delaunay(tr, np.concatenate([first, second]), ids)


@settings(max_examples=30, deadline=None)
@given(seed=seeds)
def test_frontal_order_insertion(seed: int) -> None:
    # The mesher inserts nodes row by row, by increasing distance from the body.
    rng = np.random.default_rng(seed)
    pts = rng.random((400, 2)) - 0.5
    pts = pts[np.argsort(np.hypot(pts[:, 0], pts[:, 1]))]
    tr, ids = triangulate(pts, spatial_sort=False)
    assert_valid_delaunay(tr, pts, ids)


@settings(max_examples=50, deadline=None)
@given(points=any_point_set)
def test_hilbert_order_is_a_permutation(points: np.ndarray) -> None:
    order = hilbert_order(points)
    assert order.dtype == np.int64
    np.testing.assert_array_equal(np.sort(order), np.arange(len(points)))


@settings(max_examples=50, deadline=None)
@given(points=st.one_of(any_point_set, square_boundaries()))
def test_brio_order_is_a_deterministic_permutation(points: np.ndarray) -> None:
    order = brio_order(points)
    assert order.dtype == np.int64
    np.testing.assert_array_equal(np.sort(order), np.arange(len(points)))
    np.testing.assert_array_equal(brio_order(points), order)


def _best_insertion_seconds(points: np.ndarray, runs: int = 3) -> float:
    best = math.inf
    for _ in range(runs):
        started = time.perf_counter()
        Triangulation().insert_points(points)
        best = min(best, time.perf_counter() - started)
    return best


def test_long_collinear_runs_insert_as_fast_as_a_circle() -> None:
    """Plain Hilbert order was quadratic on a square's sides: cavities of a side's nodes held
    the long thin triangles fanning to the next side (64 000 nodes: 3.9 s against 0.11 s for a
    circle of as many). The randomised rounds of ``brio_order`` make it linear."""
    n = 64_000
    angles = 2 * np.pi * np.arange(n) / n
    circle = np.column_stack((10 * np.cos(angles), 10 * np.sin(angles)))
    square = square_boundary(n // 4, 8.0)
    circle_s = _best_insertion_seconds(circle)
    square_s = _best_insertion_seconds(square)
    assert square_s < 3 * circle_s + 0.05, (square_s, circle_s)


# ============================================================================ polygons with holes


def quantise(values: np.ndarray) -> np.ndarray:
    # Multiples of 2**-24: midpoints of segments are then exact doubles lying on the segment.
    return np.round(values * 2.0 ** 24) / 2.0 ** 24


def inradius(centre: np.ndarray, ring: np.ndarray) -> float:
    """Distance from ``centre`` to the nearest point of the closed polygon ``ring``."""
    p, q = ring, np.roll(ring, -1, axis=0)
    d = q - p
    t = np.clip(np.einsum("ij,ij->i", centre - p, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    return float(np.hypot(*(p + t[:, None] * d - centre).T).min())


@st.composite
def star_ring(draw: st.DrawFn, centre: np.ndarray, r_min: float, r_max: float) -> np.ndarray:
    """A counter-clockwise polygon star-shaped from ``centre``: increasing angles, gaps < pi."""
    n = draw(st.integers(6, 20))
    jitter = np.array(draw(st.lists(st.floats(0.0, 0.8), min_size=n, max_size=n)))
    radii = np.array(draw(st.lists(st.floats(r_min, r_max), min_size=n, max_size=n)))
    angles = 2 * np.pi * (np.arange(n) + jitter) / n + draw(st.floats(0.0, 2 * np.pi))
    return quantise(centre + radii[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1))


class Domain:
    """Closed loops (outer boundary, holes, islands) and free points, ready for the kernel.

    Loop k is curve k; its segments join consecutive points. The outer boundary and islands run
    counter-clockwise and holes clockwise, so the signed loop areas sum to the fluid area.
    """

    def __init__(self, loops: list[np.ndarray], free_points: np.ndarray | None = None) -> None:
        self.loops = loops
        self.boundary = np.concatenate(loops)
        self.points = self.boundary if free_points is None else np.concatenate(
            [self.boundary, free_points])
        first = np.cumsum([0] + [len(loop) for loop in loops])
        self.segments = np.concatenate([
            first[k] + np.stack([np.arange(len(loop)), (np.arange(len(loop)) + 1) % len(loop)], 1)
            for k, loop in enumerate(loops)])
        self.curve_ids = np.concatenate([np.full(len(loop), k) for k, loop in enumerate(loops)])

    def build(self) -> tuple[Triangulation, np.ndarray]:
        """The classified constrained Delaunay triangulation and the vertex ids of the points."""
        tr = Triangulation()
        ids = tr.insert_points(self.points)
        tr.insert_segments(ids[self.segments], self.curve_ids)
        tr.classify([True] * len(self.loops))
        return tr, ids


@st.composite
def domains(draw: st.DrawFn, free_points: bool = True) -> Domain:
    """A star-shaped outer boundary, 0-3 disjoint star-shaped holes, maybe an island in one.

    Free points, scattered over and around the domain, make segment recovery non-trivial.
    """
    origin = np.array(draw(st.sampled_from([(0.0, 0.0), (3.0, -2.0), (1000.0, 250.0)])))
    outer = draw(star_ring(origin, 0.5, 1.0))
    safe = inradius(origin, outer)      # the disc of this radius around origin is fluid
    loops = [outer]
    phase = draw(st.floats(0.0, 2 * np.pi))
    holes = []
    for k in range(draw(st.integers(0, 3))):
        # centres at 0.5 safe, 120 degrees apart: holes within 0.3 safe of them are disjoint
        angle = phase + 2 * np.pi * k / 3
        centre = quantise(origin + 0.5 * safe * np.array([np.cos(angle), np.sin(angle)]))
        hole = draw(star_ring(centre, 0.15 * safe, 0.3 * safe))
        holes.append((centre, hole))
        loops.append(hole[::-1])
    if holes and draw(st.booleans()):
        centre, hole = holes[0]
        inner = inradius(centre, hole)
        loops.append(draw(star_ring(centre, 0.3 * inner, 0.6 * inner)))
    if not free_points:
        return Domain(loops)
    rng = np.random.default_rng(draw(seeds))
    scattered = origin + rng.uniform(-1.1, 1.1, (draw(st.integers(0, 80)), 2))
    domain = Domain(loops, scattered)
    # a free point exactly on a segment would make it 'touch'; random doubles essentially never do
    assume(not locate_in_domain(domain, domain.points, None, scattered)[1].any())
    return domain


def even_odd(exact: ExactPoints, segments: np.ndarray, px: np.ndarray, py: np.ndarray,
             scale: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Crossing parity of the integer points (px, py) and whether they lie on a segment.

    ``segments`` are vertex id pairs into ``exact``, whose coordinates are multiplied by
    ``scale`` first (3 lets centroids, sums of three vertices, be tested exactly).
    """
    parity = np.zeros(len(px), dtype=bool)
    on_segment = np.zeros(len(px), dtype=bool)
    for a, b in np.asarray(segments).tolist():
        ax, ay = exact.x[a] * scale, exact.y[a] * scale
        bx, by = exact.x[b] * scale, exact.y[b] * scale
        cross = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
        within = ((px - ax) * (px - bx) <= 0) & ((py - ay) * (py - by) <= 0)
        on_segment |= (cross == 0) & within
        # a ray to +x crosses the edge when the point is left of it, oriented upwards
        straddles = (ay > py) != (by > py)
        parity ^= straddles & np.where(by > ay, cross > 0, cross < 0)
    return parity, on_segment


def locate_in_domain(domain: Domain, vertices: np.ndarray, ids: np.ndarray | None,
                     probes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(in the fluid, on a boundary segment) for each probe, exactly.

    ``vertices[ids]`` are the domain's points: ``ids`` are the kernel's vertex ids, or None when
    ``vertices`` is ``domain.points`` itself.
    """
    exact = ExactPoints(np.concatenate([vertices, probes]))
    k = len(vertices)
    segments = domain.segments if ids is None else ids[domain.segments]
    return even_odd(exact, segments, exact.x[k:], exact.y[k:])


def twice_fluid_area(domain: Domain, exact: ExactPoints, ids: np.ndarray) -> int:
    total, start = 0, 0
    for loop in domain.loops:
        v = ids[start:start + len(loop)]
        total += twice_polygon_area(list(zip(exact.x[v].tolist(), exact.y[v].tolist())))
        start += len(loop)
    return total


def assert_constrained_delaunay_domain(tr: Triangulation, domain: Domain,
                                       ids: np.ndarray) -> None:
    """Structure, recovered segments, classification, orientation, area and the CDT property."""
    assert tr.check()
    vertices = tr.points()
    exact = ExactPoints(vertices)
    slots = tr.triangle_ids(include_outside=True)
    everything = tr.triangles(include_outside=True)
    outside = (tr.flags(slots) & OUTSIDE_FLAG) != 0
    fluid = tr.triangles()
    np.testing.assert_array_equal(fluid, everything[~outside])
    np.testing.assert_array_equal(tr.triangle_ids(), slots[~outside])
    assert len(fluid) > 0

    # every boundary segment is a constrained edge with its curve id, and nothing else is
    constrained = tr.constrained_edges()
    want = {(min(a, b), max(a, b), c)
            for (a, b), c in zip(ids[domain.segments].tolist(), domain.curve_ids.tolist())}
    assert sorted(map(tuple, constrained.tolist())) == sorted(want)
    mesh_edges = set(Edges(everything, len(vertices)).undirected_keys().tolist())
    assert edge_keys(ids[domain.segments], len(vertices)) <= mesh_edges

    assert_ccw(exact, everything)

    # a triangle is flagged fluid exactly when its centroid is inside the loops (odd parity)
    cx = exact.x[everything].sum(axis=1)
    cy = exact.y[everything].sum(axis=1)
    parity, _ = even_odd(exact, ids[domain.segments], cx, cy, scale=3)
    wrong = np.flatnonzero(parity == outside)
    assert wrong.size == 0, f"{wrong.size} triangles misclassified, e.g. {everything[wrong[0]]}"

    twice_area = exact.orient(fluid[:, 0], fluid[:, 1], fluid[:, 2]).sum()
    assert twice_area == twice_fluid_area(domain, exact, ids)

    assert_locally_delaunay(exact, everything, constrained)


@KERNEL_SETTINGS
@given(domain=domains())
def test_polygon_with_holes_is_a_constrained_delaunay_triangulation(domain: Domain) -> None:
    tr, ids = domain.build()
    assert_constrained_delaunay_domain(tr, domain, ids)
    np.testing.assert_array_equal(tr.points()[ids], domain.points)


def square_with_hole() -> tuple[Triangulation, np.ndarray, Domain]:
    domain = Domain([as_points([(0, 0), (4, 0), (4, 4), (0, 4)]),
                     as_points([(1, 1), (1, 3), (3, 3), (3, 1)])])
    return (*domain.build(), domain)


def test_square_with_square_hole() -> None:
    tr, ids, domain = square_with_hole()
    assert_constrained_delaunay_domain(tr, domain, ids)
    assert len(tr.triangles()) == 8
    assert len(tr.triangles(include_outside=True)) == 10


# ============================================================================ segment errors


def test_crossing_segment_is_reported() -> None:
    tr = Triangulation()
    ids = tr.insert_points([(0, 0), (2, 0), (2, 2), (0, 2)])
    tr.insert_segments([(ids[0], ids[2])], [7])
    with pytest.raises(TriangulationError) as info:
        tr.insert_segments([(ids[0], ids[1]), (ids[1], ids[3])], [3, 4])
    assert info.value.reason == "crosses"
    assert info.value.segment == 1
    assert info.value.other == 7
    assert "crosses" in str(info.value)


def test_segment_through_a_vertex_is_reported() -> None:
    tr = Triangulation()
    ids = tr.insert_points([(0, 0), (1, 0), (2, 0), (1, 1)])
    with pytest.raises(TriangulationError) as info:
        tr.insert_segments([(ids[0], ids[2])], [0])
    assert info.value.reason == "touches"
    assert info.value.segment == 0
    assert info.value.other == ids[1]


def test_segment_crossing_several_edges_is_recovered() -> None:
    """Segment 0-1 along y = 0 crosses the zig-zag of Delaunay edges between the others.

    Bug: after entering triangle t = (y, d, c) at index j, the walk must leave through edge
    (y, d) = prv(j) when y is right of a->b (oy < 0) and through (c, y) = nxt(j) otherwise;
    _cdt_cy.pyx has the two swapped, records wrong crossing pairs and ends SEGMENT_STUCK.
    """
    tr = Triangulation()
    ids = tr.insert_points([(0, 0), (4, 0), (1, 1), (2, -1), (3, 1)])
    tr.insert_segments([(ids[0], ids[1])], [2])
    assert tr.constrained_edges().tolist() == [[0, 1, 2]]
    assert tr.check()
    assert_locally_delaunay(ExactPoints(tr.points()), tr.triangles(), tr.constrained_edges())


def test_segment_along_collinear_hull_vertices_touches() -> None:
    """Segment 0-2 runs along the hull through vertex 1.

    Bug: the scan of a's fan for the triangle the segment leaves through tests only c (the
    vertex after a) for lying on the segment and skips ghost triangles; vertex 1 is c only in
    a ghost, d in the finite triangle, so it is never seen and the scan ends SEGMENT_STUCK.
    """
    tr = Triangulation()
    ids = tr.insert_points([(20, -15), (19, -15), (18, -15), (18, 39)])
    with pytest.raises(TriangulationError) as info:
        tr.insert_segments([(ids[0], ids[2])], [0])
    assert info.value.reason == "touches"
    assert info.value.other == ids[1]


def orient_signs(points: np.ndarray, a: int, b: int, others: Sequence[int]) -> np.ndarray:
    """Exact orientation signs of each of ``others`` against the line a -> b."""
    exact = ExactPoints(points)
    k = np.asarray(others, dtype=np.int64)
    return np.sign(exact.orient(np.full(len(k), a), np.full(len(k), b), k)).astype(int)


def vertices_inside_segment(points: np.ndarray, a: int, b: int) -> list[int]:
    """Indices of the points lying on the open segment ab, exactly."""
    exact = ExactPoints(points)
    px, py = exact.x, exact.y
    collinear = orient_signs(points, a, b, range(len(points))) == 0
    within = ((px - px[a]) * (px - px[b]) <= 0) & ((py - py[a]) * (py - py[b]) <= 0)
    endpoint = ((px == px[a]) & (py == py[a])) | ((px == px[b]) & (py == py[b]))
    return np.flatnonzero(collinear & within & ~endpoint).tolist()


@st.composite
def crossing_pair(draw: st.DrawFn) -> np.ndarray:
    """Integer points 0..3 with segments 0-1 and 2-3 crossing at an inner point; then strays."""
    rng = np.random.default_rng(draw(seeds))
    b = np.array(draw(st.tuples(st.integers(4, 40), st.integers(-40, 40))))
    crossing = draw(st.floats(0.2, 0.8)) * b
    normal = np.array([-b[1], b[0]]) / np.hypot(*b)
    c = np.round(crossing + draw(st.floats(2.0, 20.0)) * normal + rng.normal(0, 0.5, 2))
    d = np.round(crossing - draw(st.floats(2.0, 20.0)) * normal + rng.normal(0, 0.5, 2))
    strays = rng.integers(-50, 50, (draw(st.integers(0, 60)), 2))
    return as_points(np.concatenate([[(0, 0), b, c, d], strays]))


@KERNEL_SETTINGS
@given(pts=crossing_pair())
def test_crossing_segments_raise_crosses(pts: np.ndarray) -> None:
    assume((orient_signs(pts, 0, 1, [2, 3]) == [1, -1]).all() or
           (orient_signs(pts, 0, 1, [2, 3]) == [-1, 1]).all())
    assume(orient_signs(pts, 2, 3, [0, 1]).prod() == -1)
    assume(not vertices_inside_segment(pts, 0, 1) and not vertices_inside_segment(pts, 2, 3))
    tr = Triangulation()
    ids = tr.insert_points(pts)
    assume(len(set(ids[:4].tolist())) == 4)
    tr.insert_segments([ids[[0, 1]]], [5])
    with pytest.raises(TriangulationError) as info:
        tr.insert_segments([ids[[2, 3]]], [6])
    assert info.value.reason == "crosses"
    assert info.value.other == 5
    assert tr.check()


@KERNEL_SETTINGS
@given(seed=seeds, step=st.tuples(st.integers(-6, 6), st.integers(-6, 6)),
       k=st.integers(2, 6))
def test_segment_through_a_vertex_raises_touches(seed: int, step: tuple[int, int], k: int) -> None:
    assume(step != (0, 0))
    rng = np.random.default_rng(seed)
    line = rng.integers(-30, 30, 2) + np.outer(np.arange(k + 1), step)  # k - 1 inner points
    strays = rng.integers(-40, 40, (rng.integers(1, 40), 2))
    pts = as_points(np.concatenate([line, strays]))
    assume(not exactly_collinear(pts))
    tr = Triangulation()
    ids = tr.insert_points(pts)
    with pytest.raises(TriangulationError) as info:
        tr.insert_segments([(ids[0], ids[k])], [0])
    assert info.value.reason == "touches"
    # strays may lie on the segment too: any vertex strictly inside it is a correct answer
    assert info.value.other in set(ids[vertices_inside_segment(pts, 0, k)].tolist())
    assert tr.check()


# ============================================================================ after classify


@st.composite
def domain_and_probes(draw: st.DrawFn) -> tuple[Domain, np.ndarray]:
    """A domain and random points over its bounding box and a little beyond."""
    domain = draw(domains())
    lo, hi = domain.boundary.min(axis=0), domain.boundary.max(axis=0)
    rng = np.random.default_rng(draw(seeds))
    return domain, lo + (hi - lo) * rng.uniform(-0.05, 1.05, (draw(st.integers(1, 120)), 2))


def used_vertices(tr: Triangulation, include_outside: bool = False) -> set[int]:
    return set(np.unique(tr.triangles(include_outside)).tolist())


def insert_probes(tr: Triangulation, probes: np.ndarray) -> list[int]:
    """Insert the probes one by one; the vertex ids of those that were inserted."""
    results = [tr.insert_point(x, y) for x, y in probes.tolist()]
    return [v for v in results if v >= 0]


@KERNEL_SETTINGS
@given(case=domain_and_probes())
def test_insert_point_after_classify(case: tuple[Domain, np.ndarray]) -> None:
    domain, probes = case
    tr, ids = domain.build()
    before = tr.n_vertices
    fluid, on_boundary = locate_in_domain(domain, tr.points(), ids, probes)
    assume(not on_boundary.any())
    inserted = []
    for (x, y), in_fluid in zip(probes.tolist(), fluid.tolist()):
        v = tr.insert_point(x, y)
        if in_fluid:
            assert v >= 0 or v == INSERTED_DUPLICATE, f"({x!r}, {y!r}) in the fluid gave {v}"
            if v >= 0:
                inserted.append(v)
                assert tuple(tr.points()[v]) == (x, y)
        else:
            assert v == OUTSIDE, f"({x!r}, {y!r}) outside the fluid gave {v}"
    assert tr.n_vertices == before + len(inserted)
    assert set(inserted) <= used_vertices(tr)
    assert_constrained_delaunay_domain(tr, domain, ids)


@KERNEL_SETTINGS
@given(domain=domains(free_points=False), pick=st.integers(0, 10 ** 6))
def test_point_on_a_boundary_segment_never_becomes_a_node(domain: Domain, pick: int) -> None:
    tr, ids = domain.build()
    before = tr.n_vertices
    a, b = domain.segments[pick % len(domain.segments)]
    middle = (domain.points[a] + domain.points[b]) / 2  # exact: coordinates on a 2**-24 grid
    assert locate_in_domain(domain, domain.points, None, middle[None, :])[1].all()
    assert tr.insert_point(*middle) in (ON_CONSTRAINT, OUTSIDE)
    assert tr.n_vertices == before
    assert_constrained_delaunay_domain(tr, domain, ids)


def test_point_on_the_outer_boundary_is_on_constraint() -> None:
    tr, _, _ = square_with_hole()
    assert tr.insert_point(2.0, 0.0) == ON_CONSTRAINT
    assert tr.insert_point(0.0, 3.5) == ON_CONSTRAINT


def test_point_on_a_hole_boundary_is_on_constraint() -> None:
    """(3, 2) is the midpoint of the hole's edge (3, 1)-(3, 3).

    Bug: insert() tests T_OUTSIDE of the located triangle before testing whether the point lies
    on one of its constrained edges; the walk from inside the fluid reaches this point through
    the hole, stops in the hole's triangle, and returns INSERT_OUTSIDE (-2).
    """
    tr, _, _ = square_with_hole()
    assert tr.insert_point(3.0, 2.0) == ON_CONSTRAINT


def test_duplicate_and_outside_points() -> None:
    tr, _, _ = square_with_hole()
    assert tr.insert_point(1.0, 1.0) == INSERTED_DUPLICATE
    assert tr.insert_point(2.0, 2.0) == OUTSIDE        # in the hole
    assert tr.insert_point(9.0, 9.0) == OUTSIDE        # beyond the convex hull
    v = tr.insert_point(0.5, 2.0)
    assert v >= 0
    assert tr.insert_point(0.5, 2.0) == INSERTED_DUPLICATE


@KERNEL_SETTINGS
@given(case=domain_and_probes(), seed=seeds)
def test_remove_inserted_points(case: tuple[Domain, np.ndarray], seed: int) -> None:
    domain, probes = case
    tr, ids = domain.build()
    inserted = insert_probes(tr, probes)
    assume(inserted)
    rng = np.random.default_rng(seed)
    removed = rng.permutation(inserted)[: rng.integers(1, len(inserted) + 1)].tolist()
    for v in removed:
        assert tr.remove_point(v), f"vertex {v} could not be removed"
        assert v not in used_vertices(tr, include_outside=True)
        assert not tr.remove_point(v)          # already gone
    assert set(inserted) - set(removed) <= used_vertices(tr)
    assert_constrained_delaunay_domain(tr, domain, ids)


@KERNEL_SETTINGS
@given(case=domain_and_probes(), seed=seeds)
def test_compacted_drops_exactly_the_unused_vertex_ids(case: tuple[Domain, np.ndarray],
                                                       seed: int) -> None:
    """compacted() against the NumPy form it replaced: after some removals, the vertices no
    fluid triangle uses are dropped (the first n_keep always kept, with their ids), the rest
    keep their order, and every triangle keeps its corners' coordinates."""
    domain, probes = case
    tr, ids = domain.build()
    inserted = insert_probes(tr, probes)
    rng = np.random.default_rng(seed)
    for v in rng.permutation(inserted)[: rng.integers(0, len(inserted) + 1)].tolist():
        tr.remove_point(v)
    slots = tr.triangle_ids()
    n_keep = int(rng.integers(0, len(ids) + 1))
    points, triangles = tr.compacted(slots, n_keep)
    used = np.zeros(len(tr.points()), dtype=bool)
    used[:n_keep] = True
    used[tr.slot_vertices(slots).ravel()] = True
    new_id = np.cumsum(used) - 1
    np.testing.assert_array_equal(points, tr.points()[used])
    np.testing.assert_array_equal(triangles, new_id[tr.slot_vertices(slots)])
    np.testing.assert_array_equal(points[triangles], tr.points()[tr.slot_vertices(slots)])


def test_compacted_refuses_a_slot_that_is_not_a_live_finite_triangle() -> None:
    tr, _ = triangulate(as_points([(0, 0), (1, 0), (0, 1), (1, 1)]))
    every = tr.triangle_ids(include_outside=True)
    ghosts = sorted(set(range(int(every.max()) + 8)) - set(every.tolist()))
    with pytest.raises((ValueError, IndexError)):
        tr.compacted(np.array(ghosts[:1]), 0)


def test_removal_restores_delaunay() -> None:
    """Removing interior vertex 4 (2, 6) must leave the Delaunay triangulation of the rest.

    Bug: remove_vertex reduces the degree to three by flips and then legalises only the three
    edges of the merged triangle; the diagonals created by the earlier flips are never checked,
    here leaving (7, 3) inside the circle of (6, 1), (0, 2), (3, 0).
    """
    tr, ids = triangulate(as_points([(0, 2), (3, 0), (2, 8), (6, 1), (2, 6), (7, 3)]))
    assert tr.remove_point(int(ids[4]))
    assert tr.check()
    assert int(ids[4]) not in used_vertices(tr)
    assert_locally_delaunay(ExactPoints(tr.points()), tr.triangles())


def test_vertex_on_a_diagonal_of_its_four_neighbours_is_removed() -> None:
    """Found by the CDT fuzzer: a vertex whose four neighbours form a quad with the vertex on
    one of its diagonals (every interior node of a grid) has no proper flip to degree 3, so its
    removal was refused, after flips that left the rest non-Delaunay (24 % of random interior
    grid vertices). The flip that leaves its triangle flat takes it to degree 3 instead."""
    tr, ids = triangulate(as_points([(-1, 0), (0, -1), (1, 0), (0, 1), (0, 0)]))
    assert tr.remove_point(int(ids[4]))
    assert tr.check()
    assert len(tr.triangles()) == 2
    assert_locally_delaunay(ExactPoints(tr.points()), tr.triangles())


@KERNEL_SETTINGS
@given(side=st.integers(3, 9), seed=seeds)
def test_interior_grid_vertices_are_removed_to_a_delaunay_triangulation(side: int,
                                                                        seed: int) -> None:
    grid = as_points([(x, y) for x in range(side) for y in range(side)])
    tr, ids = triangulate(grid)
    rng = np.random.default_rng(seed)
    interior = [int(ids[k]) for k, (x, y) in enumerate(grid.tolist())
                if 0 < x < side - 1 and 0 < y < side - 1]
    for v in rng.permutation(interior)[: rng.integers(1, len(interior) + 1)].tolist():
        if (tr.vertex_neighbours(v) < 0).any():
            continue            # on the hull once its neighbours are gone
        assert tr.remove_point(v), f"interior vertex {v} refused"
        assert tr.check()
        assert_locally_delaunay(ExactPoints(tr.points()), tr.triangles())


def _corner_angles(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(n, 3) angles in degrees of the cells at their corners (plain NumPy)."""
    p = points[cells]
    out = []
    for k in range(3):
        u, w = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
        cos = (u * w).sum(1) / np.sqrt((u * u).sum(1) * (w * w).sum(1))
        out.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.column_stack(out)


def _reference_star_excess(tr: Triangulation, v: int, vertices: list[int],
                           limit: float) -> tuple[float, float, float]:
    """What ``star_excess`` must return, from the triangle list (slow, plain NumPy)."""
    points, cells = tr.points(), tr.triangles(include_outside=True)

    def fan(u: int) -> np.ndarray:
        ring = tr.vertex_neighbours(u)
        if len(ring) < 3 or (ring < 0).any():
            return np.empty((0, 3), dtype=np.int64)   # on the hull: no closed fan
        return cells[(cells == u).any(axis=1)]

    region = [f for f in map(fan, vertices) if len(f)]
    star = fan(v)
    if not region or not len(star):
        return math.inf, math.inf, 0.0
    unique = np.unique(np.sort(np.concatenate(region), axis=1), axis=0)
    largest = _corner_angles(points, unique).max(axis=1)
    excess = np.maximum(largest - limit, 0.0)
    return (float(largest.max()), float((excess ** 2).sum()),
            float(_corner_angles(points, star).min()))


@KERNEL_SETTINGS
@given(seed=seeds, limit=st.floats(60.0, 150.0))
def test_star_excess_matches_the_cells_around_the_vertices(seed: int, limit: float) -> None:
    """The relief's judge of a node move (``frontal._relief``) is computed in the kernel: the
    cells around a vertex set, each once, hull vertices contributing none."""
    rng = np.random.default_rng(seed)
    tr, ids = triangulate(rng.random((40, 2)))
    for v in rng.choice(ids, 8).tolist():
        region = [v, *tr.vertex_neighbours(v).tolist()]
        region = [u for u in region if u >= 0]
        got = tr.star_excess(v, region, limit)
        want = _reference_star_excess(tr, v, region, limit)
        if math.isinf(want[0]):
            assert got == (math.inf, math.inf, 0.0)
        else:
            assert got == pytest.approx(want, rel=1e-9, abs=1e-9)


def _total_excess(tr: Triangulation, limit: float) -> float:
    largest = _corner_angles(tr.points(), tr.triangles()).max(axis=1)
    return float((np.maximum(largest - limit, 0.0) ** 2).sum())


def test_the_corner_of_a_flat_cell_is_removed_where_that_helps() -> None:
    # A node 0.02 above the middle of a hull edge: the cell on that edge has 178.9 degrees.
    tr, ids = triangulate(as_points([(0, 0), (4, 0), (4, 4), (0, 4), (2, 2), (2, 0.02)]))
    before = _total_excess(tr, 130.0)
    assert before > 0
    assert tr.remove_flat_corners(130.0, 4) == 1
    assert tr.check() and 5 not in used_vertices(tr)
    assert _total_excess(tr, 130.0) < before
    assert_locally_delaunay(ExactPoints(tr.points()), tr.triangles())
    assert {0, 1, 2, 3} <= used_vertices(tr)  # ids below first_free stay


def test_flat_corners_below_first_free_stay() -> None:
    tr, ids = triangulate(as_points([(0, 0), (4, 0), (4, 4), (0, 4), (2, 2), (2, 0.02)]))
    before = rotated_to_smallest(tr.triangles())
    assert tr.remove_flat_corners(130.0, 6) == 0   # the flat cell's corners are all kept
    assert rotated_to_smallest(tr.triangles()) == before
    with pytest.raises(ValueError, match="limit"):
        tr.remove_flat_corners(60.0, 0)


@KERNEL_SETTINGS
@given(seed=seeds, limit=st.floats(100.0, 170.0))
def test_removing_flat_corners_lowers_the_excess_and_keeps_a_delaunay_triangulation(
        seed: int, limit: float) -> None:
    rng = np.random.default_rng(seed)
    points = np.concatenate([[[0, 0], [1, 0], [1, 1], [0, 1]], rng.random((30, 2))])
    tr, ids = triangulate(points)
    before = _total_excess(tr, limit)
    removed = tr.remove_flat_corners(limit, 4)
    assert tr.check()
    assert_locally_delaunay(ExactPoints(tr.points()), tr.triangles())
    # a removal that did not help was undone with the vertex's own id
    used = used_vertices(tr)
    assert len(used) == len(points) - removed and max(used) < len(points)
    if removed:
        assert _total_excess(tr, limit) < before
    else:
        assert _total_excess(tr, limit) == pytest.approx(before)


@KERNEL_SETTINGS
@given(seed=seeds, limit=st.floats(100.0, 170.0))
def test_guarded_flat_corner_removal_never_makes_the_worst_cell_worse(seed: int,
                                                                     limit: float) -> None:
    # Each kept removal leaves no cell around the node's neighbours with a larger angle than
    # they had, and no other cell changes: the largest angle of the whole triangulation
    # cannot grow, and the excess over the limit still drops with every removal.
    rng = np.random.default_rng(seed)
    points = np.concatenate([[[0, 0], [1, 0], [1, 1], [0, 1]], rng.random((30, 2))])
    tr, ids = triangulate(points)
    worst = _corner_angles(tr.points(), tr.triangles()).max()
    before = _total_excess(tr, limit)
    removed = tr.remove_flat_corners(limit, 4, True)
    assert tr.check()
    assert_locally_delaunay(ExactPoints(tr.points()), tr.triangles())
    assert _corner_angles(tr.points(), tr.triangles()).max() <= worst + 1e-9
    if removed:
        assert _total_excess(tr, limit) < before


def test_segments_to_vertices_outside_the_triangulation_are_refused() -> None:
    """Found by the CDT fuzzer: a segment to a removed vertex (or to a duplicate point's slot)
    crashed the kernel (its incident triangle is -1)."""
    tr, ids = triangulate(as_points([(0, 0), (4, 0), (4, 4), (0, 4), (2, 2), (4, 4)]))
    assert tr.remove_point(int(ids[4]))
    with pytest.raises(ValueError, match="not in the triangulation"):
        tr.insert_segments([[0, int(ids[4])]], [0])
    with pytest.raises(ValueError, match="not in the triangulation"):
        tr.insert_segments([[0, 5]], [0])        # slot 5 holds the copy of (4, 4)
    assert tr.check()


def test_boundary_vertices_are_not_removed() -> None:
    tr, ids, _ = square_with_hole()
    before = tr.triangles(include_outside=True)
    for v in ids.tolist():
        assert not tr.remove_point(v)
    np.testing.assert_array_equal(tr.triangles(include_outside=True), before)
    assert not tr.remove_point(-1)
    assert not tr.remove_point(tr.n_vertices)


def rotated_to_smallest(triangles: np.ndarray) -> list[tuple[int, int, int]]:
    """Each triangle's vertex cycle rotated to start at its smallest id (orientation kept)."""
    out = []
    for tri in np.asarray(triangles).tolist():
        k = tri.index(min(tri))
        out.append(tuple(tri[k:] + tri[:k]))
    return out


def strictly_inside_any(exact: ExactPoints, triangles: np.ndarray,
                        probes: np.ndarray) -> np.ndarray:
    """For each probe vertex index, whether it is strictly inside one of the CCW triangles."""
    inside = np.zeros(len(probes), dtype=bool)
    for a, b, c in np.asarray(triangles).tolist():
        fa, fb, fc = (np.full(len(probes), v) for v in (a, b, c))
        inside |= ((exact.orient(fa, fb, probes) > 0) & (exact.orient(fb, fc, probes) > 0)
                   & (exact.orient(fc, fa, probes) > 0))
    return inside


@KERNEL_SETTINGS
@given(case=domain_and_probes(), seed=seeds)
def test_protected_triangles_survive_insertions_and_removals(case: tuple[Domain, np.ndarray],
                                                             seed: int) -> None:
    domain, probes = case
    tr, _ = domain.build()
    rng = np.random.default_rng(seed)
    slots = tr.triangle_ids()
    chosen = slots[rng.random(len(slots)) < 0.4]
    tr.protect(chosen)
    assert (tr.flags(chosen) & PROTECTED_FLAG).all()
    protected = tr.triangles()[np.isin(slots, chosen)]
    kept = set(rotated_to_smallest(protected))

    exact = ExactPoints(np.concatenate([tr.points(), probes]))
    blocked = strictly_inside_any(exact, protected, np.arange(len(probes)) + tr.n_vertices)
    inserted = []
    for (x, y), in_protected in zip(probes.tolist(), blocked.tolist()):
        v = tr.insert_point(x, y)
        if in_protected:
            assert v == BLOCKED
        elif v >= 0:
            inserted.append(v)
    for v in inserted:
        tr.remove_point(v)      # refused when its fan touches a protected triangle

    assert tr.check()
    now = dict(zip(rotated_to_smallest(tr.triangles()), tr.triangle_ids().tolist()))
    assert kept <= now.keys()
    assert (tr.flags([now[t] for t in kept]) & PROTECTED_FLAG).all()


def test_protected_fan_blocks_removal() -> None:
    tr, _, _ = square_with_hole()
    v = tr.insert_point(0.5, 2.0)
    assert v >= 0
    slots = tr.triangle_ids()
    fan = slots[(tr.triangles() == v).any(axis=1)]
    tr.protect(fan[:1])
    before = tr.triangles(include_outside=True)
    assert not tr.remove_point(v)
    np.testing.assert_array_equal(tr.triangles(include_outside=True), before)
    assert tr.check()


def _brute_reach(domain: Domain, a: np.ndarray, b: np.ndarray, direction: np.ndarray,
                 longest: float) -> float:
    """Distance from the midpoint of a-b along ``direction`` to the nearest segment of the
    domain it meets, other than a-b itself, capped at ``longest``."""
    origin = 0.5 * (a + b)
    p, q = domain.points[domain.segments[:, 0]], domain.points[domain.segments[:, 1]]
    e = q - p
    den = direction[0] * e[:, 1] - direction[1] * e[:, 0]
    w = p - origin
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / den
        u = (w[:, 0] * direction[1] - w[:, 1] * direction[0]) / den
    hit = (den != 0) & (u >= -1e-9) & (u <= 1 + 1e-9) & (s > 1e-9)
    return float(min(longest, s[hit].min(initial=np.inf)))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(domain=domains(), data=st.data())
def test_ray_reach_stops_at_the_first_boundary_segment(domain: Domain, data) -> None:
    """A look straight off a boundary face into the fluid, walked triangle by triangle, sees the
    first boundary segment the ray meets (another loop across a gap, the far side of a pocket),
    or nothing within the maximum: the same distance as intersecting the ray with every
    segment."""
    tr, ids = domain.build()
    picks = data.draw(st.lists(st.integers(0, len(domain.segments) - 1), min_size=1,
                               max_size=8))
    faces, directions, longest, expected = [], [], [], []
    for k in picks:
        a, b = domain.points[domain.segments[k]]
        d = b - a
        normal = np.array([-d[1], d[0]]) / np.hypot(*d)
        # Outer boundaries and islands run counter-clockwise, holes clockwise: the fluid is
        # on the left of every segment.
        turn = data.draw(st.floats(-1.2, 1.2))
        direction = np.array([normal[0] * math.cos(turn) - normal[1] * math.sin(turn),
                              normal[0] * math.sin(turn) + normal[1] * math.cos(turn)])
        cap = data.draw(st.floats(0.01, 10.0)) * float(np.hypot(*d))
        faces.append(ids[domain.segments[k]])
        directions.append(direction)
        longest.append(cap)
        expected.append(_brute_reach(domain, a, b, direction, cap))
    reach = tr.ray_reach(np.array(faces), np.array(directions), np.array(longest))
    np.testing.assert_allclose(reach, expected, rtol=1e-7, atol=1e-9)


def test_ray_reach_through_vertices_ends_and_never_overstates() -> None:
    """A ray along a column of free vertices passes exactly through them: the walk still ends
    (every step goes further along the ray) and never reaches past the wall it faces (it may
    stop at such a vertex: the reach is then understated, which only lowers a face's node);
    a ray clear of vertices reaches the wall, and a vertex of a hole on the ray stops it
    there."""
    column = [(0.5, y) for y in np.linspace(0.2, 1.8, 9)]
    domain = Domain([as_points([(0, 0), (1, 0), (2, 0), (2, 2), (1, 2), (0, 2)])],
                    as_points(column + [(0.4, 1.1), (1.6, 1.1)]))
    tr, ids = domain.build()
    reach = tr.ray_reach(np.array([ids[[0, 1]], ids[[1, 2]]]), np.array([[0.0, 1.0]] * 2),
                         np.array([10.0, 10.0]))
    assert 0.0 < reach[0] <= 2.0 + 1e-12 and 0.0 < reach[1] <= 2.0 + 1e-12
    assert reach[1] == pytest.approx(2.0)  # the column is not on this face's normal
    diamond = as_points([(1.0, 1.0), (0.8, 1.2), (1.0, 1.4), (1.2, 1.2)])  # a hole, clockwise
    holed = Domain([as_points([(0, 0), (2, 0), (2, 2), (0, 2)]), diamond])
    tr, ids = holed.build()
    assert tr.ray_reach(np.array([ids[[0, 1]]]), np.array([[0.0, 1.0]]),
                        np.array([10.0]))[0] == pytest.approx(1.0)
