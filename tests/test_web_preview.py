"""The SVG preview (``mesher_core.io.write_preview_svg``): a valid picture whose legend tells
the truth about the cells, whose ``zoom`` frames what it says, and whose size stays bounded."""

from __future__ import annotations

import io
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from mesher_core import Mesh, cell_quality
from mesher_core.io import write_preview_svg
from mesher_core.io._svg import _RAMP, _SCALES

SVG = "{http://www.w3.org/2000/svg}"


def _render(mesh: Mesh, **options) -> tuple[str, ET.Element]:
    buffer = io.BytesIO()
    write_preview_svg(mesh, buffer, **options)
    text = buffer.getvalue().decode("utf-8")
    return text, ET.fromstring(text)


def _mesh_view_box(root: ET.Element) -> tuple[float, float, float, float]:
    """The world box ``(x0, y0, x1, y1)`` the nested mesh panel shows."""
    panel = root.find(f"{SVG}svg[@id='mesh']")
    x0, minus_y1, width, height = map(float, panel.get("viewBox").split())
    return x0, -minus_y1 - height, x0 + width, -minus_y1


def _legend_shares(root: ET.Element) -> list[str]:
    legend = root.find(f".//{SVG}g[@id='legend']")
    bins = legend.findall(f"{SVG}rect[@class='bin']")
    texts = [t.text for t in legend.findall(f"{SVG}text")]
    # After the title and the summary, each bin has its share then its lower edge.
    return [texts[2 + 2 * i] for i in range(len(bins))]


def test_preview_is_valid_svg_with_a_legend_and_every_curve(make_grid_mesh):
    mesh = make_grid_mesh(np.linspace(0, 2, 9), np.linspace(0, 1, 5), info={"engine": "frod"})
    text, root = _render(mesh)
    assert root.tag == f"{SVG}svg"
    assert root.get("viewBox") == f"0 0 {root.get('width')} {root.get('height')}"
    legend = root.find(f".//{SVG}g[@id='legend']")
    assert legend is not None
    assert len(legend.findall(f"{SVG}rect[@class='bin']")) == len(_SCALES["max_angle"].edges) - 1
    assert "Maximum angle" in "".join(legend.itertext())
    assert "64 triangles, 45 nodes, engine frod" in "".join(legend.itertext())
    drawn = {g.get("data-curve") for g in root.iter(f"{SVG}g") if g.get("class") == "curve"}
    assert drawn == {"bottom", "right", "top", "left"}
    # Every cell is big here: each is one subpath of a path ("M..l..l..z").
    subpaths = sum(p.get("d").count("z") for p in root.iter(f"{SVG}path")
                   if p.get("d", "").startswith("M") and "l" in p.get("d"))
    assert subpaths == mesh.n_triangles
    assert "<script" not in text


def _equilateral_mesh(columns: int = 6, rows: int = 5) -> Mesh:
    """Equilateral triangles of side 1: rows of nodes, odd rows shifted by half a side."""
    points = np.array([[i + 0.5 * (j % 2), j * np.sqrt(3) / 2]
                       for j in range(rows + 1) for i in range(columns + 1)])
    triangles = []
    for j in range(rows):
        for i in range(columns):
            a, b = j * (columns + 1) + i, j * (columns + 1) + i + 1
            c, d = a + columns + 1, b + columns + 1
            # Even rows lean right, odd rows left; both counter-clockwise.
            triangles += [(a, b, c), (b, d, c)] if j % 2 == 0 else [(a, b, d), (a, d, c)]
    bottom = np.column_stack([np.arange(columns), np.arange(1, columns + 1)])
    return Mesh(points, np.array(triangles), {"bottom": bottom}, {"bottom": "wall"})


@pytest.mark.parametrize("shape, color_by, expected_bin", [
    # Equilateral cells: every angle 60, aspect ratio 2 / sqrt(3), equal areas.
    ("equilateral", "max_angle", 0),     # [60, 70)
    ("equilateral", "min_angle", 8),     # [50, 60]
    ("equilateral", "aspect_ratio", 0),  # [1, 1.5)
    ("equilateral", "area_ratio", 0),    # [1, 1.2)
    # Halves of 1 x 0.5 rectangles: smallest angle atan(1/2) = 26.6, aspect ratio
    # L^2 / 2A = 1.25 / 0.5 = 2.5.
    ("rectangles", "min_angle", 3),      # [25, 30)
    ("rectangles", "aspect_ratio", 2),   # [2, 3)
])
def test_legend_counts_the_cells_in_the_right_bin(make_grid_mesh, shape, color_by,
                                                  expected_bin):
    mesh = (_equilateral_mesh() if shape == "equilateral"
            else make_grid_mesh(np.linspace(0, 6, 7), np.linspace(0, 3, 7)))
    _, root = _render(mesh, color_by=color_by)
    shares = _legend_shares(root)
    assert shares[expected_bin] == "100%"
    assert all(share == "0" for i, share in enumerate(shares) if i != expected_bin)
    colour = _SCALES[color_by].colour(expected_bin)
    assert {p.get("fill") for p in root.iter(f"{SVG}path")} - {None, "none"} == {colour}


