"""Geometry documents of the quality sweep (``bench/quality.py``; not a test).

Generators of ``frod.geometry/1`` documents (plain dicts) of the kinds the mesher is judged
on, none of them a copy of a shared or test geometry:

- NACA 4- and 5-digit sections with sharp or blunt trailing edges (a base of one segment or
  of a few), cosine-clustered, strongly clustered (trailing-edge face 1/50 of the mid-chord
  face) or uniformly spaced, some at incidence, some with a wake line, in a circular or
  square far field of 10 to 50 chords;
- Joukowski and Kármán-Trefftz aerofoils (cusped or with a small trailing-edge angle);
- slat + main + flap sets with gaps of 0.005 to 0.03 chord and flaps deflected 10-40 deg;
- channels of open walls chained to an inlet and an outlet: a backward-facing step, a
  converging nozzle, a channel with a cylinder;
- blunt bodies: a circle, a square with rounded corners, a D-shape, an ellipse of aspect 5;
- nested islands (a ring with an island in its hole) and bodies side by side 0.02 of their
  size apart.

:func:`sweep_cases` lists the named documents (deterministic: no randomness anywhere),
:func:`with_layers` adds stretched layers to a copy, :func:`validate` loads every document
with :func:`mesher_core.load_geometry`. Import this module as ``bench._sweep_geometries``
with the project root on ``sys.path`` (never the ``bench`` folder itself). Only
:func:`validate` imports :mod:`mesher_core`, so a caller can pick which checkout's mesher
it meshes with.

Usage: ``python bench/_sweep_geometries.py`` lists the cases with their boundary nodes and
validates them.
"""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

import numpy as np

__all__ = ["body_size", "has_walls", "sweep_cases", "validate", "with_layers"]

FORMAT = "frod.geometry/1"
#: Layer thickness of :func:`with_layers`, as a share of :func:`body_size`.
LAYER_FRACTION = 0.03
#: Samples of the fine parameter grid that surfaces are spaced along (by arc length).
FINE = 20001


# ------------------------------------------------------------------ spacing along a curve
def _distribution(n: int, ratio_start: float = 1.0, ratio_end: float = 1.0,
                  width: float = 0.1) -> np.ndarray:
    """``n + 1`` increasing values from 0 to 1 whose steps shrink towards the ends.

    The step at the start is about ``ratio_start`` times the step in the middle, the one
    at the end ``ratio_end`` times; the refinement fades over ``width`` of the range. Ratios
    of 1 give uniform steps.
    """
    u = np.linspace(0.0, 1.0, FINE)
    step = (1.0 - (1.0 - ratio_start) * np.exp(-u / width)
            - (1.0 - ratio_end) * np.exp(-(1.0 - u) / width))
    step = np.maximum(step, 0.5 * min(ratio_start, ratio_end, 1.0))
    density = 1.0 / step
    cumulative = np.concatenate(([0.0], np.cumsum(0.5 * (density[1:] + density[:-1]))))
    cumulative /= cumulative[-1]
    return np.interp(np.linspace(0.0, 1.0, n + 1), cumulative, u)


def _by_arc_length(curve, start: float, end: float, fractions: np.ndarray) -> np.ndarray:
    """Points of the parametric ``curve(t) -> (N, 2)`` at the given arc-length fractions.

    The parameter is found on a fine grid, the points are then evaluated exactly.
    """
    t = np.linspace(start, end, FINE)
    xy = curve(t)
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
    return curve(np.interp(fractions * arc[-1], arc, t))


def _rotate(points: np.ndarray, degrees: float, centre=(0.0, 0.0)) -> np.ndarray:
    """Points rotated counter-clockwise by ``degrees`` about ``centre``."""
    angle = math.radians(degrees)
    c, s = math.cos(angle), math.sin(angle)
    shifted = np.asarray(points, dtype=float) - centre
    return np.column_stack([c * shifted[:, 0] - s * shifted[:, 1],
                            s * shifted[:, 0] + c * shifted[:, 1]]) + centre


def _signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _counter_clockwise(points: np.ndarray) -> np.ndarray:
    return points if _signed_area(points) > 0 else points[::-1]


