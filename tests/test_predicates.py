"""Signs of the adaptive exact predicates against exact rational arithmetic.

Every double is a rational number, so :class:`fractions.Fraction` evaluates the orientation and
in-circle determinants of the *given* doubles without any rounding; the predicates must return
exactly that sign. Both entry points are checked: the adaptive one (fast filter, exact fallback)
and the always-exact one, which would otherwise only run on the few inputs that defeat the filter.

The expansion arithmetic is exact as long as no intermediate product overflows or underflows, the
same domain as Shewchuk's predicates: coordinate differences between about 2**-510 and 2**504
for ``orient2d`` (products of two differences) and between about 2**-250 and 2**250 for
``incircle`` (products of four). The magnitude tests below stay inside it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from fractions import Fraction

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mesher_core.kernel._predicates_cy import (
    incircle_exact_py,
    incircle_py,
    orient2d_exact_py,
    orient2d_py,
)

Point = tuple[float, float]

ULP_HALF = 2.0 ** -53      # the spacing of doubles in [0.5, 1)

ORIENT_PREDICATES = pytest.mark.parametrize(
    "orient", [orient2d_py, orient2d_exact_py], ids=["adaptive", "exact"])
INCIRCLE_PREDICATES = pytest.mark.parametrize(
    "incircle", [incircle_py, incircle_exact_py], ids=["adaptive", "exact"])


def sign(value: float | Fraction) -> int:
    return (value > 0) - (value < 0)


def orient_rational(a: Point, b: Point, c: Point) -> int:
    """Exact sign of twice the signed area of (a, b, c)."""
    ax, ay, bx, by, cx, cy = map(Fraction, (*a, *b, *c))
    return sign((ax - cx) * (by - cy) - (ay - cy) * (bx - cx))


def incircle_rational(a: Point, b: Point, c: Point, d: Point) -> int:
    """Exact sign of the in-circle determinant (> 0: d inside the circle of CCW a, b, c)."""
    ax, ay, bx, by, cx, cy, dx, dy = map(Fraction, (*a, *b, *c, *d))
    adx, ady, bdx, bdy, cdx, cdy = ax - dx, ay - dy, bx - dx, by - dy, cx - dx, cy - dy
    return sign((adx * adx + ady * ady) * (bdx * cdy - cdx * bdy)
                + (bdx * bdx + bdy * bdy) * (cdx * ady - adx * cdy)
                + (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady))


def orient2d_naive(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
    """The textbook double-precision formula, as the kernel's fast path writes it."""
    return (ax - cx) * (by - cy) - (ay - cy) * (bx - cx)


def incircle_naive(ax: float, ay: float, bx: float, by: float, cx: float, cy: float,
                   dx: float, dy: float) -> float:
    adx, ady, bdx, bdy, cdx, cdy = ax - dx, ay - dy, bx - dx, by - dy, cx - dx, cy - dy
    return ((adx * adx + ady * ady) * (bdx * cdy - cdx * bdy)
            + (bdx * bdx + bdy * bdy) * (cdx * ady - adx * cdy)
            + (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady))


def sign_mismatches(predicate: Callable[..., float], reference: Callable[..., int],
                    cases: Iterable[Sequence[Point]]) -> list[tuple[Sequence[Point], int, int]]:
    """Cases where ``predicate``'s sign differs from ``reference``'s, with both signs."""
    wrong = []
    for points in cases:
        got = sign(predicate(*itertools.chain.from_iterable(points)))
        want = reference(*points)
        if got != want:
            wrong.append((points, got, want))
    return wrong


def ulp_steps(value: float, steps: int) -> float:
    """``value`` moved by ``steps`` units in the last place (either direction)."""
    target = math.inf if steps > 0 else -math.inf
    for _ in range(abs(steps)):
        value = math.nextafter(value, target)
    return value


