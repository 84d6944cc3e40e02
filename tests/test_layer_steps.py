"""Stretched layers that step down a row where they thin, in the narrow gaps of multi-element
sets (the main element's lower layer above a vane).

At a step, the reopened outermost wedge beside the taller column and the front node below it
are nearly co-circular (the node's altitude is about half the wedge's width). Delaunay is all
but indifferent to their diagonal, but one of the two puts the node opposite the taller
column's side, one row high: 130 degrees at the step's corner, which neither closing rows nor
relief could take back (the quality sweep's worst layered runs, four-element-a6 at aspect
ratios 10 and 1000). The seam's flips no longer make such a cell, and where a later
re-triangulation broke the tie the wrong way, a final flip takes it back.

Where the columns beside a clustered cusped trailing edge step up one row each from the
corner, the taller column's side, the lower one's top and a front node were near co-circular
too, and Delaunay kept the diagonal that left 111.6-112.5 degrees at the side's top: the final
tie flips look along the whole seam, not only around the cells above the closing angle.
"""

from __future__ import annotations

import numpy as np
import pytest

import mesher_core as mc
from bench._sweep_geometries import sweep_cases, with_layers
from mesher_core.kernel._cdt_cy import Triangulation

from test_frod import assert_conforming

_CASES = dict(sweep_cases())
#: Where the main element's lower layer steps down in the gap above the vane.
GAP_BOX = ((0.90, 0.94), (-0.076, -0.069))


def _mesh(aspect: float):
    geometry = mc.load_geometry(with_layers(_CASES["four-element-a6"],
                                            max_aspect_ratio=aspect))
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    return mesh, mc.cell_quality(mesh)["max_angle"]


def test_layer_stepping_down_in_a_gap_leaves_no_obtuse_cell_at_ar10():
    # 129.7 degrees before, at the step
    mesh, largest = _mesh(10.0)
    assert largest.max() <= 120.0


def test_layer_stepping_down_in_a_gap_leaves_no_obtuse_cell_at_ar1000():
    # 130.0 degrees before, at the step (the mesh's worst cell, in the vane/flap gap, is
    # test_layer_gaps.py's)
    mesh, largest = _mesh(1000.0)
    centres = np.asarray(mesh.points)[np.asarray(mesh.triangles)].mean(axis=1)
    (x0, x1), (y0, y1) = GAP_BOX
    gap = ((centres[:, 0] > x0) & (centres[:, 0] < x1)
           & (centres[:, 1] > y0) & (centres[:, 1] < y1))
    assert gap.sum() > 100
    assert largest[gap].max() <= 120.5


#: (sweep case at AR 1000): clustered cusped trailing edges, 111.6 and 112.5 degrees before.
CUSP_STEP_CASES = ["joukowski-t15-c0-clustered", "karman-trefftz-tau4-c2-clustered-a12"]


@pytest.mark.parametrize("name", CUSP_STEP_CASES)
def test_layer_stepping_up_from_a_cusp_leaves_no_tie_broken_the_flat_way(name):
    geometry = mc.load_geometry(with_layers(_CASES[name], max_aspect_ratio=1000.0))
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    assert mc.cell_quality(mesh)["max_angle"].max() <= 106.0
    assert mesh.info["tie_flips"] > 0


# Four nearly co-circular corners (a step's reopened wedge corner, its neighbours and the front
# node below, from four-element-a6 at AR 1000), in a frame that keeps them inside the hull.
_TIE = np.array([[0.91691547, -0.07081898], [0.91688737, -0.07126205],
                 [0.92062164, -0.07481953], [0.92334518, -0.07364313],
                 [0.9, -0.09], [0.95, -0.09], [0.95, -0.06], [0.9, -0.06]])


def _angles(points, triangles):
    p = points[triangles]
    out = np.empty(triangles.shape)
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        w = p[:, (k + 2) % 3] - p[:, k]
        out[:, k] = np.degrees(np.arctan2(np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]),
                                          (u * w).sum(axis=1)))
    return out


def test_flip_ties_takes_the_diagonal_with_the_smaller_largest_angle():
    tri = Triangulation()
    tri.insert_points(_TIE, spatial_sort=False)
    quad = lambda t: t[np.isin(t, [0, 1, 2, 3]).all(axis=1)]
    before = _angles(_TIE, quad(tri.triangles())).max()
    assert before > 125.0                       # Delaunay took the flat diagonal 0-2
    assert tri.flip_ties(np.arange(len(_TIE)), 5.0) == 1
    assert _angles(_TIE, quad(tri.triangles())).max() < 115.0
    assert tri.check()
    # outside the tie band nothing flips, however much the largest angle would gain
    again = Triangulation()
    again.insert_points(_TIE, spatial_sort=False)
    assert again.flip_ties(np.arange(len(_TIE)), 2.0) == 0


@pytest.mark.parametrize("max_angle, flat", [(180.0, True), (120.0, False)])
def test_reopen_leaves_out_flips_that_make_an_obtuse_cell(max_angle, flat):
    tri = Triangulation()
    tri.insert_points(_TIE, spatial_sort=False)
    tri.flip_ties(np.arange(len(_TIE)), 5.0)      # the good diagonal 1-3, not Delaunay
    ids = tri.triangle_ids()
    tri.protect(ids)
    tri.reopen(ids, max_angle)
    largest = _angles(_TIE, tri.triangles()[np.isin(tri.triangles(), [0, 1, 2, 3]).all(axis=1)])
    assert (largest.max() > 125.0) == flat
    assert tri.check()