def _segment_points(a, b, n: int, ratio_start: float = 1.0, ratio_end: float = 1.0,
                    width: float = 0.1, endpoint: bool = False) -> np.ndarray:
    """``n`` faces from ``a`` to ``b`` (``n`` points, ``b`` only with ``endpoint``)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    s = _distribution(n, ratio_start, ratio_end, width)
    points = a + s[:, None] * (b - a)
    points[0], points[-1] = a, b                  # exactly: chained curves share their ends
    return points if endpoint else points[:-1]


# ------------------------------------------------------------------------- aerofoils
def _naca_lines(code: str, x: np.ndarray, te_thickness: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camber line, its slope and the half thickness of a NACA 4- or 5-digit section.

    The thickness law is the closed-trailing-edge one (last coefficient -0.1036) plus a
    linear term that opens the trailing edge to ``te_thickness`` (chord 1).
    """
    t = int(code[-2:]) / 100.0
    half = 5.0 * t * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3
                      - 0.1036 * x**4) + 0.5 * te_thickness * x
    camber = np.zeros_like(x)
    slope = np.zeros_like(x)
    if len(code) == 4:
        m, p = int(code[0]) / 100.0, int(code[1]) / 10.0
        if m > 0:
            front = x < p
            camber = np.where(front, m / p**2 * (2 * p * x - x**2),
                              m / (1 - p)**2 * (1 - 2 * p + 2 * p * x - x**2))
            slope = np.where(front, 2 * m / p**2 * (p - x), 2 * m / (1 - p)**2 * (p - x))
    elif len(code) == 5:
        # Standard (non-reflexed) mean lines 210..250: (r, k1) by the position digit.
        r, k1 = {1: (0.0580, 361.4), 2: (0.1260, 51.64), 3: (0.2025, 15.957),
                 4: (0.2900, 6.643), 5: (0.3910, 3.230)}[int(code[1])]
        k1 *= (int(code[0]) * 0.15) / 0.3            # design lift coefficient 0.15 per unit
        front = x < r
        camber = np.where(front, k1 / 6 * (x**3 - 3 * r * x**2 + r**2 * (3 - r) * x),
                          k1 * r**3 / 6 * (1 - x))
        slope = np.where(front, k1 / 6 * (3 * x**2 - 6 * r * x + r**2 * (3 - r)),
                         -k1 * r**3 / 6)
    else:
        raise ValueError(f"NACA code {code!r}: 4 or 5 digits expected")
    return camber, slope, half


def naca(code: str, per_side: int = 120, spacing: str = "cosine", te_thickness: float = 0.0,
         base_faces: int = 1, incidence: float = 0.0) -> np.ndarray:
    """A closed NACA section of chord 1, counter-clockwise from the (upper) trailing edge.

    Parameters
    ----------
    code : str
        4 digits (``"2412"``) or 5 digits (``"23012"``).
    per_side : int
        Faces on each of the upper and lower surfaces.
    spacing : {"cosine", "strong", "uniform"}
        ``cosine``: classic cosine clustering in x (uniform in the angle ``beta`` of
        ``x = (1 - cos beta) / 2``); ``strong``: by arc length, the trailing-edge face 1/50
        and the leading-edge face 1/8 of the mid-chord face; ``uniform``: equal arc lengths.
    te_thickness : float
        0: a sharp closed trailing edge (one node). Otherwise the base thickness (chord 1),
        closed by ``base_faces`` straight faces.
    incidence : float
        Angle of attack in degrees (nose up), about the quarter chord.
    """
    def side(sign: float):
        def curve(beta):
            x = 0.5 * (1.0 - np.cos(beta))
            camber, slope, half = _naca_lines(code, x, te_thickness)
            theta = np.arctan(slope)
            return np.column_stack([x - sign * half * np.sin(theta),
                                    camber + sign * half * np.cos(theta)])
        return curve

    surfaces = []
    for sign in (1.0, -1.0):
        if spacing == "cosine":
            surfaces.append(side(sign)(np.linspace(0.0, np.pi, per_side + 1)))
        elif spacing in ("strong", "uniform"):
            ratios = (1 / 8, 1 / 50) if spacing == "strong" else (1.0, 1.0)
            surfaces.append(_by_arc_length(side(sign), 0.0, np.pi,
                                           _distribution(per_side, *ratios)))
        else:
            raise ValueError(f"unknown spacing {spacing!r}")
    upper, lower = surfaces                       # both from the leading to the trailing edge
    if te_thickness > 0.0:
        base = _segment_points(lower[-1], upper[-1], base_faces)[1:]
        loop = np.vstack([upper[::-1], lower[1:], base])
    else:
        loop = np.vstack([upper[::-1], lower[1:-1]])
    return _rotate(loop, -incidence, (0.25, 0.0))