def test_zoom_on_a_curve_frames_its_bounding_box_with_a_margin(make_grid_mesh):
    mesh = make_grid_mesh(np.linspace(0, 10, 41), np.linspace(0, 4, 17))
    _, full = _render(mesh)
    _, zoomed = _render(mesh, zoom="left")
    fx0, fy0, fx1, fy1 = _mesh_view_box(full)
    zx0, zy0, zx1, zy1 = _mesh_view_box(zoomed)
    assert fx0 <= 0 and fy0 <= 0 and fx1 >= 10 and fy1 >= 4
    # The curve "left" is the segment x = 0, 0 <= y <= 4: framed with room on every side.
    assert zx0 < 0 < zx1 and zy0 < 0 and zy1 > 4
    assert zy1 - zy0 <= 4 * 1.5 and (zx1 - zx0) < (fx1 - fx0) / 2
    assert zoomed.get("data-zoom") == "left"


def test_zoom_on_a_box_shows_only_the_cells_there(make_grid_mesh):
    mesh = make_grid_mesh(np.linspace(0, 10, 41), np.linspace(0, 10, 41))
    _, full = _render(mesh, width=400)
    _, zoomed = _render(mesh, width=400, zoom=(2.0, 2.0, 3.0, 3.0))
    x0, y0, x1, y1 = _mesh_view_box(zoomed)
    assert (x0, x1) == pytest.approx((2.0, 3.0)) and y0 <= 2.0 and y1 >= 3.0

    def cells(root):
        return sum(p.get("d").count("z") for p in root.iter(f"{SVG}path")
                   if "l" in p.get("d", ""))
    # 4 x 4 cells of 0.25 lie in the box; its edges cut a ring of neighbours.
    assert 2 * 16 <= cells(zoomed) <= 2 * 36 < cells(full)


def test_tiny_cells_merge_into_pixels_and_the_worst_one_shows(make_grid_mesh):
    xs = np.linspace(0, 1, 301)
    mesh = make_grid_mesh(xs, xs)
    points = mesh.points.copy()
    # Push one interior node far into a neighbour: the cells around it get angles near 180.
    centre = 150 * 301 + 150
    points[centre] += [0.9 * (xs[1] - xs[0]), 0.0]
    bent = Mesh(points, mesh.triangles, mesh.boundary_edges, mesh.curve_kinds)
    text, root = _render(bent, width=300)
    # 180 000 cells on 300 x 300 pixels: drawn as at most one square per pixel.
    squares = sum(p.get("d").count("h5v5h-5z") for p in root.iter(f"{SVG}path"))
    assert 300 * 300 * 0.9 < squares <= 300 * 300
    assert len(text) < 20 * 300 * 300
    # The few bent cells are far outnumbered in their pixels, yet their colour is there.
    scale = _SCALES["max_angle"]
    bins = scale.bins(cell_quality(bent)["max_angle"])
    worst = int(bins.max())
    assert worst >= 6 and np.count_nonzero(bins == worst) <= 6
    assert any(p.get("fill") == scale.colour(worst) for p in root.iter(f"{SVG}path"))


def test_min_angle_colours_run_the_other_way(make_grid_mesh):
    scale = _SCALES["min_angle"]
    assert scale.colour(0) == _RAMP[-1] and scale.colour(8) == _RAMP[0]
    assert _SCALES["max_angle"].colour(8) == _RAMP[-1]


def test_writes_a_path_atomically(tmp_path, make_grid_mesh):
    target = tmp_path / "preview.svg"
    write_preview_svg(make_grid_mesh([0, 1, 2], [0, 1]), target, color_by="aspect_ratio")
    root = ET.parse(target).getroot()
    assert root.get("data-color-by") == "aspect_ratio"
    assert [p.name for p in tmp_path.iterdir()] == ["preview.svg"]


def test_curve_names_are_escaped(make_grid_mesh):
    mesh = make_grid_mesh([0, 1], [0, 1])
    renamed = Mesh(mesh.points, mesh.triangles,
                   {"a<b>&c": mesh.boundary_edges["bottom"], "top": mesh.boundary_edges["top"]},
                   {"a<b>&c": "wall", "top": "farfield"})
    text, root = _render(renamed, zoom="a<b>&c")
    assert "a<b>&c" not in text
    assert any(g.get("data-curve") == "a<b>&c" for g in root.iter(f"{SVG}g"))


@pytest.mark.parametrize("options, message", [
    ({"color_by": "skewness"}, "color_by"),
    ({"zoom": "nowhere"}, "no curve 'nowhere'"),
    ({"zoom": (1, 0, 0, 1)}, "x0 < x1"),
    ({"zoom": (0, 0, 1, float("nan"))}, "finite"),
    ({"width": 50}, "width"),
    ({"width": 1200.0}, "width"),
])
def test_bad_options_are_refused(make_grid_mesh, options, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        write_preview_svg(make_grid_mesh([0, 1], [0, 1]), io.BytesIO(), **options)


def test_refuses_text_streams_and_non_meshes(make_grid_mesh):
    with pytest.raises(TypeError, match="binary"):
        write_preview_svg(make_grid_mesh([0, 1], [0, 1]), io.StringIO())
    with pytest.raises(TypeError, match="Mesh"):
        write_preview_svg("not a mesh", io.BytesIO())


def test_frod_mesh_writes_the_preview_beside_the_mesh(shared_dir, tmp_path):
    from mesher_core._cli import main

    preview = tmp_path / "naca.svg"
    status = main(["mesh", str(shared_dir / "geometries" / "naca0012-euler.json"),
                   "-o", str(tmp_path / "naca.msh"), "--engine", "triangle",
                   "--preview", str(preview)])
    assert status == 0
    root = ET.parse(preview).getroot()
    curves = {g.get("data-curve") for g in root.iter(f"{SVG}g") if g.get("class") == "curve"}
    assert curves == {"farfield", "aerofoil"}
    x0, y0, x1, y1 = _mesh_view_box(root)
    assert x0 <= -20 and x1 >= 20, "the whole far field is framed"