def perturbed_diagonal(n: int) -> list[tuple[Point, Point, Point]]:
    """(12, 12), (24, 24) and a point within n ulps of (0.5, 0.5): on or next to y = x."""
    return [((12.0, 12.0), (24.0, 24.0), (0.5 + i * ULP_HALF, 0.5 + j * ULP_HALF))
            for i in range(n) for j in range(n)]


def differences_representable(points: Sequence[Point], smallest: float) -> bool:
    """True when every coordinate difference is zero or at least ``smallest`` in magnitude.

    Below that, products of differences underflow: the expansions lose their low parts and the
    computed sign can be wrong (e.g. orient2d((0, 0), (0, 0.5), (5e-324, 0)) gives 0).
    """
    for (px, py), (qx, qy) in itertools.combinations(points, 2):
        for delta in (Fraction(px) - Fraction(qx), Fraction(py) - Fraction(qy)):
            if delta != 0 and abs(delta) < smallest:
                return False
    return True


def scaled(points: Sequence[Point], factor: float) -> tuple[Point, ...]:
    return tuple((x * factor, y * factor) for x, y in points)


# ------------------------------------------------------------------------------ orient2d


@ORIENT_PREDICATES
def test_orient2d_points_one_ulp_off_the_diagonal(orient: Callable[..., float]) -> None:
    cases = perturbed_diagonal(64)
    assert sign_mismatches(orient, orient_rational, cases) == []
    # The grid straddles the line: both orientations and exact collinearity all occur.
    assert {orient_rational(*case) for case in cases} == {-1, 0, 1}


@ORIENT_PREDICATES
def test_orient2d_every_pivot_choice(orient: Callable[..., float]) -> None:
    # The rounding pattern of the naive formula depends on which point is subtracted; the exact
    # sign must follow the permutation parity whatever the order.
    for a, b, c in perturbed_diagonal(24):
        want = orient_rational(a, b, c)
        for perm, parity in (((a, b, c), 1), ((b, c, a), 1), ((c, a, b), 1),
                             ((b, a, c), -1), ((a, c, b), -1), ((c, b, a), -1)):
            assert sign(orient(*itertools.chain.from_iterable(perm))) == parity * want


def test_naive_orient2d_is_wrong_where_ours_is_right() -> None:
    a, b, c = (12.0, 12.0), (24.0, 24.0), (0.5 + 41 * ULP_HALF, 0.5 + 48 * ULP_HALF)
    assert orient_rational(a, b, c) == 1
    assert sign(orient2d_naive(*a, *b, *c)) == -1    # rounded doubles: the opposite orientation
    assert sign(orient2d_py(*a, *b, *c)) == 1
    assert sign(orient2d_exact_py(*a, *b, *c)) == 1
    # And it is not a lone case: the naive formula errs on many points of the grid.
    assert len(sign_mismatches(orient2d_naive, orient_rational, perturbed_diagonal(64))) > 100


@ORIENT_PREDICATES
@pytest.mark.parametrize("spacing, origin", [(1.0, 0.0), (1.0, -3.0e6), (0.1, 0.0), (0.1, 100.0),
                                             (0.1, 12345.0)], ids=str)
def test_orient2d_grid_triples(orient: Callable[..., float], spacing: float, origin: float) -> None:
    # origin + i * spacing is rounded, so 0.1-spaced grid lines are only nearly straight.
    grid = [(origin + i * spacing, origin + j * spacing) for i in range(5) for j in range(5)]
    cases = list(itertools.combinations(grid, 3))
    assert sign_mismatches(orient, orient_rational, cases) == []


@ORIENT_PREDICATES
@pytest.mark.parametrize("exponent", [-500, -300, -100, -30, 0, 30, 100, 300, 500])
def test_orient2d_power_of_two_scaling(orient: Callable[..., float], exponent: int) -> None:
    # Scaling by 2**k is exact, so the sign cannot change.
    factor = 2.0 ** exponent
    cases = [scaled(case, factor) for case in perturbed_diagonal(16)]
    for case, unscaled in zip(cases, perturbed_diagonal(16)):
        want = orient_rational(*unscaled)
        assert orient_rational(*case) == want
        assert sign(orient(*itertools.chain.from_iterable(case))) == want