def karman_trefftz(thickness: float = 0.1, camber: float = 0.05, te_angle: float = 0.0,
                   points: int = 240, spacing: str = "uniform", incidence: float = 0.0
                   ) -> np.ndarray:
    """A Kármán-Trefftz aerofoil (Joukowski for ``te_angle`` 0: a cusp), chord 1.

    The circle through ``zeta = 1`` centred at ``(-thickness, camber)`` is mapped by
    ``z = n ((zeta + 1)^n + (zeta - 1)^n) / ((zeta + 1)^n - (zeta - 1)^n)``,
    ``n = 2 - te_angle / 180``, then scaled so that the leading edge is at 0 and the
    trailing edge at 1. ``spacing``: ``uniform`` in the circle's angle (which already
    clusters at the trailing edge), or ``clustered``, further clustered to both edges.
    Counter-clockwise from the trailing edge.
    """
    centre = complex(-thickness, camber)
    radius = abs(1.0 - centre)
    start = math.atan2(-centre.imag, 1.0 - centre.real)
    t = np.arange(points) / points
    if spacing == "uniform":
        phi = 2 * np.pi * t
    elif spacing == "clustered":
        phi = 2 * np.pi * t - 0.6 * np.sin(4 * np.pi * t) / 2
    else:
        raise ValueError(f"unknown spacing {spacing!r}")
    zeta = centre + radius * np.exp(1j * (start + phi))
    n = 2.0 - te_angle / 180.0
    w = ((zeta - 1.0) / (zeta + 1.0)) ** n        # on the right half-plane: no branch cut
    z = n * (1.0 + w) / (1.0 - w)
    z[0] = n                                      # the trailing edge itself (w = 0)
    leading = z[np.argmax(np.abs(z - z[0]))]
    z = (z - leading) / (z[0] - leading)
    loop = np.column_stack([z.real, z.imag])
    return _rotate(_counter_clockwise_from_first(loop), -incidence, (0.25, 0.0))


def _counter_clockwise_from_first(loop: np.ndarray) -> np.ndarray:
    return loop if _signed_area(loop) > 0 else np.vstack([loop[:1], loop[:0:-1]])


# ---------------------------------------------------------------------- far fields
def circle(centre, radius: float, n: int, start: float = 0.0) -> np.ndarray:
    """``n`` points on a circle, counter-clockwise from the angle ``start`` (radians)."""
    angle = start + 2 * np.pi * np.arange(n) / n
    return np.column_stack([centre[0] + radius * np.cos(angle),
                            centre[1] + radius * np.sin(angle)])


def box(centre, half: float, per_side: int) -> np.ndarray:
    """A square of half side ``half``, ``per_side`` faces a side, counter-clockwise."""
    cx, cy = centre
    corners = [(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half),
               (cx - half, cy + half)]
    return np.vstack([_segment_points(corners[k], corners[(k + 1) % 4], per_side)
                      for k in range(4)])


