"""Stretched layers that end at convex corners, where their string splits (turn > 60 degrees).

The column beside such a corner stood at the layer's full height: its side, a ladder of nodes
as finely spaced as the first cells, faced the corner node and the isotropic nodes near its
top, and where one's fan of cells handed over to the other's a cell reached 126-131 degrees
(the quality sweep's worst layered runs: sharp trailing edges of 11-12 degrees, square
corners). The layer now thins towards the corner and the corner's fan to the column is held.
"""

from __future__ import annotations

import numpy as np
import pytest

import mesher_core as mc
from bench._sweep_geometries import sweep_cases, with_layers
from mesher_core._geometry import load_geometry
from mesher_core._initial import initial_triangulation
from mesher_core.wedges import build_strings

from test_frod import assert_conforming

_CASES = dict(sweep_cases())

#: (sweep case, aspect ratio): the largest angles were 126.5-131.4 degrees.
CORNER_RUNS = [("naca6409-uniform-sharp", 10.0), ("naca6409-uniform-sharp", 1000.0),
               ("double-wedge-am6", 1000.0), ("nested-squares-3", 10.0),
               ("nested-squares-3", 1000.0)]


@pytest.mark.parametrize("name, aspect", CORNER_RUNS,
                         ids=[f"{n}-ar{a:g}" for n, a in CORNER_RUNS])
def test_layers_ending_at_convex_corners_leave_no_obtuse_cell(name, aspect):
    geometry = mc.load_geometry(with_layers(_CASES[name], max_aspect_ratio=aspect))
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    cells = mc.cell_quality(mesh)
    assert cells["max_angle"].max() <= 120.0
    # the thinning takes the outer rows off: the first cells keep the wall's aspect ratio
    first = mesh.cell_data["layer"] == 0
    assert cells["aspect_ratio"][first].max() >= 0.9 * aspect


def test_strings_split_at_corners_know_their_corner_ends():
    square = [[-0.5, -0.5], [-0.5, 0.5], [0.5, 0.5], [0.5, -0.5]]      # clockwise
    t = np.linspace(0.0, -2.0 * np.pi, 40, endpoint=False)                # clockwise
    disc = np.column_stack([3.0 + 0.5 * np.cos(t), 0.5 * np.sin(t)]).tolist()
    sides = [np.linspace(a, b, 5, endpoint=False) for a, b in
             zip(square, square[1:] + square[:1])]
    geometry = load_geometry({
        "format": "frod.geometry/1",
        "curves": [{"name": "far", "kind": "farfield",
                    "points": [[-9, -9], [9, -9], [9, 9], [-9, 9]]},
                   {"name": "square", "kind": "wall",
                    "points": np.concatenate(sides).tolist()},
                   {"name": "disc", "kind": "wall", "points": disc}],
        "layers": {"thickness": 0.05, "max_aspect_ratio": 10}})
    tri, graph = initial_triangulation(geometry)
    strings = build_strings(geometry, graph, tri.triangles())
    names = [geometry.curves[int(s.curves[0])].name for s in strings]
    assert sorted(names) == ["disc", "square", "square", "square", "square"]
    for s, name in zip(strings, names):
        # the square's pieces run corner to corner; the disc's string has no end
        assert s.corner_ends == ((True, True) if name == "square" else (False, False))
        assert s.closed == (name == "disc")
