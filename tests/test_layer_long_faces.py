"""Layers whose outermost face is far longer than the spacing beside it.

A wake whose first face is much coarser than the trailing edge it starts from (here 40 times)
is common in users' documents. Its layers stand on that face, and the trailing edge's column
stops low (the aerofoil's faces beside it are 40 times finer, so its cells would soon be taller
than wide), so the last quad over the face ends there, while the column at the face's other
end goes on up a row or two: a ladder of nodes at the end of a 0.01-long flat edge, with the
trailing edge's fine isotropic nodes close above. The cells on that edge and beside the ladder
were flat, their circumcentres inside the layer where no closing row reaches: 125.2 degrees at
AR 100 and 134.5 at AR 1000 (130 before the flat limit of long wedge faces, 701dfb4).

The ladder is now joined to the top of the lower column by protected triangles (the step fans
of ``wedges._builder``), which are never reopened, and a wedge that is never reopened gets the
boundary faces' 120-degree flat limit in the frontal rows: 119.8 at AR 100, 117.5 at AR 1000.
"""

from __future__ import annotations

import numpy as np
import pytest

import mesher_core as mc
from bench._sweep_geometries import _curve, aerofoil_case, naca, wake, with_layers

from test_frod import assert_conforming


def _coarse_wake_document(aspect: float, curved: bool = False, code: str = "0012",
                          spacing: str = "cosine", first_face: float = 0.01) -> dict:
    """A NACA section (100 faces a side) whose wake starts with a face of ``first_face``,
    growing by 1.1, under layers 0.05 thick."""
    surface = naca(code, per_side=100, spacing=spacing)
    line = wake(surface[0], 0.0, first_face=first_face, growth=1.1, max_face=0.5, length=5.0)
    if curved:  # bending upwards, as a wake behind an aerofoil at incidence is often drawn
        line[:, 1] += 0.05 * (line[:, 0] - line[0, 0]) ** 2
    document = aerofoil_case(surface, radius=15.0)
    document["curves"].append(_curve("wake", "wake", line, closed=False))
    return with_layers(document, thickness=0.05, max_aspect_ratio=aspect)


def _largest_angle(document: dict) -> float:
    geometry = mc.load_geometry(document)
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    return float(mc.cell_quality(mesh)["max_angle"].max())


@pytest.mark.parametrize("curved", [False, True], ids=["straight", "curved"])
@pytest.mark.parametrize("aspect", [100.0, 1000.0])
def test_coarse_wake_start_leaves_no_flat_cell_on_the_layer(aspect: float, curved: bool):
    document = _coarse_wake_document(aspect, curved)
    surface = np.asarray(document["curves"][1]["points"])
    trailing_faces = np.hypot(*(surface[[1, -1]] - surface[0]).T)
    assert 0.01 / trailing_faces.max() > 30  # the jump this is about
    geometry = mc.load_geometry(document)
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    largest = mc.cell_quality(mesh)["max_angle"]
    # before: 125.2 (AR 100) and 134.5 (AR 1000), straight or curved; now 119.8 and 117.5
    assert largest.max() <= 122.0
    # the layers still cover the wake: stretched cells on both sides of its first faces
    centres = np.asarray(mesh.points)[np.asarray(mesh.triangles)].mean(axis=1)
    layer = np.asarray(mesh.cell_data["layer"])
    near_start = (centres[:, 0] > 1.0) & (centres[:, 0] < 1.1)
    for side in (centres[:, 1] > 0, centres[:, 1] < 0):
        assert (layer[near_start & side] >= 0).sum() > 50


def test_relief_never_trades_a_flat_cell_for_a_flatter_one():
    """Relief (``frontal._relief``) judges a trial position by the largest angle around the
    node first and only then by the summed squared excess: by the sum alone, a move that left
    one cell flatter than the worst it started from but its neighbours better was kept, and
    beside a wake whose first face is 20x the trailing edge's faces (AR 100) the smoothing
    could not take that back: 116.96 degrees before, 109.74 now."""
    assert _largest_angle(_coarse_wake_document(100.0, first_face=0.005)) <= 113.0


def test_free_node_crowding_a_layer_columns_top_is_removed():
    """A front node crowded against the top of the trailing edge's layer column (a NACA 4412
    on strongly clustered faces, a wake 20x them, AR 100) made a cell of 160 degrees whose
    circumcentre lies in the layer, so closing rows and relief could not open it; it is
    removed before relief (``at_wedges_above`` of ``remove_flat_corners``): 140.17 degrees
    before, 119.10 now."""
    document = _coarse_wake_document(100.0, code="4412", spacing="strong", first_face=0.02)
    assert _largest_angle(document) <= 125.0
