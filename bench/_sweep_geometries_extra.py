"""More geometries for the quality sweep, unlike those of :mod:`bench._sweep_geometries`.

CST and Bezier aerofoils (Clark-Y-like, supercritical, thin, thick, reflexed, cusped), with
sharp, blunt and cusped trailing edges and cosine or half-cosine spacing; multi-element sets
(two and four elements, tandem, biplane); channels (a cascade, a diffuser, a T-junction, a
wing in ground effect, a bump, a car over the ground, tube banks); blunt bodies (a car, a
triangle, a star, a lens, a double wedge); islands nested three deep and swarms of small
bodies. Deterministic. :func:`extra_cases` lists them; :func:`bench._sweep_geometries.sweep_cases`
includes them.
"""

from __future__ import annotations

import math
from math import comb

import numpy as np

from bench._sweep_geometries import (_by_arc_length, _curve, _distribution, _document,
                                     _farfield, _place, _rotate, _segment_points,
                                     aerofoil_case, circle, polygon)


# ----------------------------------------------------------------------- aerofoils
def _x_stations(n: int, spacing: str) -> np.ndarray:
    """n + 1 chordwise stations from 0 (LE) to 1 (TE)."""
    if spacing == "cosine":
        return 0.5 * (1 - np.cos(np.linspace(0, np.pi, n + 1)))
    if spacing == "halfcos":            # clustered at the LE only
        return 1 - np.cos(np.linspace(0, np.pi / 2, n + 1))
    if spacing == "halfcos-te":         # clustered at the TE, coarse-ish LE (sqrt keeps LE fine)
        b = np.sin(np.linspace(0, np.pi / 2, n + 1))
        return b ** 2
    raise ValueError(spacing)


def _bernstein(weights, x):
    n = len(weights) - 1
    return sum(w * comb(n, i) * x ** i * (1 - x) ** (n - i) for i, w in enumerate(weights))


def cst(au, al, per_side=120, spacing="cosine", te=0.0, base_faces=1, incidence=0.0,
        n1=0.5, n2=1.0, chord=1.0, origin=(0.0, 0.0)):
    """A CST aerofoil, counter-clockwise from the (upper) trailing edge.

    ``te``: base thickness (0: sharp); ``n2`` > 1 makes a cusp (both surfaces tangent).
    """
    x = _x_stations(per_side, spacing)
    c = x ** n1 * (1 - x) ** n2
    upper = np.column_stack([x, c * _bernstein(au, x) + 0.5 * te * x])
    lower = np.column_stack([x, c * _bernstein(al, x) - 0.5 * te * x])
    if np.any(upper[1:-1, 1] - lower[1:-1, 1] <= 0):
        raise ValueError("CST surfaces cross")
    if te > 0:
        base = _segment_points(lower[-1], upper[-1], base_faces)[1:]
        loop = np.vstack([upper[::-1], lower[1:], base])
    else:
        loop = np.vstack([upper[::-1], lower[1:-1]])
    loop = _rotate(loop, -incidence, (0.25, 0.0))
    return chord * loop + origin


def _bezier(control, t):
    control = np.asarray(control, float)
    n = len(control) - 1
    return sum(comb(n, i) * (t ** i * (1 - t) ** (n - i))[:, None] * control[i]
               for i in range(n + 1))


def bezier_aerofoil(upper_ctrl, lower_ctrl, per_side=120, ratios=(1 / 6, 1 / 10),
                    base_faces=1, incidence=0.0):
    """Upper and lower Bezier curves from the LE (0, 0) to the TE; spaced by arc length,
    clustered to both ends (``ratios``: LE and TE face / mid face)."""
    s = _distribution(per_side, *ratios)
    upper = _by_arc_length(lambda t: _bezier(upper_ctrl, t), 0.0, 1.0, s)
    lower = _by_arc_length(lambda t: _bezier(lower_ctrl, t), 0.0, 1.0, s)
    upper[0] = lower[0] = upper_ctrl[0]
    upper[-1], lower[-1] = upper_ctrl[-1], lower_ctrl[-1]
    if np.allclose(upper[-1], lower[-1]):
        loop = np.vstack([upper[::-1], lower[1:-1]])
    else:
        base = _segment_points(lower[-1], upper[-1], base_faces)[1:]
        loop = np.vstack([upper[::-1], lower[1:], base])
    return _rotate(loop, -incidence, (0.25, 0.0))


