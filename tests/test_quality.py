"""Cell quality, neighbour area ratios, the paper's bounds and the quality report."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesher_core import Mesh, cell_quality, quality
from mesher_core._quality import COARSE_FACE_ANGLE, frod_bounds, neighbour_area_ratios


def _single(points) -> Mesh:
    return Mesh(np.array(points, dtype=float), [[0, 1, 2]], {}, {})


def _two_neighbours(top) -> Mesh:
    """Triangle (0,0) (2,0) (0,1) of area 1, and its neighbour across (2,0)-(0,1)."""
    return Mesh(np.array([[0, 0], [2, 0], [0, 1], top], dtype=float),
                [[0, 1, 2], [1, 3, 2]], {}, {})


def _angles_by_cosines(a, b, c) -> list[float]:
    """Interior angles at a, b, c from the law of cosines, independently of the module."""
    la, lb, lc = math.dist(b, c), math.dist(c, a), math.dist(a, b)
    def angle(opposite, s1, s2):
        return math.degrees(math.acos(max(-1.0, min(1.0, (s1**2 + s2**2 - opposite**2)
                                                       / (2 * s1 * s2)))))
    return [angle(la, lb, lc), angle(lb, lc, la), angle(lc, la, lb)]


# ------------------------------------------------------------------ cell quality

def test_equilateral_triangle():
    cells = cell_quality(_single([[0, 0], [1, 0], [0.5, math.sqrt(3) / 2]]))
    assert cells["min_angle"][0] == pytest.approx(60.0, abs=1e-12)
    assert cells["max_angle"][0] == pytest.approx(60.0, abs=1e-12)
    assert cells["aspect_ratio"][0] == pytest.approx(2 / math.sqrt(3), rel=1e-14)


def test_right_isosceles_triangle_in_both_orientations():
    for points in ([[0, 0], [1, 0], [0, 1]], [[0, 0], [0, 1], [1, 0]]):
        cells = cell_quality(_single(points))
        assert cells["min_angle"][0] == 45.0
        assert cells["max_angle"][0] == 90.0
        assert cells["aspect_ratio"][0] == 2.0


def test_angles_stay_accurate_for_slivers():
    height = 1e-9
    cells = cell_quality(_single([[0, 0], [1, 0], [0.5, height]]))
    base_angle = math.degrees(math.atan(2 * height))
    assert cells["min_angle"][0] == pytest.approx(base_angle, rel=1e-12)
    assert 180.0 - cells["max_angle"][0] == pytest.approx(2 * base_angle, rel=1e-6)
    assert cells["aspect_ratio"][0] == pytest.approx(1 / height, rel=1e-12)


def test_zero_area_triangle_has_infinite_aspect_ratio():
    cells = cell_quality(_single([[0, 0], [1, 0], [2, 0]]))
    assert cells["aspect_ratio"][0] == math.inf
    assert cells["max_angle"][0] == 180.0 and cells["min_angle"][0] == 0.0


coordinate = st.floats(-10, 10, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(coordinate, coordinate), min_size=3, max_size=3))
def test_cell_quality_matches_the_law_of_cosines(corners):
    a, b, c = corners
    twice_area = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    longest = max(math.dist(a, b), math.dist(b, c), math.dist(c, a))
    if twice_area < 1e-3 * longest**2 or longest < 1e-3:
        return  # the law of cosines itself is ill-conditioned there
    cells = cell_quality(_single(corners))
    angles = _angles_by_cosines(a, b, c)
    assert cells["min_angle"][0] == pytest.approx(min(angles), abs=1e-6)
    assert cells["max_angle"][0] == pytest.approx(max(angles), abs=1e-6)
    assert cells["aspect_ratio"][0] == pytest.approx(longest**2 / twice_area, rel=1e-9)


# ------------------------------------------------------------------ area ratios

def test_area_ratio_of_two_known_neighbours():
    # (2,0) (2,3) (0,1) has area 3; the first triangle has area 1.
    assert neighbour_area_ratios(_two_neighbours([2, 3])).tolist() == [3.0]


def test_area_ratios_of_a_uniform_grid(make_grid_mesh):
    nx, ny = 4, 3
    mesh = make_grid_mesh(np.arange(nx + 1) * 0.5, np.arange(ny + 1) * 0.5)
    ratios = neighbour_area_ratios(mesh)
    all_edges = nx * (ny + 1) + ny * (nx + 1) + nx * ny
    assert len(ratios) == all_edges - 2 * (nx + ny)
    assert (ratios == 1.0).all()


# ------------------------------------------------------------------ bounds

def _bounds_table(shared_dir) -> list[dict[str, float]]:
    text = (shared_dir / "docs" / "frod-algorithm.md").read_text()
    section = text.split("## Bounds", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\|\s*([0-9.]+)\s*\|\s*([0-9.]+)\s*\|\s*([0-9.]+)\s*\|"
                      r"\s*([0-9.]+)\s*\|\s*([0-9.]+)\s*\|", section, flags=re.M)
    return [dict(zip(("a", "gamma", "beta", "A", "B"), map(float, row))) for row in rows]


def test_bounds_match_the_table_of_the_algorithm_page(shared_dir):
    table = _bounds_table(shared_dir)
    assert [row["a"] for row in table] == [1.0, 0.9, 0.8, 0.65, 0.6, 0.5]
    for row in table:
        bounds = frod_bounds(row["a"])
        for key in ("gamma", "beta", "A", "B"):
            # the table gives 2 decimals: agree to rounding
            assert abs(bounds[key] - row[key]) <= 0.005 + 1e-9, (row["a"], key, bounds[key])


def test_bounds_identities():
    exact = frod_bounds(1.0)
    assert exact["gamma"] == pytest.approx(120.0, abs=1e-12)
    assert exact["beta"] == pytest.approx(30.0, abs=1e-12)
    assert exact["A"] == pytest.approx(3.0, rel=1e-12)
    assert exact["B"] == pytest.approx(1 + 2 / math.sqrt(3), rel=1e-12)
    for a in np.linspace(0.5, 1.0, 11):
        bounds = frod_bounds(float(a))
        assert bounds["gamma"] == pytest.approx(180.0 - 2.0 * bounds["beta"], abs=1e-10)
    looser, tighter = frod_bounds(0.5), frod_bounds(0.9)
    assert looser["gamma"] > tighter["gamma"] and looser["beta"] < tighter["beta"]


@pytest.mark.parametrize("a", [0.0, -0.5, 2.5, math.nan, "0.6", True])
def test_bounds_reject_bad_tolerances(a):
    with pytest.raises(ValueError, match="tolerance"):
        frod_bounds(a)


# ------------------------------------------------------------------ report

def _strict_json(report: dict) -> dict:
    return json.loads(json.dumps(report, allow_nan=False))


def test_report_of_a_uniform_grid(make_grid_mesh):
    nx, ny = 5, 4
    mesh = make_grid_mesh(np.arange(nx + 1) * 0.5, np.arange(ny + 1) * 0.5)
    report = _strict_json(quality(mesh))
    n_triangles = 2 * nx * ny
    assert report["counts"] == {"nodes": (nx + 1) * (ny + 1), "triangles": n_triangles,
                                "boundary_edges": 2 * (nx + ny),
                                "interior_edges": 3 * nx * ny - nx - ny,
                                "inverted_triangles": 0}
    assert report["angles"] == {"min": 45.0, "max": 90.0, "max_angle_p99": 90.0,
                                "share_max_angle_over_90": 0.0,
                                "share_max_angle_over_120": 0.0}
    assert report["aspect_ratio"] == {"min": 2.0, "median": 2.0, "max": 2.0}
    assert report["area_ratio"] == {"max": 1.0, "median": 1.0, "share_over_2": 0.0}

    histograms = report["histograms"]
    max_angle = histograms["max_angle"]
    assert max_angle["bin_edges"] == [5.0 * k for k in range(37)]
    assert max_angle["counts"][18] == n_triangles and sum(max_angle["counts"]) == n_triangles
    min_angle = histograms["min_angle"]
    assert min_angle["bin_edges"] == [2.5 * k for k in range(25)]
    assert min_angle["counts"][18] == n_triangles  # [45, 47.5)
    area_ratio = histograms["area_ratio"]
    assert area_ratio["bin_edges"] == [1.0 + 0.25 * k for k in range(17)]
    assert area_ratio["counts"][0] == report["counts"]["interior_edges"]
    assert area_ratio["overflow"] == 0

    certificate = report["certificate"]
    assert certificate["tolerance"] == 0.6
    assert certificate["bounds"] == pytest.approx(frod_bounds(0.6))
    assert certificate["cells"] == 2 * (nx - 2) * (ny - 2)
    assert certificate["excluded"] == {"boundary": n_triangles - 2 * (nx - 2) * (ny - 2),
                                       "protected": 0, "layer": 0}
    assert certificate["measured"] == {"max_angle": 90.0, "min_angle": 45.0,
                                       "max_area_ratio": 1.0}
    assert certificate["violations"] == {"gamma": 0, "beta": 0, "area_ratio_A": 0,
                                         "area_ratio_B": 0}
    assert certificate["gamma_violations"] == [] and certificate["gamma_holds"] is True
    assert report["layers"] is None
    assert report["coarse_faces"] == {"angle": 135.0, "count": 0, "faces": []}


def test_area_ratio_histogram_and_overflow():
    for top, bin_index in (([2, 3], 8), ([2, 11], None)):
        histogram = quality(_two_neighbours(top))["histograms"]["area_ratio"]
        if bin_index is None:
            assert histogram["overflow"] == 1 and sum(histogram["counts"]) == 0
        else:
            assert histogram["counts"][bin_index] == 1 and histogram["overflow"] == 0


def _distorted_grid(make_grid_mesh, cell_data=None):
    """A 4 x 4 grid whose middle node is pulled next to the diagonal of its lower right
    cell: its cells become obtuse (up to ~169 degrees) or sharp (down to ~6 degrees);
    none of them touches the boundary."""
    mesh = make_grid_mesh(np.arange(5.0), np.arange(5.0))
    points = mesh.points.copy()
    points[2 * 5 + 2] = [2.45, 1.55]
    return Mesh(points, mesh.triangles, mesh.boundary_edges, mesh.curve_kinds,
                cell_data or {})


def _expected_violations(mesh, tolerance, excluded_cells=()):
    """Cells breaking gamma / beta by brute force: (cell, angle) lists, worst first."""
    bounds = frod_bounds(tolerance)
    boundary = {int(n) for e in mesh.boundary_edges.values() for n in e.ravel()}
    over, under = [], []
    for cell, corners in enumerate(mesh.triangles.tolist()):
        if cell in excluded_cells or boundary & set(corners):
            continue
        angles = _angles_by_cosines(*mesh.points[corners].tolist())
        if max(angles) > bounds["gamma"] + 0.5:
            over.append((cell, max(angles)))
        if min(angles) < bounds["beta"] - 0.5:
            under.append((cell, min(angles)))
    over.sort(key=lambda item: -item[1])
    under.sort(key=lambda item: item[1])
    return over, under


def _centroid(mesh, cell):
    return mesh.points[mesh.triangles[cell]].mean(axis=0).tolist()


@pytest.mark.parametrize("tolerance, n_over", [(0.6, 1), (1.0, 3)])
def test_certificate_locates_violating_cells(make_grid_mesh, tolerance, n_over):
    mesh = _distorted_grid(make_grid_mesh)
    report = _strict_json(quality(mesh, tolerance=tolerance))
    certificate = report["certificate"]
    over, under = _expected_violations(mesh, tolerance)
    assert len(over) == n_over and len(under) >= 3  # the test means something
    assert certificate["violations"]["gamma"] == len(over)
    assert certificate["violations"]["beta"] == len(under)
    # Worst first; the distortion is symmetric, so equally bad cells may come in any order.
    for listed, expected in ((certificate["gamma_violations"], over),
                             (certificate["beta_violations"], under)):
        assert listed[0] == pytest.approx(_centroid(mesh, expected[0][0]), rel=1e-12)
        np.testing.assert_allclose(sorted(listed),
                                   sorted(_centroid(mesh, c) for c, _ in expected), rtol=1e-12)
    assert certificate["measured"]["max_angle"] == pytest.approx(over[0][1], abs=1e-9)
    assert certificate["gamma_holds"] is False
    assert report["angles"]["share_max_angle_over_120"] > 0


def test_certificate_skips_protected_and_layer_cells(make_grid_mesh):
    over, _ = _expected_violations(_distorted_grid(make_grid_mesh), 1.0)
    (worst, _), (second, _) = over[:2]
    protected = np.zeros(32, dtype=np.int8)
    protected[worst] = 1
    layer = np.full(32, -1)
    layer[second] = 0
    mesh = _distorted_grid(make_grid_mesh, {"protected": protected, "layer": layer})
    certificate = quality(mesh, 1.0)["certificate"]
    over, _ = _expected_violations(mesh, 1.0, excluded_cells={worst, second})
    assert len(over) == 1
    assert certificate["violations"]["gamma"] == len(over)
    assert certificate["excluded"]["protected"] == 1 and certificate["excluded"]["layer"] == 1
    assert _centroid(mesh, worst) not in certificate["gamma_violations"]
    assert certificate["cells"] == 2 * 2 * 2 - 2


def test_looser_tolerance_allows_larger_angles(make_grid_mesh):
    mesh = _distorted_grid(make_grid_mesh)
    strict, loose = quality(mesh, 1.0)["certificate"], quality(mesh, 0.5)["certificate"]
    assert strict["violations"]["gamma"] >= loose["violations"]["gamma"]
    assert strict["bounds"]["gamma"] < loose["bounds"]["gamma"]


def test_layers_section_of_a_stretched_grid(make_grid_mesh):
    width, first_height, growth, n_layers = 1.0, 0.01, 1.5, 4
    heights = first_height * growth ** np.arange(n_layers)
    ys = np.concatenate([[0.0], np.cumsum(heights), np.sum(heights) + np.arange(1, 3) * width])
    nx = 3
    n_rows = len(ys) - 1
    row_of_cell = np.repeat(np.arange(n_rows), 2 * nx)
    layer = np.where(row_of_cell < n_layers, row_of_cell, -1)
    mesh = make_grid_mesh(np.arange(nx + 1) * width, ys, cell_data={"layer": layer})

    report = _strict_json(quality(mesh))
    section = report["layers"]
    assert section["cells"] == 2 * nx * n_layers
    assert section["max_angle"] == pytest.approx(90.0, abs=1e-9)
    assert [entry["layer"] for entry in section["per_layer"]] == list(range(n_layers))
    # Each layer cell is half a w x h rectangle: its longest edge is the diagonal.
    cell_height = width * heights / np.hypot(width, heights)
    for k, entry in enumerate(section["per_layer"]):
        aspect = (width**2 + heights[k] ** 2) / (width * heights[k])
        assert entry["cells"] == 2 * nx
        assert entry["aspect_ratio_median"] == pytest.approx(aspect, rel=1e-9)
        assert entry["aspect_ratio_min"] == pytest.approx(aspect, rel=1e-9)
        assert entry["height_median"] == pytest.approx(cell_height[k], rel=1e-9)
        assert entry["max_angle"] == pytest.approx(90.0, abs=1e-9)
        if k == 0:
            assert entry["growth_ratio"] is None
        else:
            assert entry["growth_ratio"] == pytest.approx(cell_height[k] / cell_height[k - 1],
                                                          rel=1e-9)
    assert report["certificate"]["excluded"]["layer"] == 2 * nx * n_layers


def test_report_of_degenerate_and_empty_meshes():
    flat = _strict_json(quality(_single([[0, 0], [1, 0], [2, 0]])))
    assert flat["aspect_ratio"]["max"] is None  # infinite: strict JSON has no Infinity
    assert flat["counts"]["inverted_triangles"] == 1
    empty = _strict_json(quality(Mesh(np.empty((0, 2)), np.empty((0, 3)), {}, {})))
    assert empty["counts"]["triangles"] == 0
    assert empty["angles"]["max"] is None and empty["angles"]["share_max_angle_over_90"] is None
    assert sum(empty["histograms"]["max_angle"]["counts"]) == 0
    assert empty["certificate"]["cells"] == 0


def test_report_rejects_bad_input(square_mesh):
    with pytest.raises(TypeError):
        quality("mesh")
    with pytest.raises(ValueError, match="tolerance"):
        quality(square_mesh, tolerance=3.0)


def _data_geometry(name):
    import mesher_core as mc

    path = Path(__file__).parent / "data" / "geometries" / f"{name}.json"
    return mc.load_geometry(json.loads(path.read_text()))


def test_coarse_faces_name_what_only_more_boundary_points_can_mend():
    """A boundary face is never split, so a face far longer than the mesh around it keeps a
    flat cell whatever the mesher does; the report names it (curve and face) instead."""
    import mesher_core as mc

    # A channel whose straight walls are given by their two end points, one face of 6 each,
    # around a cylinder whose fine spacing fills the channel: the cells along the walls
    # must fan out from the walls' end nodes.
    channel = _data_geometry("channel-two-point-walls")
    coarse = _strict_json(quality(mc.generate(channel)))["coarse_faces"]
    assert coarse["count"] == 2
    assert {(f["curve"], f["segment"]) for f in coarse["faces"]} == {("bottom", 0), ("top", 0)}
    for face in coarse["faces"]:
        assert face["length"] == 6.0 and face["shortest_face_beside"] == pytest.approx(0.2)
        assert face["cell_max_angle"] > 150.0
    # A closed curve: a plate whose sides are one face each between arcs of faces 0.0035.
    mesh = mc.generate(_data_geometry("rounded-plate-one-face-sides"))
    coarse = quality(mesh)["coarse_faces"]
    edges = mesh.boundary_edges["body"]
    lengths = np.hypot(*(mesh.points[edges[:, 1]] - mesh.points[edges[:, 0]]).T)
    flat = [f for f in coarse["faces"] if f["curve"] == "body"]
    assert flat and coarse["count"] == len(flat)
    angles = cell_quality(mesh)["max_angle"]
    for face in flat:
        k = face["segment"]
        assert face["length"] == pytest.approx(lengths[k]) and lengths[k] > 0.3
        assert face["shortest_face_beside"] == pytest.approx(
            min(lengths[k - 1], lengths[(k + 1) % len(lengths)]))
        assert COARSE_FACE_ANGLE < face["cell_max_angle"] <= angles.max()
    assert [f["cell_max_angle"] for f in flat] == sorted((f["cell_max_angle"] for f in flat),
                                                         reverse=True)
    # A mesh with no such face says so.
    assert quality(mc.generate(_data_geometry("naca2412-a0-closed-wake")))["coarse_faces"][
        "count"] == 0