@ORIENT_PREDICATES
@pytest.mark.parametrize("magnitude", [1e-150, 1e-100, 1e-30, 1e-6, 1e6, 1e30, 1e100, 1e150])
def test_orient2d_decimal_magnitudes(orient: Callable[..., float], magnitude: float) -> None:
    # Multiplying by 10**k rounds, which moves the points off the line in arbitrary directions.
    cases = [scaled(case, magnitude) for case in perturbed_diagonal(16)]
    assert sign_mismatches(orient, orient_rational, cases) == []


# ------------------------------------------------------------------------------ incircle


def near_cocircular(n: int) -> list[tuple[Point, Point, Point, Point]]:
    """Three points on the unit circle (CCW) and a fourth within n ulps of the circle."""
    a, b, c = ((math.cos(t), math.sin(t)) for t in (0.3, 2.1, 4.4))
    x, y = math.cos(5.5), math.sin(5.5)
    return [(a, b, c, (ulp_steps(x, i), ulp_steps(y, j)))
            for i in range(-n, n + 1) for j in range(-n, n + 1)]


# Integer points with x**2 + y**2 = 25: exactly co-circular.
CIRCLE_25 = [(float(x), float(y)) for x in range(-5, 6) for y in range(-5, 6)
             if x * x + y * y == 25]


@INCIRCLE_PREDICATES
def test_incircle_near_cocircular(incircle: Callable[..., float]) -> None:
    cases = near_cocircular(8)
    assert sign_mismatches(incircle, incircle_rational, cases) == []
    assert {incircle_rational(*case) for case in cases} == {-1, 1}


@INCIRCLE_PREDICATES
@pytest.mark.parametrize("factor, shift, still_cocircular", [
    (1.0, 0.0, True), (2.0 ** -40, 0.0, True), (2.0 ** 40, 0.0, True), (1.0, 0.5, True),
    (0.1, 0.0, False), (0.1, 7.3, False)], ids=str)
def test_incircle_exactly_and_nearly_cocircular_quadruples(
        incircle: Callable[..., float], factor: float, shift: float,
        still_cocircular: bool) -> None:
    # Powers of two and small dyadic shifts move the points exactly; 0.1 and 7.3 round them.
    points = [(x * factor + shift, y * factor + shift) for x, y in CIRCLE_25]
    cases = list(itertools.combinations(points, 4))
    assert sign_mismatches(incircle, incircle_rational, cases) == []
    if still_cocircular:
        assert all(incircle(*itertools.chain.from_iterable(case)) == 0.0 for case in cases)


@INCIRCLE_PREDICATES
@pytest.mark.parametrize("spacing, origin", [(1.0, 0.0), (1.0, 1.0e6), (0.1, 0.0), (0.1, 100.0),
                                             (0.1, 1000.0)], ids=str)
def test_incircle_grid_quadruples(incircle: Callable[..., float], spacing: float,
                                  origin: float) -> None:
    grid = [(origin + i * spacing, origin + j * spacing) for i in range(4) for j in range(4)]
    cases = list(itertools.combinations(grid, 4))
    assert sign_mismatches(incircle, incircle_rational, cases) == []


def test_naive_incircle_is_wrong_where_ours_is_right() -> None:
    a, b, c, d = (0.0, 0.0), (0.0, 0.1), (0.1, 0.2), (0.30000000000000004, 0.1)
    assert incircle_rational(a, b, c, d) == 1
    assert sign(incircle_naive(*a, *b, *c, *d)) == -1
    assert sign(incircle_py(*a, *b, *c, *d)) == 1
    assert sign(incircle_exact_py(*a, *b, *c, *d)) == 1
    grid = [(0.1 * i, 0.1 * j) for i in range(4) for j in range(4)]
    cases = list(itertools.combinations(grid, 4))
    assert len(sign_mismatches(incircle_naive, incircle_rational, cases)) > 10


