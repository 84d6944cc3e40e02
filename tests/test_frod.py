"""The isotropic Frontal Delaunay Method on the shared geometries: the paper's claims."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import mesher_core as mc
from mesher_core._quality import frod_bounds
from mesher_core.background import _background, build_background
from mesher_core.frontal import CLOSE_ANGLE

EULER = ["naca0012-euler", "three-element-euler", "square-hole"]
AEROFOILS = ["naca0012-euler", "three-element-euler"]


@pytest.fixture(scope="module")
def geometries(shared_dir):
    return {p.stem: mc.load_geometry(p) for p in sorted((shared_dir / "geometries").glob("*.json"))}


def _with(geometry, **changes):
    return dataclasses.replace(geometry, **changes)


def _point_in_loops(points: np.ndarray, loops: list[np.ndarray]) -> np.ndarray:
    """Even-odd inside test of many points against closed loops (vectorised ray casting)."""
    inside = np.zeros(len(points), dtype=bool)
    x, y = points[:, 0][:, None], points[:, 1][:, None]
    for loop in loops:
        a = loop
        b = np.roll(loop, -1, axis=0)
        crosses = ((a[:, 1] > y) != (b[:, 1] > y))
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        inside ^= (np.sum(crosses & (x < xi), axis=1) % 2).astype(bool)
    return inside


def _loops(geometry) -> list[np.ndarray]:
    """The closed loops of the fluid's boundary, as coordinate arrays (chains joined)."""
    graph = geometry.boundary_graph()
    nxt = {}
    for (a, b), loop in zip(graph.segments, graph.loop_segment):
        if loop:
            nxt[int(a)] = int(b)
    loops, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        ring, node = [], start
        while node not in seen:
            seen.add(node)
            ring.append(node)
            node = nxt[node]
        loops.append(graph.points[ring])
    return loops


