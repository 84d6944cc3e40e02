"""Stretched layers that end at convex corners, where their string splits (turn > 60 degrees),
and at sharp concave ones (turn 53-80 degrees).

The column beside such a corner stood at the layer's full height: its side, a ladder of nodes
as finely spaced as the first cells, faced the corner node and the isotropic nodes near its
top, and where one's fan of cells handed over to the other's a cell reached 126-131 degrees
(the quality sweep's worst layered runs: sharp trailing edges of 11-12 degrees, square
corners). The layer now thins towards the corner and the corner's fan to the column is held.

At a concave corner the column grown along the bisector leaned by half the turn from both
faces' normals, and its first cells, as thin as the wall's, kept a corner of 90 + turn / 2
degrees (a blunt base with its wake, a star's notches: 124.8-125.7). Those strings now split
there too, with the same cap and fans.

The end of an open wall where it meets an inlet or an outlet grows no column either, and the
column beside it stood at full height, its ladder fanned to the end node beside the other
boundary's coarser nodes (122.7 degrees on channel-bump-ns): it gets the same cap and fan.
"""

from __future__ import annotations

import numpy as np
import pytest

import mesher_core as mc
from bench._sweep_geometries import sweep_cases, with_layers
from mesher_core._geometry import load_geometry
from mesher_core._initial import initial_triangulation
from mesher_core.wedges import build_strings
from mesher_core.wedges._strings import CONCAVE_CORNER_TURNS

from test_frod import assert_conforming

_CASES = dict(sweep_cases())

#: (sweep case, aspect ratio): the largest angles were 126.5-131.4 degrees.
CORNER_RUNS = [("naca6409-uniform-sharp", 10.0), ("naca6409-uniform-sharp", 1000.0),
               ("double-wedge-am6", 1000.0), ("nested-squares-3", 10.0),
               ("nested-squares-3", 1000.0)]


@pytest.mark.parametrize("name, aspect", CORNER_RUNS,
                         ids=[f"{n}-ar{a:g}" for n, a in CORNER_RUNS])
def test_layers_ending_at_convex_corners_leave_no_obtuse_cell(name, aspect):
    _assert_largest_angle_and_first_cells(name, aspect, 120.0)


def _assert_largest_angle_and_first_cells(name: str, aspect: float, bound: float) -> None:
    geometry = mc.load_geometry(with_layers(_CASES[name], max_aspect_ratio=aspect))
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    cells = mc.cell_quality(mesh)
    assert cells["max_angle"].max() <= bound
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


#: (sweep case, aspect ratio): concave corners of 108-110 degrees, where the largest angles
#: were 125.7, 119.9 and 124.8 degrees.
CONCAVE_RUNS = [("cst-thin4-tecos-blunt1-wake-a18", 1000.0), ("star5", 10.0),
                ("star5", 1000.0)]


@pytest.mark.parametrize("name, aspect", CONCAVE_RUNS,
                         ids=[f"{n}-ar{a:g}" for n, a in CONCAVE_RUNS])
def test_layers_split_at_sharp_concave_corners_leave_no_obtuse_cell(name, aspect):
    _assert_largest_angle_and_first_cells(name, aspect, 115.0)


def _star_strings(inner_radius: float):
    """The strings of a five-pointed star (clockwise, five nodes a side) with layers, and the
    turn at its notches (degrees)."""
    angles = np.pi / 2 - np.arange(10) * np.pi / 5            # clockwise
    radii = np.where(np.arange(10) % 2 == 0, 1.0, inner_radius)
    tips = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
    arriving, leaving = tips[1] - tips[0], tips[2] - tips[1]
    cross = arriving[0] * leaving[1] - arriving[1] * leaving[0]
    notch_turn = np.degrees(np.arctan2(cross, arriving @ leaving))
    sides = [np.linspace(a, b, 5, endpoint=False) for a, b in zip(tips, np.roll(tips, -1, 0))]
    geometry = load_geometry({
        "format": "frod.geometry/1",
        "curves": [{"name": "far", "kind": "farfield",
                    "points": [[-9, -9], [9, -9], [9, 9], [-9, 9]]},
                   {"name": "star", "kind": "wall", "points": np.concatenate(sides).tolist()}],
        "layers": {"thickness": 0.02, "max_aspect_ratio": 10}})
    tri, graph = initial_triangulation(geometry)
    return build_strings(geometry, graph, tri.triangles()), notch_turn


@pytest.mark.parametrize("inner_radius, notch_turn, pieces",
                         [(0.55, 47.6, 5), (0.45, 62.8, 10), (0.35, 76.0, 10),
                          (0.31580660596488874, 80.0, 5), (0.25, 87.1, 5)])
def test_strings_split_at_concave_corners_within_the_turns(inner_radius, notch_turn, pieces):
    # every tip turns convexly by over 60 degrees: the notches split only within the turns
    # (not at 80, where the column along the bisector would have had a 130-degree corner, the
    # most a quad of wedges may have, and was not built: the layer stepped down there)
    strings, turn = _star_strings(inner_radius)
    assert turn == pytest.approx(notch_turn, abs=0.1)
    least, most = CONCAVE_CORNER_TURNS
    assert (least + 1e-6 < turn < most - 1e-6) == (pieces == 10)
    assert len(strings) == pieces
    assert all(s.corner_ends == (True, True) and not s.closed for s in strings)
    assert sum(len(s.nodes) - 1 for s in strings) == 50      # every face in one string


#: (document, aspect ratio, largest angle before): open walls chained to inlets and outlets.
CHANNEL_END_RUNS = [("channel-bump-ns", 50.0, 122.7), ("tube-bank-inline", 10.0, 119.9),
                    ("diffuser-10deg", 10.0, 109.5), ("cascade-rae-a8", 1000.0, 115.3)]


@pytest.mark.parametrize("name, aspect, before", CHANNEL_END_RUNS,
                         ids=[f"{n}-ar{a:g}" for n, a, _ in CHANNEL_END_RUNS])
def test_layers_meet_inlets_and_outlets_without_slivers(name, aspect, before, request):
    """An open wall's end node, where it meets an inlet or an outlet, grows no column; the
    column beside it stood at the layer's full height, and the end node's fan to that
    column's ladder met the boundary's coarser nodes in slivers. It is capped like a corner's
    now, its fan held."""
    if name in _CASES:
        document = with_layers(_CASES[name], max_aspect_ratio=aspect)
    else:
        shared_dir = request.getfixturevalue("shared_dir")
        document = (shared_dir / "geometries" / f"{name}.json").read_text()
    geometry = load_geometry(document)
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    largest = mc.cell_quality(mesh)["max_angle"]
    assert largest.max() <= min(112.0, before - 4.0)
    # the cells at the walls' ends, where they meet the other boundaries
    ends = []
    for curve in geometry.curves:
        if curve.kind == "wall" and not curve.closed:
            ends += [curve.points[0], curve.points[-1]]
    corners = np.asarray(mesh.points)[np.asarray(mesh.triangles)]
    at_end = np.zeros(len(corners), dtype=bool)
    for end in ends:
        at_end |= (np.abs(corners - end).max(axis=2) < 1e-12).any(axis=1)
    assert at_end.sum() >= 2 * len(ends)
    assert largest[at_end].max() <= 108.0
    # the layer still reaches the second wall node from each end with stretched cells
    assert (np.asarray(mesh.cell_data["layer"])[at_end] >= 0).any()