def _farfield(shape: str, size: float, n: int, centre=(0.5, 0.0)) -> dict:
    points = circle(centre, size, n) if shape == "circle" else box(centre, size, n // 4)
    return _curve("farfield", "farfield", points)


def _curve(name: str, kind: str, points: np.ndarray, closed: bool = True) -> dict:
    return {"name": name, "kind": kind, "closed": closed,
            "points": [[float(x), float(y)] for x, y in np.asarray(points)]}


def _document(curves: list[dict], disconnect: list[list[str]] | None = None) -> dict:
    doc: dict = {"format": FORMAT, "curves": curves}
    if disconnect:
        doc["disconnect"] = disconnect
    return doc


def wake(start, direction_degrees: float, first_face: float, growth: float, max_face: float,
         length: float) -> np.ndarray:
    """An open wake line from ``start``: faces from ``first_face`` growing by ``growth`` up to
    ``max_face``, ``length`` long (the last face is stretched rather than left short)."""
    faces = []
    face, total = first_face, 0.0
    while total + face < length:
        faces.append(face)
        total += face
        face = min(face * growth, max_face)
    if faces and length - total < 0.5 * faces[-1]:
        faces[-1] += length - total
    else:
        faces.append(length - total)
    distance = np.concatenate(([0.0], np.cumsum(faces)))
    angle = math.radians(direction_degrees)
    return np.asarray(start, dtype=float) + distance[:, None] * [math.cos(angle),
                                                                 math.sin(angle)]


def aerofoil_case(surface: np.ndarray, farfield: str = "circle", radius: float = 20.0,
                  farfield_points: int = 64, with_wake: bool = False, wake_node: int = 0,
                  name: str = "aerofoil") -> dict:
    """One aerofoil in a far field (centred at mid chord), with an optional wake along +x.

    ``wake_node`` is the surface node the wake starts from (the trailing edge, or the
    middle of a blunt base); the wake's first face is the mean of that node's two faces and
    it ends at 0.8 of the far field's radius (half side) from the centre.
    """
    curves = [_farfield(farfield, radius, farfield_points), _curve(name, "wall", surface)]
    if with_wake:
        start = surface[wake_node]
        faces = np.hypot(*(surface[[wake_node - 1, (wake_node + 1) % len(surface)]]
                           - start).T)
        far_face = 2 * np.pi * radius / farfield_points
        line = wake(start, 0.0, float(faces.mean()), 1.15, 0.5 * far_face,
                    0.5 + 0.8 * radius - start[0])
        curves.append(_curve("wake", "wake", line, closed=False))
    return _document(curves)


# ------------------------------------------------------------------------ multi-element
def _inside(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test of every point."""
    x, y = points[:, 0:1], points[:, 1:2]
    xa, ya = polygon[:, 0], polygon[:, 1]
    xb, yb = np.roll(xa, -1), np.roll(ya, -1)
    straddle = (ya > y) != (yb > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        cross_x = xa + (y - ya) * (xb - xa) / (yb - ya)
    return np.count_nonzero(straddle & (x < cross_x), axis=1) % 2 == 1


def _segments_cross(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether any segment of closed polygon ``a`` crosses one of closed polygon ``b``."""
    p, r = a[:, None, :], (np.roll(a, -1, axis=0) - a)[:, None, :]
    q, s = b[None, :, :], (np.roll(b, -1, axis=0) - b)[None, :, :]

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    denominator = cross(r, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(q - p, s) / denominator
        u = cross(q - p, r) / denominator
    return bool(np.any((denominator != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)))


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between two closed polygons; -1 when they overlap."""
    if _inside(a, b).any() or _inside(b, a).any() or _segments_cross(a, b):
        return -1.0

    def point_to_segments(points, polygon):
        start = polygon[None, :, :]
        edge = (np.roll(polygon, -1, axis=0) - polygon)[None, :, :]
        offset = points[:, None, :] - start
        t = np.clip((offset * edge).sum(-1) / (edge * edge).sum(-1), 0.0, 1.0)
        return np.hypot(*(offset - t[..., None] * edge).transpose(2, 0, 1)).min()

    return float(min(point_to_segments(a, b), point_to_segments(b, a)))


def _place(fixed: np.ndarray, moving: np.ndarray, direction, gap: float) -> np.ndarray:
    """``moving`` shifted along ``direction`` (from an overlapping start) so that its
    distance to ``fixed`` is ``gap`` (bisection to 0.1 %)."""
    direction = np.asarray(direction, dtype=float) / np.hypot(*direction)
    low, high = 0.0, 0.05
    while _distance(fixed, moving + high * direction) < gap:
        low, high = high, 2 * high
    for _ in range(60):
        middle = 0.5 * (low + high)
        distance = _distance(fixed, moving + middle * direction)
        if abs(distance - gap) <= 1e-3 * gap:
            return moving + middle * direction
        low, high = (middle, high) if distance < gap else (low, middle)
    return moving + high * direction


def high_lift(flap_gap: float, flap_deflection: float, slat_gap: float,
              slat_angle: float = 30.0, incidence: float = 0.0, radius: float = 20.0) -> dict:
    """Slat + main (NACA 2412, chord 1) + flap (NACA 4412, chord 0.3) in a circle.

    The flap is deflected ``flap_deflection`` degrees trailing edge down about its leading
    edge, which starts under the main element's trailing edge and is moved down and back
    until the smallest distance between the two is ``flap_gap``. The slat (NACA 6409,
    chord 0.15) is turned ``slat_angle`` degrees nose down and moved forward and up from
    the main element's leading edge until it is ``slat_gap`` away. The whole set is then put
    at ``incidence``. Both gaps are in chords of the main element.
    """
    main = naca("2412", 110, "cosine")
    flap = 0.3 * naca("4412", 50, "cosine")
    flap = _rotate(flap, -flap_deflection) + (0.93, 0.004)
    flap = _place(main, flap, (0.3, -1.0), flap_gap)
    slat = 0.15 * naca("6409", 40, "cosine")
    slat = _rotate(slat - (0.15, 0.0), slat_angle) + (0.08, 0.02)   # about its trailing edge
    slat = _place(main, slat, (-0.4, 1.0), slat_gap)
    elements = [_rotate(e, -incidence, (0.25, 0.0)) for e in (slat, main, flap)]
    curves = [_farfield("circle", radius, 64)]
    curves += [_curve(n, "wall", e) for n, e in zip(("slat", "main", "flap"), elements)]
    return _document(curves, [["slat", "main"], ["main", "flap"]])


# ----------------------------------------------------------------------------- channels
def backward_step(step: float = 1.0, inlet_height: float = 1.0, upstream: float = 3.0,
                  downstream: float = 12.0, face: float = 0.06, corner_face: float = 0.01
                  ) -> dict:
    """A channel with a backward-facing step, walls refined towards the step's corners."""
    top_y = step + inlet_height
    x_step, x_end = upstream, upstream + downstream
    ratio = corner_face / face
    bottom = np.vstack([
        _segment_points((0.0, step), (x_step, step), round(upstream / face * 0.8), 1.0, ratio,
                        0.15),
        _segment_points((x_step, step), (x_step, 0.0), round(step / face * 2.0), ratio, ratio,
                        0.2),
        _segment_points((x_step, 0.0), (x_end, 0.0), round(downstream / face * 0.9), ratio,
                        1.0, 0.05, endpoint=True),
    ])
    top = _segment_points((x_end, top_y), (0.0, top_y), round((x_end) / face), endpoint=True)
    outlet = _segment_points((x_end, 0.0), (x_end, top_y), round(top_y / face), endpoint=True)
    inlet = _segment_points((0.0, top_y), (0.0, step), round(inlet_height / face),
                            endpoint=True)
    return _document([_curve("inlet", "boundary", inlet, False),
                      _curve("bottom", "wall", bottom, False),
                      _curve("outlet", "boundary", outlet, False),
                      _curve("top", "wall", top, False)])


def nozzle(inlet_half: float = 1.0, outlet_half: float = 0.35, length: float = 6.0,
           relative_face: float = 0.04) -> dict:
    """A converging plane nozzle: straight inlet and outlet parts joined by a cosine
    contraction; wall faces proportional to the local half height."""
    def half_height(x):
        s = np.clip((x - 0.25 * length) / (0.5 * length), 0.0, 1.0)
        return outlet_half + (inlet_half - outlet_half) * 0.5 * (1 + np.cos(np.pi * s))

    x, faces = [0.0], []
    while x[-1] < length:
        faces.append(relative_face * float(half_height(x[-1])))
        x.append(x[-1] + faces[-1])
    x = np.array(x) * (length / x[-1])
    x[-1] = length
    y = half_height(x)
    lower = np.column_stack([x, -y])
    upper = np.column_stack([x, y])[::-1]
    outlet = _segment_points(lower[-1], upper[0], round(2 / relative_face), endpoint=True)
    inlet = _segment_points(upper[-1], lower[0], round(2 / relative_face), endpoint=True)
    return _document([_curve("lower", "wall", lower, False),
                      _curve("outlet", "boundary", outlet, False),
                      _curve("upper", "wall", upper, False),
                      _curve("inlet", "boundary", inlet, False)])


def channel_cylinder(length: float = 2.2, height: float = 0.41, centre=(0.2, 0.2),
                     radius: float = 0.05, face: float = 0.012, cylinder_points: int = 72
                     ) -> dict:
    """A channel with a cylinder slightly off its centre line (the 2-D cylinder benchmark of
    Schäfer and Turek's proportions)."""
    lower = _segment_points((0.0, 0.0), (length, 0.0), round(length / face), endpoint=True)
    outlet = _segment_points((length, 0.0), (length, height), round(height / face),
                             endpoint=True)
    upper = _segment_points((length, height), (0.0, height), round(length / face),
                            endpoint=True)
    inlet = _segment_points((0.0, height), (0.0, 0.0), round(height / face), endpoint=True)
    return _document([_curve("lower", "wall", lower, False),
                      _curve("outlet", "boundary", outlet, False),
                      _curve("upper", "wall", upper, False),
                      _curve("inlet", "boundary", inlet, False),
                      _curve("cylinder", "wall", circle(centre, radius, cylinder_points))])


# ---------------------------------------------------------------------------- bodies
def rounded_square(side: float = 1.0, corner_radius: float = 0.08, face: float = 0.02,
                   arc_faces: int = 8, centre=(0.0, 0.0)) -> np.ndarray:
    """A square with rounded corners, counter-clockwise."""
    half, r = 0.5 * side, corner_radius
    parts = []
    for k in range(4):
        angle = k * np.pi / 2                      # the side k faces this direction
        normal, tangent = np.array([np.cos(angle), np.sin(angle)]), \
            np.array([-np.sin(angle), np.cos(angle)])
        a = half * normal - (half - r) * tangent
        b = half * normal + (half - r) * tangent
        parts.append(_segment_points(a, b, max(round((side - 2 * r) / face), 1)))
        corner = (half - r) * (normal + tangent)
        theta = angle + np.linspace(0.0, np.pi / 2, arc_faces + 1)[:-1]
        parts.append(corner + r * np.column_stack([np.cos(theta), np.sin(theta)]))
    return np.vstack(parts) + centre


def d_shape(radius: float = 0.5, arc_faces: int = 100, back_faces: int = 30) -> np.ndarray:
    """A half disc facing -x with a flat back at x = 0, the back's faces clustered to its
    two corners, counter-clockwise from the upper corner."""
    theta = np.pi / 2 + np.linspace(0.0, np.pi, arc_faces + 1)
    arc = radius * np.column_stack([np.cos(theta), np.sin(theta)])
    corner_face = np.pi * radius / arc_faces
    back = _segment_points(arc[-1], arc[0], back_faces,
                           corner_face / (2 * radius / back_faces),
                           corner_face / (2 * radius / back_faces), 0.15)[1:]
    return np.vstack([arc, back])


def ellipse(a: float, b: float, n: int, incidence: float = 0.0) -> np.ndarray:
    """An ellipse, uniform in its parametric angle (so finer at the tips)."""
    theta = 2 * np.pi * np.arange(n) / n
    return _rotate(np.column_stack([a * np.cos(theta), b * np.sin(theta)]), -incidence)


def polygon(corners, face: float) -> np.ndarray:
    """A straight-sided polygon, faces about ``face`` long (corners counter-clockwise)."""
    corners = np.asarray(corners, dtype=float)
    parts = []
    for k in range(len(corners)):
        a, b = corners[k], corners[(k + 1) % len(corners)]
        parts.append(_segment_points(a, b, max(round(np.hypot(*(b - a)) / face), 1)))
    return np.vstack(parts)


def body_case(bodies: dict[str, np.ndarray], farfield: str = "circle", radius: float = 15.0,
              farfield_points: int = 60, centre=(0.0, 0.0),
              disconnect: list[list[str]] | None = None) -> dict:
    """Closed wall bodies in a far field."""
    curves = [_farfield(farfield, radius, farfield_points, centre)]
    curves += [_curve(name, "wall", points) for name, points in bodies.items()]
    return _document(curves, disconnect)


def ring_with_island(island_gap: float | None = None) -> dict:
    """A ring (annulus of radii 1 and 0.75) with a circular island in its hole.

    ``island_gap``: none, a small island (radius 0.3) off centre; otherwise an island of
    radius 0.35 moved towards the ring's inner wall until they are that far apart.
    """
    if island_gap is None:
        island = circle((0.15, 0.05), 0.3, 64)
    else:
        island = circle((0.75 - 0.35 - island_gap, 0.0), 0.35, 96)
    bodies = {"ring_outer": circle((0.0, 0.0), 1.0, 160),
              "ring_inner": circle((0.0, 0.0), 0.75, 140), "island": island}
    return body_case(bodies, radius=10.0, farfield_points=64,
                     disconnect=[["ring_inner", "island"]])


def bodies_in_a_row(shapes: list[str], size: float = 0.25, gap_share: float = 0.02) -> dict:
    """Bodies of one ``size`` side by side along x, ``gap_share * size`` apart.

    Shapes: ``circle``, ``square``, ``triangle`` (equilateral, a corner pointing towards
    the next body), ``diamond``.
    """
    gap = gap_share * size
    face = size / 24
    bodies, x = {}, 0.0
    for index, shape in enumerate(shapes):
        h = 0.5 * size
        if shape == "circle":
            points = circle((x + h, 0.0), h, round(np.pi * size / face))
        elif shape == "square":
            points = polygon([(x, -h), (x + size, -h), (x + size, h), (x, h)], face)
        elif shape == "triangle":
            height = size * math.sqrt(3) / 2
            points = polygon([(x, -h), (x + height, 0.0), (x, h)], face)
        elif shape == "diamond":
            points = polygon([(x, 0.0), (x + h, -h), (x + size, 0.0), (x + h, h)], face)
        else:
            raise ValueError(f"unknown shape {shape!r}")
        bodies[f"{shape}{index}"] = points
        x = float(points[:, 0].max()) + gap
    names = list(bodies)
    return body_case(bodies, radius=10.0, farfield_points=64, centre=(0.5 * x, 0.0),
                     disconnect=[[a, b] for a, b in zip(names, names[1:])])


# ---------------------------------------------------------------------------- the sweep
def sweep_cases() -> list[tuple[str, dict]]:
    """The named documents of the sweep, isotropic (no ``layers``), in a fixed order: the 33
    of this module, then the 33 of :func:`bench._sweep_geometries_extra.extra_cases`.

    No name is part of another, so that a substring filter can pick any case alone.
    """
    cases: list[tuple[str, dict]] = []

    def add(name: str, doc: dict) -> None:
        cases.append((name, doc))

    # NACA sections: (name, code, faces per side, spacing, base, base faces, incidence,
    # far field, radius, far-field points, wake).
    open_te = 0.0025                     # about the standard open-trailing-edge base
    for (name, code, per_side, spacing, base, base_faces, alpha, shape, radius, n_far,
         with_wake) in [
        ("naca2412-cos-sharp", "2412", 120, "cosine", 0.0, 1, 0.0, "circle", 20.0, 64, False),
        ("naca4415-strong-blunt1-a5", "4415", 130, "strong", open_te, 1, 5.0, "box", 15.0, 64,
         False),
        ("naca6409-uniform-sharp", "6409", 140, "uniform", 0.0, 1, 0.0, "circle", 10.0, 56,
         False),
        ("naca23012-cos-sharp-wake", "23012", 120, "cosine", 0.0, 1, 0.0, "circle", 12.0, 56,
         True),
        ("naca0006-strong-sharp-a-5", "0006", 120, "strong", 0.0, 1, -5.0, "circle", 30.0, 72,
         False),
        ("naca0018-cos-blunt4-wake", "0018", 110, "cosine", 0.01, 4, 0.0, "circle", 10.0, 56,
         True),
        ("naca0030-uniform-blunt1", "0030", 110, "uniform", 0.005, 1, 0.0, "box", 10.0, 56,
         False),
        ("naca2412-strong-sharp-a20", "2412", 130, "strong", 0.0, 1, 20.0, "circle", 20.0, 64,
         False),
        ("naca4415-cos-sharp-wake-a10", "4415", 120, "cosine", 0.0, 1, 10.0, "box", 12.0, 64,
         True),
        ("naca23015-uniform-blunt3-a8", "23015", 120, "uniform", 0.006, 3, 8.0, "circle", 50.0,
         80, False),
        ("naca0010-strong-blunt1-wake-a3", "0010", 120, "strong", open_te, 1, 3.0, "circle",
         15.0, 64, True),
        ("naca6409-strong-blunt2-a15", "6409", 130, "strong", 0.004, 2, 15.0, "box", 20.0, 64,
         False),
        ("naca0018-uniform-sharp-wake-a-3", "0018", 100, "uniform", 0.0, 1, -3.0, "box", 10.0,
         56, True),
    ]:
        surface = naca(code, per_side, spacing, base, base_faces, alpha)
        wake_node = (len(surface) - base_faces // 2) % len(surface) if base else 0
        if base and base_faces % 2:
            wake_node = 0                 # no middle base node: the upper corner
        add(name, aerofoil_case(surface, shape, radius, n_far, with_wake, wake_node))

    # Joukowski (cusp) and Kármán-Trefftz sections.
    for name, thickness, camber, angle, points, spacing, alpha, with_wake in [
        ("joukowski-t10-c5-uniform", 0.10, 0.05, 0.0, 240, "uniform", 0.0, False),
        ("joukowski-t15-c0-clustered", 0.15, 0.0, 0.0, 240, "clustered", 0.0, False),
        ("joukowski-t08-c8-clustered-wake-a4", 0.08, 0.08, 0.0, 260, "clustered", 4.0, True),
        ("karman-trefftz-tau8-c4-uniform", 0.10, 0.04, 8.0, 240, "uniform", 0.0, False),
        ("karman-trefftz-tau4-c2-clustered-a12", 0.12, 0.02, 4.0, 240, "clustered", 12.0,
         False),
    ]:
        surface = karman_trefftz(thickness, camber, angle, points, spacing, alpha)
        add(name, aerofoil_case(surface, "circle", 15.0, 64, with_wake))

    # Slat + main + flap.
    for name, flap_gap, deflection, slat_gap, alpha in [
        ("highlift-gap0.03-flap10", 0.03, 10.0, 0.03, 0.0),
        ("highlift-gap0.015-flap25", 0.015, 25.0, 0.02, 0.0),
        ("highlift-gap0.005-flap40", 0.005, 40.0, 0.01, 0.0),
        ("highlift-gap0.01-flap30-a8", 0.01, 30.0, 0.005, 8.0),
    ]:
        add(name, high_lift(flap_gap, deflection, slat_gap, incidence=alpha))

    # Channels.
    add("channel-backward-step", backward_step())
    add("channel-nozzle", nozzle())
    add("channel-cylinder", channel_cylinder())

    # Blunt bodies.
    add("circle-r0.5", body_case({"body": circle((0.0, 0.0), 0.5, 160)}, radius=15.0))
    add("rounded-square", body_case({"body": rounded_square()}, "box", 12.0, 64))
    add("d-shape-a10", body_case({"body": _rotate(d_shape(), -10.0)}, radius=20.0))
    add("ellipse-ar5-a10", body_case({"body": ellipse(0.5, 0.1, 200, 10.0)}, "box", 15.0,
                                     64))

    # Nested islands and nearly touching bodies.
    add("ring-island-r0.3", ring_with_island())
    add("ring-island-gap0.014", ring_with_island(0.014))
    add("row-circles-gap0.02", bodies_in_a_row(["circle"] * 4))
    add("row-mixed-gap0.02", bodies_in_a_row(["square", "circle", "triangle", "diamond"]))
    # A second set, written later and checked against the mesher of its day only as unseen
    # geometries: CST aerofoils, more multi-element sets, channels, bodies (see its module).
    from bench._sweep_geometries_extra import extra_cases

    cases.extend(extra_cases())
    names = [name for name, _ in cases]
    clashes = [(a, b) for a in names for b in names if a != b and a in b]
    if clashes:                 # --only SUBSTRING must be able to pick any one case alone
        raise ValueError(f"case name {clashes[0][0]!r} is part of {clashes[0][1]!r}")
    return cases


# ------------------------------------------------------------------------------- layers
def has_walls(doc: dict) -> bool:
    """Whether the document has a ``wall`` curve (so that layers can grow)."""
    return any(c["kind"] == "wall" for c in doc["curves"])


def body_size(doc: dict) -> float:
    """The length that layer thickness is relative to.

    The largest diameter of a closed wall (the chord of an aerofoil, the main element's of
    a high-lift set, a body's largest extent), and the smallest extent of all open walls together
    (a channel's height); the larger of the two when both exist.
    """
    sizes = []
    open_walls = []
    for curve in doc["curves"]:
        if curve["kind"] != "wall":
            continue
        points = np.asarray(curve["points"], dtype=float)
        if curve.get("closed", True):
            gaps = points[:, None, :] - points[None, :, :]
            sizes.append(float(np.sqrt((gaps * gaps).sum(-1).max())))
        else:
            open_walls.append(points)
    if open_walls:
        sizes.append(float(np.ptp(np.vstack(open_walls), axis=0).min()))
    if not sizes:
        raise ValueError("the document has no wall")
    return max(sizes)


def with_layers(doc: dict, thickness: float | None = None, max_aspect_ratio: float = 10.0,
                fraction: float = LAYER_FRACTION) -> dict:
    """A copy of ``doc`` with stretched layers.

    Parameters
    ----------
    doc : dict
        A document with at least one wall.
    thickness : float, optional
        Layer thickness in the document's units; by default ``fraction`` of
        :func:`body_size` (3 % of the chord, of a body's size or of a channel's height).
    max_aspect_ratio : float
        Aspect ratio at the walls (and wakes).
    fraction : float
        Share of :func:`body_size` used when ``thickness`` is not given.
    """
    if not has_walls(doc):
        raise ValueError("layers need a wall")
    out = copy.deepcopy(doc)
    if thickness is None:
        thickness = fraction * body_size(doc)
    out["layers"] = {"thickness": float(thickness), "max_aspect_ratio": float(max_aspect_ratio)}
    return out


def validate(cases: list[tuple[str, dict]] | None = None) -> dict[str, str]:
    """Load every document (and its layered variant) with :func:`mesher_core.load_geometry`.

    Returns the error message of each case that does not load (empty when all do).
    """
    import mesher_core

    errors = {}
    for name, doc in cases if cases is not None else sweep_cases():
        variants = [doc] + ([with_layers(doc, max_aspect_ratio=1000.0)] if has_walls(doc)
                            else [])
        for variant in variants:
            try:
                mesher_core.load_geometry(variant)
            except mesher_core.GeometryError as exc:
                errors[name] = str(exc)
                break
    return errors


def main() -> int:
    """List the cases and validate them."""
    cases = sweep_cases()
    for name, doc in cases:
        nodes = " + ".join(f"{len(c['points'])} {c['name']}" for c in doc["curves"])
        layers = f"layers {with_layers(doc)['layers']['thickness']:.4g}" if has_walls(doc) \
            else "no walls"
        print(f"{name:<40} {nodes}  ({layers})")
    errors = validate(cases)
    for name, message in errors.items():
        print(f"INVALID {name}: {message}")
    print(f"{len(cases)} cases, {len(errors)} invalid")
    return 1 if errors else 0


if __name__ == "__main__":
    root = str(Path(__file__).resolve().parents[1])
    if root not in sys.path:
        sys.path.insert(0, root)
    sys.exit(main())