def assert_conforming(mesh: mc.Mesh, geometry) -> None:
    graph = geometry.boundary_graph()
    n_boundary = len(graph.points)
    # boundary nodes are the user's, unchanged, first
    np.testing.assert_array_equal(mesh.points[:n_boundary], graph.points)
    # every boundary segment is a mesh edge
    tri = mesh.triangles
    edges = {tuple(sorted(e)) for t in tri.tolist() for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
    for a, b in graph.segments.tolist():
        assert tuple(sorted((a, b))) in edges, f"segment {a}-{b} missing"
    # no node added on a boundary segment
    new = mesh.points[n_boundary:]
    if len(new):
        a = graph.points[graph.segments[:, 0]]
        b = graph.points[graph.segments[:, 1]]
        for chunk in np.array_split(new, max(1, len(new) // 2000)):
            ab = b - a
            t = np.clip(((chunk[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
            d = np.linalg.norm(chunk[:, None, :] - (a + t[..., None] * ab), axis=-1)
            assert d.min() > 0
    # every node is a corner of some triangle (nodes the wedge builder took out are gone)
    assert np.bincount(tri.ravel(), minlength=mesh.n_points).min() > 0
    # all counter-clockwise, inside the fluid, areas add up
    areas = mesh.areas()
    assert areas.min() > 0
    centroids = mesh.points[tri].mean(axis=1)
    assert _point_in_loops(centroids, _loops(geometry)).all()
    assert areas.sum() == pytest.approx(geometry.fluid_area(), rel=1e-9)


@pytest.fixture(scope="module")
def default_meshes(geometries):
    return {name: mc.generate(geometries[name]) for name in EULER}


@pytest.mark.parametrize("name", EULER)
def test_meshes_are_conforming(default_meshes, geometries, name):
    mesh = default_meshes[name]
    assert mesh.n_points > 2 * len(geometries[name].boundary_graph().points)  # refined inside
    assert_conforming(mesh, geometries[name])


@pytest.mark.parametrize("name", EULER)
def test_no_slivers(default_meshes, name):
    assert mc.cell_quality(default_meshes[name])["min_angle"].min() >= 10.0


@pytest.mark.parametrize("name", AEROFOILS)
def test_quality_beats_gmsh_and_triangle_at_default_tolerance(default_meshes, name):
    report = mc.quality(default_meshes[name], 0.6)
    assert report["angles"]["share_max_angle_over_90"] <= 0.05
    assert report["angles"]["max_angle_p99"] <= 100.0
    assert report["area_ratio"]["share_over_2"] <= 0.02


@pytest.mark.parametrize("name, a", [
    (name, a) for name in AEROFOILS for a in (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)])
def test_max_angle_bound_where_the_proofs_apply(geometries, name, a):
    mesh = mc.generate(_with(geometries[name], tolerance=a))
    certificate = mc.quality(mesh, a)["certificate"]
    assert certificate["bounds"]["gamma"] == pytest.approx(frod_bounds(a)["gamma"])
    assert certificate["measured"]["max_angle"] <= frod_bounds(a)["gamma"] + 0.5


def _illicit_centroids(background, geometry, first: str, second: str) -> np.ndarray:
    """Centroids of the background triangles with an edge joining the two curves."""
    graph = geometry.boundary_graph()
    names = [c.name for c in geometry.curves]
    on_first = np.zeros(background.triangulation.n_vertices, dtype=bool)
    on_second = on_first.copy()
    on_first[graph.curve_nodes[names.index(first)]] = True
    on_second[graph.curve_nodes[names.index(second)]] = True
    triangles = background.triangulation.triangles()
    joins = np.zeros(len(triangles), dtype=bool)
    for u, v in ((0, 1), (1, 2), (2, 0)):
        a, b = triangles[:, u], triangles[:, v]
        joins |= (on_first[a] & on_second[b]) | (on_second[a] & on_first[b])
    return background.triangulation.points()[triangles[joins]].mean(axis=1)


@pytest.mark.parametrize("name", EULER)
def test_closing_rows_leave_no_cell_above_the_closing_angle_away_from_boundaries(
        default_meshes, name):
    # Closing rows refine cells above min(gamma(a), CLOSE_ANGLE) by their circumcentre; only
    # cells touching a boundary node (circumcentre outside the fluid or too near a wall) stay.
    mesh = default_meshes[name]
    certificate = mc.quality(mesh, 0.6)["certificate"]
    assert certificate["measured"]["max_angle"] <= CLOSE_ANGLE + 0.5


def test_disconnect_repair_keeps_fine_spacing_out_of_the_gap(geometries, monkeypatch):
    geometry = geometries["three-element-euler"]
    assert ("main", "flap") in geometry.disconnect
    repaired = build_background(geometry)
    split_only = build_background(_with(geometry, disconnect=()))
    # The repair on its own: without the nodes on long background edges or off wall faces.
    monkeypatch.setattr(_background, "LIAISON_RATIO", math.inf)
    monkeypatch.setattr(_background, "FACE_SHARE", 0.0)
    leaky = build_background(_with(geometry, disconnect=()))
    monkeypatch.undo()
    assert repaired.repair_nodes > 0 and repaired.unrepaired == 0
    assert leaky.repair_nodes == 0 and leaky.liaison_nodes == 0 and leaky.face_nodes == 0
    assert len(_illicit_centroids(repaired, geometry, "main", "flap")) == 0
    gap = _illicit_centroids(leaky, geometry, "main", "flap")
    assert len(gap) > 10
    # Without the repair the gap takes the fine spacing of the walls it joins directly:
    # measured, the mean h over the gap is about 28 % smaller (0.0128 against 0.0164).
    h_leaky = leaky.spacing(gap).mean()
    h_repaired = repaired.spacing(gap).mean()
    assert h_repaired > 1.2 * h_leaky, (h_repaired, h_leaky)
    # Nodes on the long edges alone keep some of it out (0.0154).
    assert split_only.liaison_nodes > 0
    assert split_only.spacing(gap).mean() > 1.1 * h_leaky
    mesh = mc.generate(geometry)
    assert mesh.info["repair_nodes"] == repaired.repair_nodes
    assert mesh.info["liaison_nodes"] == repaired.liaison_nodes


def test_progress_and_cancel(geometries):
    geometry = geometries["naca0012-euler"]
    seen = []
    mesh = mc.generate(geometry, progress=seen.append)
    stages = [p.stage for p in seen]
    assert stages[0] == "background" and stages[-1] == "done"
    rows = [p.rows for p in seen if p.stage == "isotropic"]
    assert rows == sorted(rows) and rows[-1] == mesh.info["rows"]
    calls = []

    def cancel_after_three():
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(mc.MeshingCancelled):
        mc.generate(geometry, should_cancel=cancel_after_three)
    with pytest.raises(mc.MeshLimitExceeded):
        mc.generate(geometry, max_triangles=1000)


def test_triangle_baseline_maps_boundaries(geometries):
    pytest.importorskip("triangle")
    geometry = geometries["three-element-euler"]
    mesh = mc.generate(geometry, engine="triangle")
    assert mesh.info["engine"] == "triangle"
    assert set(mesh.boundary_edges) == {c.name for c in geometry.curves}
    assert_conforming(mesh, geometry)


@pytest.mark.parametrize("options", [None, "pq30", "pq30Y"])
def test_triangle_baseline_keeps_wake_segments(options):
    """The baseline honours the format's rule on every curve: with one ``Y`` Triangle kept
    only the domain's boundary and split the first wake segment at the trailing edge, whose
    edge was then missing from the mesh."""
    pytest.importorskip("triangle")
    path = Path(__file__).parent / "data" / "geometries" / "naca2412-a0-closed-wake.json"
    geometry = mc.load_geometry(json.loads(path.read_text()))
    extra = {} if options is None else {"triangle_options": options}
    mesh = mc.generate(geometry, engine="triangle", **extra)
    assert mesh.info["triangle_options"].count("Y") == 2
    assert_conforming(mesh, geometry)


def test_smoothing_moves_only_isotropic_nodes_and_never_worsens_the_largest_angle(
        geometries, default_meshes):
    geometry = geometries["three-element-euler"]
    smoothed = default_meshes["three-element-euler"]   # two smart sweeps by default
    plain = mc.generate(geometry, smoothing_sweeps=0)
    assert plain.info["smoothing_moves"] == 0 and smoothed.info["smoothing_moves"] > 0
    assert_conforming(smoothed, geometry)
    n_boundary = len(geometry.boundary_graph().points)
    np.testing.assert_array_equal(smoothed.points[:n_boundary], plain.points[:n_boundary])
    before, after = (mc.quality(m, 0.6)["angles"] for m in (plain, smoothed))
    assert after["share_max_angle_over_90"] < 0.5 * before["share_max_angle_over_90"]
    assert mc.cell_quality(smoothed)["max_angle"].max() <= \
        mc.cell_quality(plain)["max_angle"].max()


def test_smoothing_leaves_the_wedges_alone(geometries):
    geometry = geometries["naca0012-wake-ns"]
    smoothed = mc.generate(geometry)
    plain = mc.generate(geometry, smoothing_sweeps=0)
    assert smoothed.info["smoothing_moves"] > 0

    def wedge_nodes(mesh):
        cells = mesh.triangles[mesh.cell_data["protected"] == 1]
        return np.unique(mesh.points[np.unique(cells)], axis=0)

    np.testing.assert_array_equal(wedge_nodes(smoothed), wedge_nodes(plain))


# ------------------------------------------------------------------------------------------------
# Very large meshes are announced before the work starts
# ------------------------------------------------------------------------------------------------
def _cylinder_in_box(n_cylinder: int, layers: dict | None = None) -> dict:
    turn = np.linspace(0.0, 2.0 * np.pi, n_cylinder, endpoint=False)
    document = {"format": "frod.geometry/1", "curves": [
        {"name": "box", "kind": "farfield",
         "points": [[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]]},
        {"name": "cylinder", "kind": "wall",
         "points": np.column_stack([0.5 * np.cos(-turn), 0.5 * np.sin(-turn)]).tolist()}]}
    if layers:
        document["layers"] = layers
    return document


def test_a_layer_law_asking_for_tens_of_millions_of_wedges_warns_before_building_them():
    # 4,000 wall nodes at AR 1000 over a thickness of 0.5: K = 4,400 layers, 35 million
    # wedge triangles. As an error, the warning stops generate before the first row.
    geometry = mc.load_geometry(_cylinder_in_box(4000, {"thickness": 0.5,
                                                        "max_aspect_ratio": 1000}))
    with warnings.catch_warnings():
        warnings.simplefilter("error", mc.LargeMeshWarning)
        with pytest.raises(mc.LargeMeshWarning,
                           match=r"4405 layers .* about 3\.\d+e\+07 triangles"):
            mc.generate(geometry)
    # With a budget there is no warning: the budget refuses it at once.
    with warnings.catch_warnings():
        warnings.simplefilter("error", mc.LargeMeshWarning)
        with pytest.raises(mc.MeshLimitExceeded, match="stretched layers alone"):
            mc.generate(geometry, max_triangles=1_000_000)


def test_a_boundary_spacing_asking_for_hundreds_of_millions_of_triangles_warns_at_once():
    side = np.linspace(0.0, 1.0, 10_001)[:-1]
    square = np.concatenate([np.column_stack([side, np.zeros_like(side)]),
                             np.column_stack([np.ones_like(side), side]),
                             np.column_stack([1.0 - side, np.ones_like(side)]),
                             np.column_stack([np.zeros_like(side), 1.0 - side])])
    geometry = mc.load_geometry({"format": "frod.geometry/1", "curves": [
        {"name": "square", "kind": "farfield", "points": square.tolist()}]})
    with warnings.catch_warnings():
        warnings.simplefilter("error", mc.LargeMeshWarning)
        with pytest.raises(mc.LargeMeshWarning, match=r"at least [\d.]+e\+08 triangles"):
            mc.generate(geometry)


def test_an_ordinary_mesh_gives_no_large_mesh_warning(geometries):
    with warnings.catch_warnings():
        warnings.simplefilter("error", mc.LargeMeshWarning)
        mc.generate(geometries["naca0012-wake-ns"])
