"""The robustness sweep of ``bench/quality.py`` as a regression test: 66 generated geometries
(NACA, CST and Bezier sections sharp, blunt and cusped, Joukowski and Karman-Trefftz aerofoils,
high-lift and other multi-element sets, channels, blunt bodies, nested islands, swarms of
bodies), isotropic and with layers at aspect ratios 10 and 1000, each conforming and within an
angle bound a few degrees above what it measured (isotropic 118.2 at worst since face nodes look
straight off their faces for the fluid's reach, 132.1 before; layered 127.8 since layers end
gently at split corners and the seam breaks co-circular ties by the largest angle, 131.4
before; Triangle ``pq30YY`` reaches 148.5 on the same isotropic set).
"""

from __future__ import annotations

import numpy as np
import pytest

import mesher_core as mc
from bench._sweep_geometries import has_walls, sweep_cases, with_layers
from bench.quality import Boundary, check_mesh

#: Largest angle allowed anywhere (degrees), isotropic and layered.
ISOTROPIC_MAX_ANGLE = 122.0
LAYERED_MAX_ANGLE = 130.0

_CASES = dict(sweep_cases())
_RUNS = [(name, "iso") for name in _CASES] + [
    (name, setting) for name in _CASES if has_walls(_CASES[name])
    for setting in ("ar10", "ar1000")]


@pytest.mark.parametrize("name, setting", _RUNS, ids=[f"{n}-{s}" for n, s in _RUNS])
def test_sweep_case_conforms_within_its_angle_bound(name, setting):
    document = _CASES[name]
    if setting != "iso":
        document = with_layers(document, max_aspect_ratio=float(setting[2:]))
    geometry = mc.load_geometry(document)
    mesh = mc.generate(geometry)
    # the sweep's own NumPy checks against the document: edges, orientation, segments, area
    checks = check_mesh(mesh.points, mesh.triangles, Boundary(document))
    assert checks["conforming"], checks
    largest = mc.cell_quality(mesh)["max_angle"]
    if setting == "iso":
        assert largest.max() <= ISOTROPIC_MAX_ANGLE
        return
    assert largest.max() <= LAYERED_MAX_ANGLE
    layer = mesh.cell_data["layer"]
    # every wall carries a layer: some of its faces have a layer cell on them
    for curve in geometry.curves:
        if curve.kind != "wall":
            continue
        edges = mesh.boundary_edges[curve.name]
        on_wall = np.isin(mesh.triangles, np.unique(edges)).sum(axis=1) >= 2
        assert (layer[on_wall] >= 0).any(), f"{curve.name} has no layer cell"