@INCIRCLE_PREDICATES
@pytest.mark.parametrize("exponent", [-250, -120, -40, 0, 40, 120, 250])
def test_incircle_power_of_two_scaling(incircle: Callable[..., float], exponent: int) -> None:
    factor = 2.0 ** exponent
    for case in near_cocircular(3):
        want = incircle_rational(*case)
        moved = scaled(case, factor)
        assert incircle_rational(*moved) == want
        assert sign(incircle(*itertools.chain.from_iterable(moved))) == want


@INCIRCLE_PREDICATES
@pytest.mark.parametrize("magnitude", [1e-70, 1e-30, 1e-6, 1e6, 1e30, 1e70])
def test_incircle_decimal_magnitudes(incircle: Callable[..., float], magnitude: float) -> None:
    cases = [scaled(case, magnitude) for case in near_cocircular(3)]
    assert sign_mismatches(incircle, incircle_rational, cases) == []


# ------------------------------------------------------------------------------ hypothesis

# The predicates are exact while products of four coordinate differences neither overflow nor
# underflow; the geometry loader refuses non-zero coordinates below 1e-40 in magnitude.
coordinate = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False,
                       allow_infinity=False).filter(lambda x: x == 0.0 or abs(x) >= 1e-40)
point = st.tuples(coordinate, coordinate)
tiny_steps = st.integers(min_value=-40, max_value=40)


@st.composite
def nearly_collinear(draw: st.DrawFn) -> tuple[Point, Point, Point]:
    """a, b and a point of the segment ab rounded to doubles, then nudged by a few ulps."""
    a, b = draw(point), draw(point)
    t = draw(st.floats(min_value=-2.0, max_value=3.0))
    x = ulp_steps(a[0] + t * (b[0] - a[0]), draw(tiny_steps))
    y = ulp_steps(a[1] + t * (b[1] - a[1]), draw(tiny_steps))
    return a, b, (x, y)


@st.composite
def nearly_cocircular(draw: st.DrawFn) -> tuple[Point, Point, Point, Point]:
    """Four points on a rounded circle, the last nudged by a few ulps."""
    cx, cy = draw(point)
    radius = draw(st.floats(min_value=1e-3, max_value=1e3))
    angles = draw(st.lists(st.floats(min_value=0.0, max_value=2 * math.pi), min_size=4,
                           max_size=4, unique=True))
    pts = [(cx + radius * math.cos(t), cy + radius * math.sin(t)) for t in angles]
    x, y = pts[3]
    pts[3] = (ulp_steps(x, draw(tiny_steps)), ulp_steps(y, draw(tiny_steps)))
    return pts[0], pts[1], pts[2], pts[3]


@ORIENT_PREDICATES
@settings(max_examples=300, deadline=None)
@given(triple=st.one_of(st.tuples(point, point, point), nearly_collinear()))
def test_orient2d_hypothesis(orient: Callable[..., float],
                             triple: tuple[Point, Point, Point]) -> None:
    a, b, c = triple
    assume(differences_representable(triple, 2.0 ** -400))
    want = orient_rational(a, b, c)
    assert sign(orient(*a, *b, *c)) == want
    assert sign(orient(*b, *a, *c)) == -want


@INCIRCLE_PREDICATES
@settings(max_examples=300, deadline=None)
@given(quad=st.one_of(st.tuples(point, point, point, point), nearly_cocircular()))
def test_incircle_hypothesis(incircle: Callable[..., float],
                             quad: tuple[Point, Point, Point, Point]) -> None:
    a, b, c, d = quad
    assume(differences_representable(quad, 2.0 ** -200))
    want = incircle_rational(a, b, c, d)
    assert sign(incircle(*a, *b, *c, *d)) == want
    # an even permutation of the circle's points leaves the determinant unchanged
    assert sign(incircle(*b, *c, *a, *d)) == want
    assert sign(incircle(*b, *a, *c, *d)) == -want