def _wake_node(surface_len, base_faces, te):
    if not te or base_faces % 2:
        return 0
    return (surface_len - base_faces // 2) % surface_len


CLARKY = ([0.20, 0.27, 0.22, 0.26, 0.20, 0.24], [-0.085, 0.025, 0.0, 0.0, 0.0, 0.0])
RAE = ([0.127, 0.142, 0.140, 0.190, 0.175, 0.225], [-0.128, -0.135, -0.215, -0.040, -0.120,
                                                     0.060])
THIN4 = ([0.058, 0.060, 0.062, 0.060, 0.058, 0.056], [-0.048, -0.046, -0.044, -0.046, -0.044,
                                                      -0.050])
THICK25 = ([0.33, 0.34, 0.33, 0.32, 0.31, 0.30], [-0.31, -0.32, -0.31, -0.30, -0.29, -0.28])
REFLEX = ([0.17, 0.16, 0.14, 0.10, 0.06, 0.05], [-0.12, -0.08, -0.08, -0.10, -0.12, -0.12])
CUSP = ([0.17, 0.16, 0.17, 0.16, 0.15, 0.14], [-0.12, -0.10, -0.09, -0.06, -0.04, -0.02])


def biconvex(thickness=0.06, per_side=110, incidence=0.0):
    """Circular-arc biconvex lens (sharp LE and TE), cosine spacing."""
    x = 0.5 * (1 - np.cos(np.linspace(0, np.pi, per_side + 1)))
    r = (0.25 + (thickness / 2) ** 2) / thickness
    y = np.sqrt(r ** 2 - (x - 0.5) ** 2) - (r - thickness / 2)
    y[0] = y[-1] = 0.0
    upper = np.column_stack([x, y])
    lower = np.column_stack([x, -y])
    loop = np.vstack([upper[::-1], lower[1:-1]])
    return _rotate(loop, -incidence, (0.25, 0.0))


# ------------------------------------------------------------------ multi-element
def two_element(gap=0.02, deflection=20.0, incidence=4.0):
    main = cst(*CLARKY, per_side=110)
    flap = cst(*THIN4, per_side=50) * 0.32
    flap = _rotate(flap, -deflection) + (0.92, 0.0)
    flap = _place(main, flap, (0.35, -1.0), gap)
    els = [_rotate(e, -incidence, (0.25, 0.0)) for e in (main, flap)]
    return _document([_farfield("circle", 20.0, 64)] +
                     [_curve(n, "wall", e) for n, e in zip(("main", "flap"), els)],
                     [["main", "flap"]])


def four_element(incidence=6.0):
    main = cst(*RAE, per_side=110)
    slat = cst(*REFLEX, per_side=36) * 0.14
    slat = _rotate(slat - (0.14, 0.0), 35.0) + (0.06, 0.02)
    slat = _place(main, slat, (-0.4, 1.0), 0.015)
    vane = cst(*THIN4, per_side=36) * 0.16
    vane = _rotate(vane, -20.0) + (0.93, -0.01)
    vane = _place(main, vane, (0.3, -1.0), 0.012)
    flap = cst(*CLARKY, per_side=50) * 0.28
    flap = _rotate(flap, -38.0) + (vane[:, 0].max() - 0.02, vane[:, 1].min())
    flap = _place(vane, flap, (0.3, -1.0), 0.01)
    # the flap must also keep clear of the main element
    els = [_rotate(e, -incidence, (0.25, 0.0)) for e in (slat, main, vane, flap)]
    names = ("slat", "main", "vane", "flap")
    return _document([_farfield("circle", 25.0, 72)] +
                     [_curve(n, "wall", e) for n, e in zip(names, els)],
                     [["slat", "main"], ["main", "vane"], ["vane", "flap"], ["main", "flap"]])


def tandem():
    front = cst(*THIN4, per_side=90, incidence=3.0)
    rear = cst(*CLARKY, per_side=90, incidence=-2.0, chord=0.8, origin=(1.45, -0.12))
    return _document([_farfield("box", 15.0, 64, (1.2, 0.0)), _curve("front", "wall", front),
                      _curve("rear", "wall", rear)])


def biplane():
    lower = cst(*REFLEX, per_side=90, spacing="halfcos", incidence=4.0)
    upper = cst(*REFLEX, per_side=90, spacing="halfcos", incidence=4.0, origin=(0.3, 0.75))
    return _document([_farfield("circle", 18.0, 64, (0.6, 0.4)), _curve("lower", "wall", lower),
                      _curve("upper", "wall", upper)])


# ----------------------------------------------------------------------- channels
def _chain(name_kind_points):
    return [_curve(n, k, p, False) for n, k, p in name_kind_points]


def cascade(incidence=8.0):
    """An aerofoil between two open walls (half a pitch apart), inlet and outlet."""
    x0, x1, h = -1.5, 3.0, 0.6
    f = 0.025
    lower = _segment_points((x0, -h), (x1, -h), round((x1 - x0) / f), endpoint=True)
    outlet = _segment_points((x1, -h), (x1, h), round(2 * h / 0.04), endpoint=True)
    upper = _segment_points((x1, h), (x0, h), round((x1 - x0) / f), endpoint=True)
    inlet = _segment_points((x0, h), (x0, -h), round(2 * h / 0.04), endpoint=True)
    blade = cst(*RAE, per_side=120, spacing="cosine", incidence=incidence)
    return _document(_chain([("lower", "wall", lower), ("outlet", "boundary", outlet),
                             ("upper", "wall", upper), ("inlet", "boundary", inlet)])
                     + [_curve("blade", "wall", blade)])


def diffuser():
    """Asymmetric plane diffuser: flat bottom, top wall diverging at 10 deg."""
    f = 0.03
    l_in, l_d, l_out, h = 2.0, 5.0, 5.0, 1.0
    h2 = h + l_d * math.tan(math.radians(10.0))
    bottom = _segment_points((0, 0), (l_in + l_d + l_out, 0), round((l_in + l_d + l_out) / f),
                             endpoint=True)
    xe = l_in + l_d + l_out
    outlet = _segment_points((xe, 0), (xe, h2), round(h2 / f), endpoint=True)
    top = np.vstack([
        _segment_points((xe, h2), (l_in + l_d, h2), round(l_out / (1.5 * f)), 1.0, 0.3),
        _segment_points((l_in + l_d, h2), (l_in, h), round(math.hypot(l_d, h2 - h) / f),
                        0.3, 0.3),
        _segment_points((l_in, h), (0, h), round(l_in / f), 0.3, 1.0, endpoint=True)])
    inlet = _segment_points((0, h), (0, 0), round(h / f), endpoint=True)
    return _document(_chain([("bottom", "wall", bottom), ("outlet", "boundary", outlet),
                             ("top", "wall", top), ("inlet", "boundary", inlet)]))


def t_junction():
    """Main channel along x with a side branch up; re-entrant 270-deg corners."""
    f, fc = 0.04, 0.008
    r = fc / f
    bottom = _segment_points((0, 0), (7, 0), round(7 / f), endpoint=True)
    outlet = _segment_points((7, 0), (7, 1), round(1 / f), endpoint=True)
    right = np.vstack([_segment_points((7, 1), (3.5, 1), round(3.5 / f), 1.0, r, 0.1),
                       _segment_points((3.5, 1), (3.5, 4), round(3 / f), r, 1.0, 0.1,
                                       endpoint=True)])
    branch = _segment_points((3.5, 4), (2.5, 4), round(1 / f), endpoint=True)
    left = np.vstack([_segment_points((2.5, 4), (2.5, 1), round(3 / f), 1.0, r, 0.1),
                      _segment_points((2.5, 1), (0, 1), round(2.5 / f), r, 1.0, 0.1,
                                      endpoint=True)])
    inlet = _segment_points((0, 1), (0, 0), round(1 / f), endpoint=True)
    return _document(_chain([("bottom", "wall", bottom), ("outlet", "boundary", outlet),
                             ("right", "wall", right), ("branch", "boundary", branch),
                             ("left", "wall", left), ("inlet", "boundary", inlet)]))


def _ground_channel(body_curves, x0=-4.0, x1=8.0, top=4.0, f_ground=0.05, f_far=0.25,
                    ground_refine=None):
    if ground_refine is None:
        ground = _segment_points((x0, 0), (x1, 0), round((x1 - x0) / f_ground), endpoint=True)
    else:
        a, b, fr = ground_refine
        ground = np.vstack([
            _segment_points((x0, 0), (a, 0), round((a - x0) / f_ground), 1.0, fr / f_ground, 0.3),
            _segment_points((a, 0), (b, 0), round((b - a) / fr)),
            _segment_points((b, 0), (x1, 0), round((x1 - b) / f_ground), fr / f_ground, 1.0, 0.3,
                            endpoint=True)])
    outlet = _segment_points((x1, 0), (x1, top), round(top / f_far), endpoint=True)
    lid = _segment_points((x1, top), (x0, top), round((x1 - x0) / f_far), endpoint=True)
    inlet = _segment_points((x0, top), (x0, 0), round(top / f_far), endpoint=True)
    return _chain([("ground", "wall", ground), ("outlet", "boundary", outlet),
                   ("lid", "farfield", lid), ("inlet", "boundary", inlet)]) + body_curves


def ground_effect():
    """An inverted aerofoil (race-car wing) 0.12 chord above a moving ground."""
    wing = cst(*CLARKY, per_side=110, spacing="cosine", te=0.004, base_faces=2, incidence=5.0)
    wing[:, 1] *= -1.0
    wing = wing[::-1]
    wing[:, 1] += 0.12 - wing[:, 1].min()
    return _document(_ground_channel([_curve("wing", "wall", wing)], ground_refine=(-0.3, 1.5,
                                                                                    0.012)))


def car_shape(length=1.0, height=0.28, nose_r=0.09, slant=25.0, slant_len=0.2, f=0.008):
    """Ahmed-like body: rounded nose, flat roof, slanted rear window, flat vertical base,
    flat bottom with rounded front; counter-clockwise from the base's lower corner."""
    r = nose_r
    base_top = height - slant_len * math.tan(math.radians(slant))
    # build as: base (up), slant, roof, nose arcs, bottom
    base = _segment_points((length, 0), (length, base_top), max(round(base_top / f), 4),
                           0.4, 0.4, 0.2)
    slant_seg = _segment_points((length, base_top), (length - slant_len, height),
                                round(math.hypot(slant_len, height - base_top) / f), 0.4, 1, 0.2)
    roof = _segment_points((length - slant_len, height), (r, height),
                           round((length - slant_len - r) / (1.5 * f)), 1.0, 1.0)
    th = np.linspace(np.pi / 2, np.pi, 14)[:-1]
    arc_top = np.column_stack([r + r * np.cos(th), height - r + r * np.sin(th)])
    front = _segment_points((0, height - r), (0, r), max(round((height - 2 * r) / f), 2))
    th = np.linspace(np.pi, 1.5 * np.pi, 14)[:-1]
    arc_bot = np.column_stack([r + r * np.cos(th), r + r * np.sin(th)])
    bottom = _segment_points((r, 0), (length, 0), round((length - r) / (1.5 * f)), 1.0, 0.3,
                             0.05)
    loop = np.vstack([base, slant_seg, roof, arc_top, front, arc_bot, bottom])
    return loop


def car_ground():
    car = car_shape()
    car[:, 1] += 0.05
    return _document(_ground_channel([_curve("car", "wall", car)], x0=-3.0, x1=6.0, top=3.0,
                                     ground_refine=(-0.3, 1.8, 0.015)))


def car_free():
    car = _rotate(car_shape(f=0.006), -3.0, (0.5, 0.14))
    return _document([_farfield("circle", 12.0, 64, (0.5, 0.14)), _curve("car", "wall", car)])


def bump():
    """Semicircle (radius 0.5) on a wall: 90-deg fluid corners at its feet."""
    f, fb = 0.04, 0.01
    th = np.linspace(np.pi, 0, round(np.pi * 0.5 / fb) + 1)
    arc = np.column_stack([0.5 * np.cos(th), 0.5 * np.sin(th)])
    wall = np.vstack([_segment_points((-3, 0), (-0.5, 0), round(2.5 / f), 1.0, fb / f, 0.1),
                      arc,
                      _segment_points((0.5, 0), (6, 0), round(5.5 / f), fb / f, 1.0, 0.1)[1:],
                      [[6.0, 0.0]]])
    outlet = _segment_points((6, 0), (6, 2.5), round(2.5 / 0.1), endpoint=True)
    lid = _segment_points((6, 2.5), (-3, 2.5), round(9 / 0.1), endpoint=True)
    inlet = _segment_points((-3, 2.5), (-3, 0), round(2.5 / 0.1), endpoint=True)
    return _document(_chain([("wall", "wall", wall), ("outlet", "boundary", outlet),
                             ("lid", "farfield", lid), ("inlet", "boundary", inlet)]))


def tube_bank(staggered=False):
    f = 0.05
    x0, x1, h = 0.0, 7.0, 3.0
    bottom = _segment_points((x0, 0), (x1, 0), round((x1 - x0) / f), endpoint=True)
    outlet = _segment_points((x1, 0), (x1, h), round(h / f), endpoint=True)
    top = _segment_points((x1, h), (x0, h), round((x1 - x0) / f), endpoint=True)
    inlet = _segment_points((x0, h), (x0, 0), round(h / f), endpoint=True)
    curves = _chain([("bottom", "wall", bottom), ("outlet", "boundary", outlet),
                     ("top", "wall", top), ("inlet", "boundary", inlet)])
    for i in range(3):
        for j in range(3):
            dy = 0.25 if (staggered and i % 2) else 0.0
            curves.append(_curve(f"tube{i}{j}", "wall",
                                 circle((2.0 + 1.0 * i, 0.5 + j + dy - (0.125 if staggered else 0)),
                                        0.3, 72, start=0.1 * (i + j))))
    return _document(curves)


# -------------------------------------------------------------------------- bodies
def triangle_body():
    h = math.sqrt(3) / 2
    tri = polygon([(0, -0.5), (h, 0), (0, 0.5)], 0.01)
    return _document([_farfield("circle", 15.0, 64, (0.3, 0.0)),
                      _curve("tri", "wall", _rotate(tri, 12.0, (0.3, 0)))])


def star(points=5, r_out=0.5, r_in=0.2, face=0.008):
    corners = []
    for k in range(2 * points):
        r = r_out if k % 2 == 0 else r_in
        a = np.pi / 2 + k * np.pi / points
        corners.append((r * math.cos(a), r * math.sin(a)))
    return polygon(corners, face)


def star_body():
    return _document([_farfield("box", 10.0, 64, (0.0, 0.0)), _curve("star", "wall", star())])


def lens_body():
    return _document([_farfield("box", 12.0, 64), _curve("lens", "wall",
                                                          biconvex(0.06, 110, 3.0))])


def double_wedge():
    dw = polygon([(0, 0), (0.5, -0.05), (1, 0), (0.5, 0.05)], 0.006)
    return _document([_farfield("circle", 15.0, 64), _curve("wedge", "wall",
                                                            _rotate(dw, -6.0, (0.25, 0)))])


# ------------------------------------------------------------------------- nested
def nested_rings():
    return _document([
        _curve("farfield", "farfield", circle((0, 0), 12.0, 64)),
        _curve("ring1_out", "wall", circle((0, 0), 2.0, 220)),
        _curve("ring1_in", "wall", circle((0, 0), 1.7, 200)),
        _curve("ring2_out", "wall", circle((0.15, -0.1), 1.15, 150)),
        _curve("ring2_in", "wall", circle((0.15, -0.1), 0.9, 130)),
        _curve("island", "wall", circle((0.35, 0.05), 0.35, 70))],
        [["ring1_in", "ring2_out"], ["ring2_in", "island"]])


def nested_squares():
    def sq(c, half, face, rot):
        cx, cy = c
        p = polygon([(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half),
                     (cx - half, cy + half)], face)
        return _rotate(p, rot, c)
    return _document([
        _curve("farfield", "farfield", circle((0, 0), 10.0, 64)),
        _curve("frame1_out", "wall", sq((0, 0), 1.5, 0.03, 0.0)),
        _curve("frame1_in", "wall", sq((0, 0), 1.25, 0.025, 0.0)),
        _curve("frame2_out", "wall", sq((0.1, 0.05), 0.8, 0.02, 20.0)),
        _curve("frame2_in", "wall", sq((0.1, 0.05), 0.6, 0.018, 20.0)),
        _curve("diamond", "wall", sq((0.15, 0.1), 0.22, 0.012, 45.0))],
        [["frame1_in", "frame2_out"], ["frame2_in", "diamond"]])


def _poly_dist_ok(new, others, gap):
    for o in others:
        d = np.hypot(*(new[:, None, :] - o[None, :, :]).transpose(2, 0, 1)).min()
        if d < gap:
            return False
    return True


def many_bodies(count=30, seed=7, half=4.5, gap=0.25):
    rng = np.random.default_rng(seed)
    bodies = []
    shapes = ["circle", "square", "ellipse", "triangle", "diamond"]
    tries = 0
    while len(bodies) < count and tries < 20000:
        tries += 1
        size = rng.uniform(0.2, 0.5)
        c = rng.uniform(-half + 1.0, half - 1.0, 2)
        shape = shapes[len(bodies) % len(shapes)]
        rot = rng.uniform(0, 180)
        face = size / 8
        if shape == "circle":
            p = circle(c, size / 2, 22)
        elif shape == "square":
            p = _rotate(polygon([(-size / 2, -size / 2), (size / 2, -size / 2),
                                 (size / 2, size / 2), (-size / 2, size / 2)], face), rot) + c
        elif shape == "ellipse":
            t = 2 * np.pi * np.arange(26) / 26
            p = _rotate(np.column_stack([size / 2 * np.cos(t), size / 6 * np.sin(t)]), rot) + c
        elif shape == "triangle":
            p = _rotate(polygon([(-size / 2, -size / 2), (size / 2, -size / 2), (0, size / 2)],
                                face), rot) + c
        else:
            p = _rotate(polygon([(0, -size / 2), (size / 3, 0), (0, size / 2), (-size / 3, 0)],
                                face), rot) + c
        if _poly_dist_ok(p, bodies, gap):
            bodies.append(p)
    far = _segment_points
    box = np.vstack([far((-half, -half), (half, -half), 40), far((half, -half), (half, half), 40),
                     far((half, half), (-half, half), 40), far((-half, half), (-half, -half), 40)])
    return _document([_curve("farfield", "farfield", box)] +
                     [_curve(f"b{k}", "wall", p) for k, p in enumerate(bodies)])


def many_circles(count=40, seed=11):
    rng = np.random.default_rng(seed)
    bodies = []
    while len(bodies) < count:
        r = rng.uniform(0.04, 0.12)
        c = rng.uniform(-1.6, 1.6, 2)
        p = circle(c, r, max(16, round(2 * np.pi * r / 0.02)), start=rng.uniform(0, 1))
        if _poly_dist_ok(p, bodies, 0.06):
            bodies.append(p)
    return _document([_curve("farfield", "farfield", circle((0, 0), 6.0, 64))] +
                     [_curve(f"c{k}", "wall", p) for k, p in enumerate(bodies)])


# ---------------------------------------------------------------------------- cases
def _foil(surface, farfield, radius, n_far, with_wake, te=0.0, base_faces=1):
    return aerofoil_case(surface, farfield, radius, n_far, with_wake,
                         _wake_node(len(surface), base_faces, te))


def extra_cases() -> list[tuple[str, dict]]:
    """The named documents of this set, isotropic (no ``layers``), in a fixed order."""
    out: list[tuple[str, dict]] = []

    def add(name: str, doc: dict) -> None:
        out.append((name, doc))

    # name: (shape, points per side, spacing, base thickness, base faces, incidence,
    #        far field, its radius, its points, wake, CST exponent n2 (above 1: a cusp))
    foils = {
        "cst-clarky-cos-blunt1-a5": (CLARKY, 120, "cosine", 0.003, 1, 5.0,
                                     "circle", 20, 64, False, 1.0),
        "cst-rae-halfcos-sharp-wake-a2": (RAE, 130, "halfcos", 0.0, 1, 2.0,
                                          "circle", 15, 64, True, 1.0),
        "cst-thin4-cos-sharp-am5": (THIN4, 120, "cosine", 0.0, 1, -5.0,
                                    "circle", 25, 72, False, 1.0),
        "cst-thick25-cos-blunt3-a0": (THICK25, 120, "cosine", 0.012, 3, 0.0,
                                      "box", 12, 64, False, 1.0),
        "cst-reflex-halfcos-sharp-a3": (REFLEX, 120, "halfcos", 0.0, 1, 3.0,
                                        "circle", 20, 64, False, 1.0),
        "cst-cusp-cos-a8": (CUSP, 130, "cosine", 0.0, 1, 8.0, "circle", 20, 64, False, 1.5),
        "cst-cusp-halfcos-wake-a0": (CUSP, 130, "halfcos", 0.0, 1, 0.0,
                                     "box", 12, 64, True, 1.5),
        "cst-thick25-tecos-cusp-a12": (THICK25, 120, "halfcos-te", 0.0, 1, 12.0,
                                       "circle", 20, 64, False, 2.0),
        "cst-rae-cos-blunt2-wake-am2": (RAE, 120, "cosine", 0.005, 2, -2.0,
                                        "circle", 20, 64, True, 1.0),
        "cst-thin4-tecos-blunt1-wake-a18": (THIN4, 110, "halfcos-te", 0.002, 1, 18.0,
                                            "box", 15, 64, True, 1.0),
    }
    for name, (shape, per, sp, te, bf, a, ff, rad, nf, wk, n2) in foils.items():
        surf = cst(shape[0], shape[1], per, sp, te, bf, a, n2=n2)
        add(name, _foil(surf, ff, rad, nf, wk, te, bf))
    bz_sym = bezier_aerofoil([(0, 0), (0, 0.05), (0.35, 0.09), (0.75, 0.04), (1, 0)],
                             [(0, 0), (0, -0.05), (0.35, -0.09), (0.75, -0.04), (1, 0)],
                             120, incidence=15.0)
    add("bezier-sym-sharp-a15", _foil(bz_sym, "circle", 20, 64, False))
    bz_c = bezier_aerofoil([(0, 0), (0, 0.06), (0.3, 0.13), (0.7, 0.07), (1, 0.003)],
                           [(0, 0), (0, -0.04), (0.3, -0.03), (0.7, 0.02), (1, -0.003)],
                           120, base_faces=2, incidence=10.0)
    add("bezier-camber-blunt2-wake-a10", _foil(bz_c, "box", 15, 64, True, 0.006, 2))
    add("lens-biconvex6-a3", lens_body())
    add("double-wedge-am6", double_wedge())
    add("two-element-clarky-flap20", two_element())
    add("four-element-a6", four_element())
    add("tandem-foils", tandem())
    add("biplane-reflex", biplane())
    add("cascade-rae-a8", cascade())
    add("diffuser-10deg", diffuser())
    add("t-junction", t_junction())
    add("ground-effect-wing", ground_effect())
    add("bump-semicircle", bump())
    add("car-over-ground", car_ground())
    add("car-free-am3", car_free())
    add("tube-bank-inline", tube_bank())
    add("tube-bank-staggered", tube_bank(True))
    add("triangle-a12", triangle_body())
    add("star5", star_body())
    add("nested-rings-3", nested_rings())
    add("nested-squares-3", nested_squares())
    add("swarm-30-bodies", many_bodies())
    add("swarm-40-circles", many_circles())
    names = [n for n, _ in out]
    assert len(set(names)) == len(names)
    return out
