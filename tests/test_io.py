"""Mesh writers, checked through the real readers (Gmsh, VTK) and a JSON round trip."""

from __future__ import annotations

import io
import json
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesher_core import Mesh, cell_quality
from mesher_core.io import (FORMATS, FormatInfo, format_for_path, mesh_to_bytes,
                            read_json_mesh, write_mesh)

ALL_FORMATS = ("msh41", "msh22", "vtu", "vtk", "json")


@pytest.fixture
def ring(make_ring_mesh) -> Mesh:
    """Closed wall and farfield, an open wake embedded in the fluid: 24 nodes."""
    return make_ring_mesh(8)


@pytest.fixture
def grid(make_grid_mesh) -> Mesh:
    """A 3 x 2 grid with awkward (non-decimal) coordinates and some cell data."""
    rng = np.random.default_rng(7)
    xs = np.sort(rng.random(4)) * math.pi
    ys = np.sort(rng.random(3)) / 3.0
    n_triangles = 12
    cell_data = {
        "layer": np.array([0] * 6 + [-1] * 6),
        "protected": np.array([1, 1] + [0] * 10, dtype=np.int8),
        "spacing": np.linspace(0.1, 1.2, n_triangles),
    }
    return make_grid_mesh(xs, ys, cell_data=cell_data, info={"engine": "hand", "rows": 2})


def _edge_set(edges) -> set[tuple[int, int]]:
    return {tuple(sorted(map(int, e))) for e in np.asarray(edges).reshape(-1, 2)}


# ------------------------------------------------------------------ registry and paths

def test_formats_registry_describes_every_writer():
    # The solver formats (openfoam, su2) are tested in test_solver_outputs.py.
    assert set(FORMATS) == set(ALL_FORMATS) | {"openfoam", "su2"}
    for name, info in FORMATS.items():
        assert isinstance(info, FormatInfo)
        assert info.name == name
        assert info.extension.startswith(".")
        assert info.binary == (name == "openfoam")
    assert FORMATS["msh41"].extension == FORMATS["msh22"].extension == ".msh"
    assert FORMATS["json"].media_type == "application/json"
    assert FORMATS["vtu"].media_type == "application/xml"
    assert FORMATS["msh41"].media_type.startswith("text/plain")


@pytest.mark.parametrize("path, fmt", [("x.vtu", "vtu"), ("dir/x.msh", "msh41"),
                                       ("X.MSH", "msh41"), ("x.vtk", "vtk"),
                                       ("a.b/mesh.json", "json")])
def test_format_for_path_reads_the_extension(path, fmt, tmp_path):
    assert format_for_path(path) == fmt
    assert format_for_path(tmp_path / path) == fmt


@pytest.mark.parametrize("path", ["x.stl", "x", "msh"])
def test_format_for_path_rejects_unknown_extensions(path):
    with pytest.raises(ValueError, match="extension") as error:
        format_for_path(path)
    assert ".msh" in str(error.value) and "msh22" in str(error.value)


def test_write_mesh_to_path_uses_the_extension_and_leaves_no_temporary(ring, tmp_path):
    target = tmp_path / "ring.vtu"
    assert write_mesh(ring, target) == "vtu"
    assert target.read_bytes() == mesh_to_bytes(ring, "vtu")
    assert write_mesh(ring, str(tmp_path / "ring.msh"), "msh22") == "msh22"
    assert (tmp_path / "ring.msh").read_bytes().startswith(b"$MeshFormat\n2.2 0 8\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ring.msh", "ring.vtu"]


def test_write_mesh_to_path_honours_the_umask(ring, tmp_path):
    previous = os.umask(0o027)
    try:
        write_mesh(ring, tmp_path / "ring.json")
    finally:
        os.umask(previous)
    assert (tmp_path / "ring.json").stat().st_mode & 0o777 == 0o640


