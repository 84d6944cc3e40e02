"""Layered meshes in narrow gaps between bodies, where the layers of two bodies thin and step
down a row beside each other and the isotropic cells between them are squeezed.

- Once the outermost wedges are reopened, a closing node may no longer see a wedge face under
  more than the closing angle (``FrontalRows.layers_sealed``): at a step in the vane/flap gap
  of four-element-a6 such a node took the reopened wedge under it and left 127.8 degrees on
  the protected row below.
- Last, around every cell above ``FLIP_ANGLE`` what closing rows, relief and smoothing left is
  flipped (any flip that lowers the larger of its two cells' largest angles), which only ever
  lowers the mesh's largest angle.
"""

from __future__ import annotations

import numpy as np
import pytest

import mesher_core as mc
from bench._sweep_geometries import sweep_cases, with_layers
from mesher_core._frod import FLIP_ANGLE
from mesher_core.kernel._cdt_cy import Triangulation

from test_frod import assert_conforming
from test_layer_steps import _angles

_CASES = dict(sweep_cases())


@pytest.mark.parametrize("case, aspect, bound", [
    # 127.84 before, in the vane/flap gap at the vane's trailing edge
    ("four-element-a6", 1000.0, 120.0),
    # 121.59 before, in the slat/main gap
    ("highlift-gap0.01-flap30-a8", 10.0, 118.0),
    # 117.89 before, in the 0.014 gap between a ring and the island in its hole
    ("ring-island-gap0.014", 10.0, 100.0),
])
def test_layers_in_narrow_gaps_leave_no_cell_above_the_bound(case, aspect, bound):
    geometry = mc.load_geometry(with_layers(_CASES[case], max_aspect_ratio=aspect))
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    assert mc.cell_quality(mesh)["max_angle"].max() <= bound


def _largest_angles(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    return _angles(points, triangles).max(axis=1)


# A Delaunay quad far from co-circular whose diagonal still leaves a 149-degree cell: the
# angles facing the edge 0-1 are 149 (at node 2) and 20 degrees (at node 3), 169 in all, so
# Delaunay keeps it; the other diagonal halves the 149-degree corner (95 degrees at most).
# The frame's corners keep the four inside the hull.
_FLAT = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 0.27], [0.0, -1.0 / np.tan(np.radians(10.0))],
                  [-20.0, -20.0], [20.0, -20.0], [20.0, 20.0], [-20.0, 20.0]])


def _quad(triangles: np.ndarray) -> np.ndarray:
    return triangles[np.isin(triangles, [0, 1, 2, 3]).all(axis=1)]


def test_a_flip_band_of_180_degrees_lowers_a_flat_delaunay_quad():
    tri = Triangulation()
    tri.insert_points(_FLAT, spatial_sort=False)
    assert _largest_angles(_FLAT, _quad(tri.triangles())).max() > 145.0
    # 11 degrees off co-circular: outside the seam's tie band
    assert tri.flip_ties(np.arange(4), 5.0) == 0
    assert tri.flip_ties(np.arange(4), 180.0) == 1
    assert _largest_angles(_FLAT, _quad(tri.triangles())).max() < 100.0
    assert tri.check()


def test_a_wide_flip_band_leaves_protected_cells_alone():
    tri = Triangulation()
    tri.insert_points(_FLAT, spatial_sort=False)
    tri.protect(tri.triangle_ids())
    assert tri.flip_ties(np.arange(4), 180.0) == 0
    assert _largest_angles(_FLAT, _quad(tri.triangles())).max() > 145.0


def _gainful_flips(mesh, geometry) -> list[tuple[float, float]]:
    """(before, after) of each interior edge of the mesh, between two unprotected cells and
    no boundary segment, one of whose cells is above FLIP_ANGLE and whose flip (in a convex
    quad) would lower the larger of the two cells' largest angles."""
    points, triangles = np.asarray(mesh.points), np.asarray(mesh.triangles)
    protected = np.asarray(mesh.cell_data["protected"]) != 0
    segments = {tuple(sorted(map(int, s))) for s in geometry.boundary_graph().segments}
    largest = _largest_angles(points, triangles)
    owner: dict[tuple[int, int], tuple[int, int]] = {}
    found = []
    for t, cell in enumerate(triangles):
        for k in range(3):
            a, b, p = int(cell[(k + 1) % 3]), int(cell[(k + 2) % 3]), int(cell[k])
            key = (min(a, b), max(a, b))
            if key not in owner:
                owner[key] = (t, p)
                continue
            u, w = owner[key]
            if (protected[t] or protected[u] or key in segments
                    or max(largest[t], largest[u]) <= FLIP_ANGLE):
                continue
            quad = np.array([[p, a, w], [p, w, b]])
            u_side = points[quad[:, 1]] - points[quad[:, 0]]
            w_side = points[quad[:, 2]] - points[quad[:, 0]]
            area = u_side[:, 0] * w_side[:, 1] - u_side[:, 1] * w_side[:, 0]
            if (area <= 0).any():           # not convex: no flip
                continue
            before = max(largest[t], largest[u])
            after = _largest_angles(points, quad).max()
            if after < before - 1e-9:
                found.append((float(before), float(after)))
    return found


def test_no_flip_is_left_that_would_lower_a_cell_above_the_flip_angle():
    geometry = mc.load_geometry(with_layers(_CASES["four-element-a6"], max_aspect_ratio=1000.0))
    mesh = mc.generate(geometry)
    assert mesh.info["tie_flips"] > 0
    assert _gainful_flips(mesh, geometry) == []