def test_failed_write_keeps_the_old_file(make_grid_mesh, ring, tmp_path):
    target = tmp_path / "mesh.vtu"
    write_mesh(ring, target)
    before = target.read_bytes()
    unwritable = make_grid_mesh([0, 1], [0, 1], cell_data={"label": np.array(["a", "b"])})
    with pytest.raises(TypeError, match="label"):
        write_mesh(unwritable, target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["mesh.vtu"]


def test_write_mesh_to_file_object_needs_binary_mode_and_a_format(ring, tmp_path):
    buffer = io.BytesIO(b"head:")
    buffer.seek(0, io.SEEK_END)
    assert write_mesh(ring, buffer, "json") == "json"
    assert buffer.getvalue() == b"head:" + mesh_to_bytes(ring, "json")
    assert not buffer.closed
    with pytest.raises(ValueError, match="fmt is required"):
        write_mesh(ring, io.BytesIO())
    with pytest.raises(ValueError, match="unknown mesh format"):
        write_mesh(ring, io.BytesIO(), "stl")
    with open(tmp_path / "t.json", "w") as text_stream, pytest.raises(TypeError, match="binary"):
        write_mesh(ring, text_stream, "json")


def test_writers_refuse_meshes_they_cannot_represent(make_grid_mesh, square_mesh):
    with pytest.raises(TypeError):
        mesh_to_bytes("not a mesh", "json")
    bad = Mesh(np.array([[0, 0], [1, 0], [np.nan, 1]]), [[0, 1, 2]], {}, {})
    with pytest.raises(ValueError, match="node 2"):
        mesh_to_bytes(bad, "msh41")
    dangling = Mesh(square_mesh.points, [[0, 1, 7]], {}, {})
    with pytest.raises(ValueError, match="outside"):
        mesh_to_bytes(dangling, "vtk")
    quoted = Mesh(square_mesh.points, square_mesh.triangles, {'a"b': [[0, 1]]}, {'a"b': "wall"})
    with pytest.raises(ValueError, match="quote"):
        mesh_to_bytes(quoted, "msh22")


# ------------------------------------------------------------------ Gmsh

def _gmsh_groups(gmsh) -> dict[str, tuple[int, int]]:
    return {gmsh.model.getPhysicalName(dim, tag): (dim, tag)
            for dim, tag in gmsh.model.getPhysicalGroups()}


def _gmsh_elements(gmsh, dim: int, tag: int) -> dict[int, np.ndarray]:
    """Element type -> (n, nodes per element) 0-based node indices of a physical group."""
    found: dict[int, list] = {}
    for entity in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
        types, _, node_tags = gmsh.model.mesh.getElements(dim, entity)
        for element_type, nodes in zip(types, node_tags):
            found.setdefault(int(element_type), []).append(np.asarray(nodes, dtype=np.int64) - 1)
    width = {1: 2, 2: 3}
    return {t: np.concatenate(chunks).reshape(-1, width[t]) for t, chunks in found.items()}


@pytest.mark.parametrize("fmt", ["msh41", "msh22"])
@pytest.mark.parametrize("mesh_fixture", ["ring", "grid"])
def test_gmsh_reads_groups_nodes_and_elements(gmsh_api, fmt, mesh_fixture, request, tmp_path):
    mesh = request.getfixturevalue(mesh_fixture)
    path = tmp_path / "mesh.msh"
    write_mesh(mesh, path, fmt)
    gmsh_api.open(str(path))

    groups = _gmsh_groups(gmsh_api)
    assert set(groups) == {*mesh.curve_names, "fluid"}
    assert groups["fluid"][0] == 2
    assert all(groups[name][0] == 1 for name in mesh.curve_names)

    tags, coordinates, _ = gmsh_api.model.mesh.getNodes()
    order = np.argsort(tags)
    assert np.array_equal(np.asarray(tags)[order], np.arange(1, mesh.n_points + 1))
    xyz = np.asarray(coordinates).reshape(-1, 3)[order]
    assert np.array_equal(xyz[:, :2], mesh.points)  # exact: shortest repr round-trips
    assert np.all(xyz[:, 2] == 0)

    fluid = _gmsh_elements(gmsh_api, *groups["fluid"])
    assert list(fluid) == [2]
    assert np.array_equal(fluid[2], mesh.triangles)
    for name in mesh.curve_names:
        lines = _gmsh_elements(gmsh_api, *groups[name])
        assert list(lines) == [1]
        assert np.array_equal(lines[1], mesh.boundary_edges[name])


def test_msh41_entities_form_the_mesh_topology(gmsh_api, ring, grid, tmp_path):
    # The ring's wake starts on a wall node and ends free: two geometric points. The
    # grid's four curves meet at its four corners.
    # Nodes of the first curve not on a geometric point: 7 of the ring wall's 8 (node 0
    # starts the wake), 2 of the grid bottom's 4.
    for mesh, corners, wall_only in ((ring, {0, 8}, 7), (grid, {0, 3, 8, 11}, 2)):
        path = tmp_path / "mesh.msh"
        write_mesh(mesh, path)
        gmsh_api.clear()
        gmsh_api.open(str(path))
        points = gmsh_api.model.getEntities(0)
        assert len(points) == len(corners)
        point_nodes = {int(gmsh_api.model.mesh.getNodes(0, tag)[0][0]) - 1 for _, tag in points}
        assert point_nodes == corners
        assert len(gmsh_api.model.getEntities(1)) == len(mesh.curve_names)
        assert len(gmsh_api.model.getEntities(2)) == 1
        xmin, ymin, _, xmax, ymax, _ = gmsh_api.model.getBoundingBox(2, 1)
        assert (xmin, ymin) == tuple(mesh.points.min(axis=0))
        assert (xmax, ymax) == tuple(mesh.points.max(axis=0))
        # Every node is stored once, on the lowest-dimensional entity it lies on.
        assert len(gmsh_api.model.mesh.getNodes(1, 1)[0]) == wall_only
    assert gmsh_api.model.getAdjacencies(1, 3)[1].size == 2  # the grid's top: two ends


def test_msh41_sections_and_tags(grid):
    text = mesh_to_bytes(grid, "msh41").decode()
    sections = [line for line in text.splitlines() if line.startswith("$")]
    assert sections == ["$MeshFormat", "$EndMeshFormat", "$PhysicalNames", "$EndPhysicalNames",
                        "$Entities", "$EndEntities", "$Nodes", "$EndNodes",
                        "$Elements", "$EndElements"]
    assert '2 5 "fluid"' in text and '1 1 "bottom"' in text
    elements_header = text.split("$Elements\n")[1].splitlines()[0]
    n_lines = sum(len(e) for e in grid.boundary_edges.values())
    assert elements_header == f"5 {12 + n_lines} 1 {12 + n_lines}"


# ------------------------------------------------------------------ VTK

def _read_vtk(path, fmt):
    vtk = pytest.importorskip("vtk")
    reader = (vtk.vtkXMLUnstructuredGridReader() if fmt == "vtu"
              else vtk.vtkUnstructuredGridReader())
    reader.SetFileName(str(path))
    reader.Update()
    return reader.GetOutput()


def _cell_array(grid_data, name) -> np.ndarray:
    array = grid_data.GetCellData().GetArray(name)
    assert array is not None, f"cell array {name!r} missing"
    return np.array([array.GetValue(i) for i in range(array.GetNumberOfValues())])


def _strings(grid_data, name) -> list[str]:
    array = grid_data.GetFieldData().GetAbstractArray(name)
    return [array.GetValue(i) for i in range(array.GetNumberOfValues())]


@pytest.mark.parametrize("fmt", ["vtu", "vtk"])
def test_vtk_readers_see_cells_quality_and_curve_ids(fmt, grid, tmp_path):
    path = tmp_path / f"grid.{fmt}"
    write_mesh(grid, path)
    data = _read_vtk(path, fmt)
    n_triangles = grid.n_triangles
    edges = np.concatenate([grid.boundary_edges[name] for name in grid.curve_names])
    n_cells = n_triangles + len(edges)

    assert data.GetNumberOfPoints() == grid.n_points
    assert data.GetNumberOfCells() == n_cells
    points = np.array([data.GetPoint(i) for i in range(grid.n_points)])
    assert np.array_equal(points[:, :2], grid.points)
    types = [data.GetCellType(i) for i in range(n_cells)]
    assert types == [5] * n_triangles + [3] * len(edges)
    first = data.GetCell(0)
    assert [first.GetPointId(k) for k in range(3)] == grid.triangles[0].tolist()
    last = data.GetCell(n_cells - 1)
    assert [last.GetPointId(k) for k in range(2)] == edges[-1].tolist()

    expected = cell_quality(grid)
    for name in ("min_angle", "max_angle", "aspect_ratio"):
        values = _cell_array(data, name)
        np.testing.assert_array_equal(values[:n_triangles], expected[name])
        assert np.isnan(values[n_triangles:]).all()
    # Triangle 0 of the grid, (x0, y0) (x1, y0) (x1, y1), has legs dx and dy.
    corner0, corner1, corner2 = grid.points[grid.triangles[0]]
    dx, dy = corner1[0] - corner0[0], corner2[1] - corner1[1]
    assert _cell_array(data, "min_angle")[0] == pytest.approx(
        math.degrees(math.atan(min(dx, dy) / max(dx, dy))), rel=1e-12)
    assert _cell_array(data, "max_angle")[0] == pytest.approx(90.0, rel=1e-12)

    curve_id = _cell_array(data, "curve_id")
    names = _strings(data, "curve_names")
    assert names == list(grid.curve_names)
    assert _strings(data, "curve_kinds") == [grid.curve_kinds[n] for n in names]
    assert (curve_id[:n_triangles] == -1).all()
    for index, name in enumerate(names):
        lines = np.flatnonzero(curve_id == index)
        assert _edge_set(edges[lines - n_triangles]) == _edge_set(grid.boundary_edges[name])

    layer = _cell_array(data, "layer")
    assert layer[:n_triangles].tolist() == grid.cell_data["layer"].tolist()
    assert (layer[n_triangles:] == -1).all()
    assert (_cell_array(data, "protected")[n_triangles:] == -1).all()
    spacing = _cell_array(data, "spacing")
    np.testing.assert_array_equal(spacing[:n_triangles], grid.cell_data["spacing"])
    assert np.isnan(spacing[n_triangles:]).all()


def test_vtk_names_with_spaces_survive_the_legacy_format(square_mesh, tmp_path):
    mesh = Mesh(square_mesh.points, square_mesh.triangles,
                {"lower wall": [[0, 1]], "rest%": [[1, 3], [3, 2], [2, 0]]},
                {"lower wall": "wall", "rest%": "farfield"},
                cell_data={"wall distance": [0.5, 0.25]})
    for fmt in ("vtk", "vtu"):
        write_mesh(mesh, tmp_path / f"m.{fmt}")
        data = _read_vtk(tmp_path / f"m.{fmt}", fmt)
        assert _strings(data, "curve_names") == ["lower wall", "rest%"]
        assert _cell_array(data, "wall distance")[:2].tolist() == [0.5, 0.25]


def test_vtu_is_small_binary_xml(grid):
    text = mesh_to_bytes(grid, "vtu").decode("ascii")
    assert text.startswith('<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid"')
    assert 'format="binary"' in text and 'format="ascii"' not in text
    assert 'type="Int32" Name="connectivity"' in text


# ------------------------------------------------------------------ JSON

def _assert_same_mesh(actual: Mesh, expected: Mesh) -> None:
    assert actual.points.tobytes() == expected.points.tobytes()
    assert np.array_equal(actual.triangles, expected.triangles)
    assert list(actual.boundary_edges) == list(expected.boundary_edges)
    for name, edges in expected.boundary_edges.items():
        assert np.array_equal(actual.boundary_edges[name], edges)
    assert dict(actual.curve_kinds) == dict(expected.curve_kinds)
    assert list(actual.cell_data) == list(expected.cell_data)
    for name, values in expected.cell_data.items():
        assert actual.cell_data[name].dtype == values.dtype, name
        np.testing.assert_array_equal(actual.cell_data[name], values)
    assert dict(actual.info) == dict(expected.info)


def test_json_round_trip_is_exact(make_grid_mesh, tmp_path):
    rng = np.random.default_rng(3)
    xs = np.sort(rng.random(5)) * 1e-7 + 1.0 / 3.0
    ys = np.sort(rng.standard_normal(4)) * 1e12
    n_triangles = 4 * 3 * 2
    cell_data = {
        "layer": np.arange(n_triangles) % 3 - 1,
        "protected": np.arange(n_triangles) % 2 == 0,
        "odd": np.where(np.arange(n_triangles) % 5 == 0, np.nan, rng.random(n_triangles)),
        "edge": np.r_[np.inf, -np.inf, np.zeros(n_triangles - 2)],
        "pair": rng.random((n_triangles, 2)),
    }
    info = {"engine": "hand", "rows": 3, "timings": {"total": 0.25}, "tags": ["a", "b"]}
    mesh = make_grid_mesh(xs, ys, cell_data=cell_data, info=info)
    path = tmp_path / "mesh.json"
    write_mesh(mesh, path)
    _assert_same_mesh(read_json_mesh(path), mesh)
    text = path.read_text()
    _assert_same_mesh(read_json_mesh(text), mesh)
    _assert_same_mesh(read_json_mesh(text.encode()), mesh)
    _assert_same_mesh(read_json_mesh(json.loads(text)), mesh)
    with open(path, "rb") as handle:
        _assert_same_mesh(read_json_mesh(handle), mesh)


def test_json_is_the_documented_layout(ring):
    document = json.loads(mesh_to_bytes(ring, "json"))  # strict: no NaN literals
    assert document["format"] == "frod.mesh/1"
    assert document["points"] == ring.points.tolist()
    assert document["triangles"] == ring.triangles.tolist()
    assert document["boundaries"]["wake"] == {"kind": "wake", "edges": [[0, 8]]}
    assert document["cell_data"] == {} and document["info"] == {}


def test_json_info_is_made_plain(square_mesh):
    mesh = Mesh(square_mesh.points, square_mesh.triangles, square_mesh.boundary_edges,
                square_mesh.curve_kinds,
                info={"n": np.int64(3), "t": (1, 2), "bad": float("nan"),
                      "arr": np.array([1.5, 2.5]), "obj": object})
    info = json.loads(mesh_to_bytes(mesh, "json"))["info"]
    assert info["n"] == 3 and info["t"] == [1, 2] and info["bad"] is None
    assert info["arr"] == [1.5, 2.5] and info["obj"] == str(object)


def test_empty_mesh_writes_in_every_format():
    empty = Mesh(np.empty((0, 2)), np.empty((0, 3)), {}, {})
    for fmt in ALL_FORMATS:
        assert mesh_to_bytes(empty, fmt)
    _assert_same_mesh(read_json_mesh(mesh_to_bytes(empty, "json")), empty)


@pytest.mark.parametrize("document, message", [
    ('{"format": "frod.geometry/1"}', "frod.mesh/1"),
    ("[1, 2]", "frod.mesh/1"),
    ('{"format": "frod.mesh/1", "points": [[0, 0], [1]], "triangles": []}', "points"),
    ('{"format": "frod.mesh/1", "points": [], "triangles": [[0, 1.5, 2]]}', "triangles"),
    ('{"format": "frod.mesh/1", "points": [], "triangles": [],'
     ' "boundaries": {"w": {"edges": []}}}', "boundaries"),
    ('{"format": "frod.mesh/1", "points": [], "triangles": [],'
     ' "cell_data": {"c": ["x"]}}', "cell_data"),
    ('{"format": "frod.mesh/1", "points": [[0, 0], [1, 0], [0, 1]], "triangles": [[0, 1, 2]],'
     ' "cell_data": {"c": [1, 2]}}', "cell_data"),
    ("{not json", "not a JSON document"),
])
def test_read_json_mesh_explains_bad_documents(document, message):
    with pytest.raises(ValueError, match=message):
        read_json_mesh(document)


# ------------------------------------------------------------------ size

def test_large_mesh_writes_every_format(make_grid_mesh):
    """A 100 000-triangle mesh in every format (not timed: on the 2-core build machine a
    10^6-triangle mesh takes about 0.9 s per format, 2.3 s for legacy VTK)."""
    rng = np.random.default_rng(11)
    mesh = make_grid_mesh(np.sort(rng.random(251)), np.sort(rng.random(201)))
    assert mesh.n_triangles == 100_000
    for fmt in ALL_FORMATS:
        data = mesh_to_bytes(mesh, fmt)
        if fmt == "json":
            _assert_same_mesh(read_json_mesh(data), mesh)
        elif fmt.startswith("msh"):
            assert data.count(b"\n") > mesh.n_points + mesh.n_triangles


def test_text_formats_keep_every_coordinate_bit_for_bit(make_grid_mesh):
    """The text writers format floats with orjson's shortest round-trip text: any double,
    tiny, huge or subnormal, reads back as the same double (Python's float, as Gmsh's and VTK's
    strtod do)."""
    rng = np.random.default_rng(11)
    xs = np.sort(rng.random(40) * 10.0 ** rng.integers(-300, 300, 40))
    xs = np.unique(np.r_[5e-324, 2.2250738585072014e-308, 1e-5, 0.1, 1 / 3, xs, 1.7e308])
    ys = np.sort(rng.standard_normal(3)) * 1e-7
    mesh = make_grid_mesh(xs, ys)
    text = mesh_to_bytes(mesh, "msh22").decode()
    nodes = text.split("$Nodes\n")[1].split("$EndNodes")[0].splitlines()[1:]
    read = np.array([[float(v) for v in line.split()[1:3]] for line in nodes])
    assert read.tobytes() == mesh.points.tobytes()
    assert "nan" not in text and "null" not in text


def test_compiled_rows_fall_back_to_repr_for_values_json_cannot_hold():
    from mesher_core.io._text_cy import format_rows

    floats = np.array([[1e-5, np.nan], [np.inf, -0.0]])
    ints = np.array([[1], [2]], dtype=np.int64)
    args = ([b"", b" ", b" ", b"\n"], np.array([0, 1, 1], dtype=np.int8),
            np.array([0, 0, 1], dtype=np.intp), ints, floats)
    import orjson

    fast = format_rows(*args, orjson.dumps(floats, option=orjson.OPT_SERIALIZE_NUMPY))
    assert fast == b"1 0.00001 nan\n2 inf -0.0\n"
    assert format_rows(*args) == b"1 1e-05 nan\n2 inf -0.0\n"
    with pytest.raises(ValueError):
        format_rows(*args, b"[[1.0]]")


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(min_value=-2**63, max_value=2**63 - 1), min_size=1, max_size=40))
def test_compiled_rows_write_integers_as_percent_d_does(values):
    """The C writer's integers, two digits at a time, against Python's ``%d``, at every
    length and at both ends of int64."""
    from mesher_core.io._text_cy import format_rows

    values = values + [0, 9, 10, 99, 100, -1, -10, -100, 2**63 - 1, -2**63]
    ints = np.array(values, dtype=np.int64).reshape(-1, 1)
    text = format_rows([b"<", b">\n"], np.array([0], dtype=np.int8), np.array([0], dtype=np.intp),
                       ints, np.zeros((len(values), 0)))
    assert text == "".join("<%d>\n" % v for v in values).encode("ascii")
