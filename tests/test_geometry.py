"""The ``frod.geometry/1`` loader: every rule of docs/geometry-format.md, exact topology, speed.

Error tests start from one valid document (:func:`base_document`: a far-field box around a
square wall with a wake leaving it) and break exactly one rule each, then check that the error
names the right curve, point index and JSON pointer.
"""

from __future__ import annotations

import copy
import itertools
from fractions import Fraction
import json
import math
import time
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mesher_core import Geometry, GeometryError, Layers, generate, load_geometry
from mesher_core._crossings_cy import first_conflict
from mesher_core._geometry import FORMAT, _exact_sum, _signed_area
from mesher_core.kernel._predicates_cy import orient2d_py

Document = dict[str, Any]


def box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    """Counter-clockwise rectangle corners."""
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def base_document() -> Document:
    """A valid document exercising every field; the error cases each break one rule of it."""
    return {
        "format": FORMAT,
        "curves": [
            {"name": "farfield", "kind": "farfield", "points": box(-10, -10, 10, 10)},
            {"name": "body", "kind": "wall", "closed": True,
             "points": [[0, 0], [1, 0], [1, 0.5], [1, 1], [0, 1]]},
            {"name": "wake", "kind": "wake", "points": [[1, 0.5], [2, 0.5], [3, 0.5]]},
        ],
        "layers": {"thickness": 0.1, "max_aspect_ratio": 100},
        "disconnect": [["body", "farfield"]],
        "tolerance": 0.6,
    }


def channel_document() -> Document:
    """A unit square channel made of four open curves chained end to end."""
    return {"format": FORMAT, "curves": [
        {"name": "bottom", "kind": "wall", "closed": False, "points": [[0, 0], [0.5, 0], [1, 0]]},
        {"name": "outlet", "kind": "boundary", "closed": False, "points": [[1, 0], [1, 1]]},
        {"name": "top", "kind": "boundary", "closed": False, "points": [[1, 1], [0, 1]]},
        {"name": "inlet", "kind": "boundary", "closed": False, "points": [[0, 1], [0, 0]]},
    ]}


def curve_named(document: Document, name: str) -> dict[str, Any]:
    return next(c for c in document["curves"] if c["name"] == name)


def test_base_documents_are_valid() -> None:
    geometry = load_geometry(base_document())
    assert [c.name for c in geometry.curves] == ["farfield", "body", "wake"]
    assert geometry.fluid_area() == pytest.approx(400 - 1)
    assert load_geometry(channel_document()).fluid_area() == pytest.approx(1)


# --------------------------------------------------------------------------------------------
# The shared geometries
# --------------------------------------------------------------------------------------------

def test_every_shared_geometry_loads(shared_dir: Path) -> None:
    files = sorted((shared_dir / "geometries").glob("*.json"))
    assert files, "no shared geometries found"
    for path in files:
        raw = json.loads(path.read_text())
        geometry = load_geometry(path)
        assert [c.name for c in geometry.curves] == [c["name"] for c in raw["curves"]]
        assert [c.kind for c in geometry.curves] == [c["kind"] for c in raw["curves"]]
        graph = geometry.boundary_graph()
        assert len(graph.segments) == sum(c.n_segments for c in geometry.curves)
        assert geometry.fluid_area() > 0
        assert sum(loop.depth == 0 for loop in geometry.loops()) == 1


def test_naca0012_euler_is_a_wall_inside_a_farfield(shared_dir: Path) -> None:
    geometry = load_geometry(shared_dir / "geometries" / "naca0012-euler.json")
    assert [(c.kind, c.closed, len(c.points)) for c in geometry.curves] == [
        ("farfield", True, 64), ("wall", True, 198)]
    assert geometry.layers is None and geometry.disconnect == ()
    assert geometry.tolerance == 0.6
    assert geometry.nesting_depth() == {"farfield": 0, "aerofoil": 1}
    # A NACA 0012 section of unit chord encloses about 0.0817 (0.685 * thickness * chord).
    aerofoil = next(loop for loop in geometry.loops() if loop.depth == 1)
    assert aerofoil.area == pytest.approx(0.0817, abs=5e-4)


def test_channel_bump_chains_close_into_one_loop(shared_dir: Path) -> None:
    geometry = load_geometry(shared_dir / "geometries" / "channel-bump-ns.json")
    assert [(c.name, c.kind, c.closed) for c in geometry.curves] == [
        ("bottom", "wall", False), ("outlet", "boundary", False),
        ("top", "boundary", False), ("inlet", "boundary", False)]
    assert geometry.layers == Layers(thickness=0.1, max_aspect_ratio=50)
    (loop,) = geometry.loops()
    assert loop.curves == (0, 1, 2, 3) and loop.flipped == (False,) * 4 and loop.depth == 0
    graph = geometry.boundary_graph()
    n_points = sum(len(c.points) for c in geometry.curves)
    assert len(graph.points) == n_points - 4  # the four corners are shared
    nodes = graph.curve_nodes
    for k in range(4):
        assert nodes[k][-1] == nodes[(k + 1) % 4][0]
    # Every node of the loop has exactly two loop segments: the chain is closed.
    assert np.all(np.bincount(graph.segments.ravel()) == 2)
    assert len(loop.nodes) == len(graph.points)
    assert 0 < 3.0 - geometry.fluid_area() < 0.1  # the channel minus a small bump


def test_naca0012_wake_starts_on_the_trailing_edge_node(shared_dir: Path) -> None:
    geometry = load_geometry(shared_dir / "geometries" / "naca0012-wake-ns.json")
    assert [(c.name, c.kind, c.closed) for c in geometry.curves] == [
        ("farfield", "farfield", True), ("aerofoil", "wall", True), ("wake", "wake", False)]
    graph = geometry.boundary_graph()
    aerofoil, wake = geometry.curve("aerofoil"), geometry.curve("wake")
    trailing_edge = int(np.argmax(aerofoil.points[:, 0]))
    assert tuple(aerofoil.points[trailing_edge]) == (1.0, 0.0)
    assert graph.curve_nodes[2][0] == graph.curve_nodes[1][trailing_edge]
    assert len(graph.points) == 64 + 318 + 70 - 1
    assert not graph.loop_segment[graph.segment_curve == 2].any()
    assert graph.loop_segment[graph.segment_curve != 2].all()
    assert wake.points[-1, 0] > 10 and geometry.layers.max_aspect_ratio == 1000


def test_three_element_disconnect_pairs(shared_dir: Path) -> None:
    for name in ("three-element-euler.json", "three-element-ns.json"):
        geometry = load_geometry(shared_dir / "geometries" / name)
        assert geometry.disconnect == (("main", "flap"), ("slat", "main"))
        assert geometry.nesting_depth() == {"farfield": 0, "slat": 1, "main": 1, "flap": 1}


def test_square_hole_fluid_area(shared_dir: Path) -> None:
    geometry = load_geometry(shared_dir / "geometries" / "square-hole.json")
    hole = geometry.curve("hole").points
    hole_area = 0.5 * abs(np.sum(hole[:, 0] * np.roll(hole[:, 1], -1)
                                 - np.roll(hole[:, 0], -1) * hole[:, 1]))
    assert geometry.fluid_area() == pytest.approx(1.0 - hole_area, rel=1e-12)


def _exact_twice_area(polygon: np.ndarray) -> Fraction:
    ring = [(Fraction(float(x)), Fraction(float(y))) for x, y in polygon]
    return sum((a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:] + ring[:1])),
               Fraction(0))


# Doubles of every scale the loader accepts (magnitudes 1e-40 to 1e100, or zero).
wide_doubles = st.one_of(
    st.just(0.0),
    st.builds(lambda m, e: math.ldexp(m, e), st.floats(-1.0, 1.0, allow_nan=False),
              st.integers(-130, 330)).filter(lambda v: v == 0.0 or 1e-40 <= abs(v) <= 1e100))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(wide_doubles, wide_doubles), min_size=3, max_size=40))
def test_signed_area_is_exact_then_rounded(corners: list[tuple[float, float]]) -> None:
    polygon = np.array(corners, dtype=np.float64)
    assert _signed_area(polygon) == float(_exact_twice_area(polygon) / 2)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, max_value=1e300,
                          min_value=-1e300), max_size=2000),
       st.integers(0, 3))
def test_exact_sum_is_correctly_rounded(values: list[float], copies: int) -> None:
    # copies of the values, some negated: long sums with heavy cancellation
    terms = np.array(values * (copies + 1) + [-v for v in values[: len(values) // 2]])
    assert _exact_sum(terms) == math.fsum(terms.tolist())


def test_fluid_area_is_exact_with_far_vertices_and_holes() -> None:
    """Loops far from the origin (x ~ 1e16, where the doubles are 2 apart) with an island in
    a hole: each loop counts with the sign of its depth, the total is rounded once."""
    x0 = 1e16
    outer = box(x0 - 64, -16.0, x0 + 64, 16.25)
    hole = box(x0 - 32, -8.0, x0 + 32, 8.125)[::-1]          # clockwise on purpose
    island = box(x0 - 2, -0.5, x0 + 2, 0.75)
    geometry = load_geometry({"format": FORMAT, "curves": [
        {"name": "far", "kind": "farfield", "points": outer},
        {"name": "hole", "kind": "wall", "points": hole},
        {"name": "island", "kind": "wall", "points": island}]})
    assert [loop.depth for loop in geometry.loops()] == [0, 1, 2]
    exact = sum(sign * abs(_exact_twice_area(np.array(loop))) / 2
                for sign, loop in ((1, outer), (-1, hole), (1, island)))
    assert exact == 128 * 32.25 - 64 * 16.125 + 4 * 1.25
    assert geometry.fluid_area() == float(exact)


def test_fluid_area_of_a_million_nodes_is_fast() -> None:
    n = 1_000_000
    angles = 2 * np.pi * np.arange(n) / n
    polygon = np.column_stack((np.cos(angles), np.sin(angles)))
    started = time.perf_counter()
    area = _signed_area(polygon)
    seconds = time.perf_counter() - started
    assert area == pytest.approx(math.pi, rel=1e-10)
    assert seconds < 2.0, f"{seconds:.2f} s"


def test_shared_geometries_round_trip(shared_dir: Path) -> None:
    for path in sorted((shared_dir / "geometries").glob("*.json")):
        geometry = load_geometry(path)
        text = json.dumps(geometry.to_dict(), allow_nan=False)
        assert_same_geometry(load_geometry(text), geometry)


def assert_same_geometry(got: Geometry, expected: Geometry) -> None:
    assert [(c.name, c.kind, c.closed) for c in got.curves] == [
        (c.name, c.kind, c.closed) for c in expected.curves]
    for a, b in zip(got.curves, expected.curves):
        np.testing.assert_array_equal(a.points, b.points)
    assert got.layers == expected.layers
    assert got.disconnect == expected.disconnect
    assert got.tolerance == expected.tolerance


# --------------------------------------------------------------------------------------------
# Sources, defaults, normalisation
# --------------------------------------------------------------------------------------------

def test_every_kind_of_source_gives_the_same_geometry(tmp_path: Path) -> None:
    document = base_document()
    text = json.dumps(document)
    path = tmp_path / "g.json"
    path.write_text(text)
    expected = load_geometry(document)
    for source in (text, text.encode(), "  \n" + text, str(path), path):
        assert_same_geometry(load_geometry(source), expected)
    with_array = copy.deepcopy(document)
    curve_named(with_array, "body")["points"] = np.array(curve_named(document, "body")["points"])
    assert_same_geometry(load_geometry(with_array), expected)


def test_unreadable_sources() -> None:
    with pytest.raises(GeometryError, match="cannot read geometry file"):
        load_geometry("/nonexistent/geometry.json")
    with pytest.raises(TypeError):
        load_geometry(42)  # type: ignore[arg-type]


def test_defaults_and_normalisation() -> None:
    document = base_document()
    del document["layers"], document["disconnect"], document["tolerance"]
    body = curve_named(document, "body")
    del body["closed"]
    body["points"].append([0, 0])  # a repeated closing point is dropped
    body["points"][0] = [-0.0, 0]
    geometry = load_geometry(document)
    assert geometry.layers is None and geometry.disconnect == () and geometry.tolerance == 0.6
    assert geometry.curve("body").closed and not geometry.curve("wake").closed
    assert len(geometry.curve("body").points) == 5
    assert math.copysign(1.0, geometry.curve("body").points[0, 0]) == 1.0
    assert load_geometry(dict(document, layers=None)).layers is None
    layered = load_geometry(dict(document, layers={"thickness": 0.2, "max_aspect_ratio": 1,
                                                   "law": "supercircle"}))
    assert layered.layers == Layers(0.2, 1.0, "supercircle")
    assert load_geometry(base_document()).layers.law == "exact"


def test_rounding_noise_below_the_exact_range_reads_as_zero() -> None:
    # exp(-40 (x - 1)**2) of a bump at x = 3 is 4.1e-41: finite, valid, and read as 0 (it
    # would underflow the predicates); only a curve too small to tell it from 0 is refused
    document = base_document()
    curve_named(document, "body")["points"][1] = [1, 4.097e-41]
    body = load_geometry(document).curve("body").points
    np.testing.assert_array_equal(body, load_geometry(base_document()).curve("body").points)
    assert generate(document).n_triangles > 0


def test_curve_lookup() -> None:
    geometry = load_geometry(base_document())
    assert geometry.curve("wake") is geometry.curves[2]
    assert geometry.curve_index("body") == 1
    with pytest.raises(KeyError):
        geometry.curve("nope")


def test_points_are_read_only_copies() -> None:
    document = base_document()
    source_points = np.array(curve_named(document, "body")["points"], dtype=float)
    curve_named(document, "body")["points"] = source_points
    geometry = load_geometry(document)
    source_points[0, 0] = 99.0
    assert geometry.curve("body").points[0, 0] == 0.0
    with pytest.raises(ValueError):
        geometry.curve("body").points[0, 0] = 1.0


# --------------------------------------------------------------------------------------------
# The boundary graph
# --------------------------------------------------------------------------------------------

def test_boundary_graph_of_the_base_document() -> None:
    geometry = load_geometry(base_document())
    graph = geometry.boundary_graph()
    assert geometry.boundary_graph() is graph  # cached
    # Nodes numbered curve by curve; the wake's first point is the body's node 2.
    np.testing.assert_array_equal(graph.curve_nodes[0], [0, 1, 2, 3])
    np.testing.assert_array_equal(graph.curve_nodes[1], [4, 5, 6, 7, 8])
    np.testing.assert_array_equal(graph.curve_nodes[2], [6, 9, 10])
    assert graph.points.shape == (11, 2) and graph.points.dtype == np.float64
    np.testing.assert_array_equal(graph.segments[:4], [[0, 1], [1, 2], [2, 3], [3, 0]])
    np.testing.assert_array_equal(graph.segments[4:9], [[4, 5], [5, 6], [6, 7], [7, 8], [8, 4]])
    np.testing.assert_array_equal(graph.segments[9:], [[6, 9], [9, 10]])
    np.testing.assert_array_equal(graph.segment_curve, [0] * 4 + [1] * 5 + [2] * 2)
    np.testing.assert_array_equal(graph.loop_segment, [True] * 9 + [False] * 2)
    assert graph.segments.dtype == np.int64 and graph.segment_curve.dtype == np.int64
    for index, curve in enumerate(geometry.curves):
        np.testing.assert_array_equal(graph.points[graph.curve_nodes[index]], curve.points)
    for array in (graph.points, graph.segments, graph.segment_curve, graph.loop_segment,
                  *graph.curve_nodes):
        assert not array.flags.writeable


def test_chains_may_run_either_way() -> None:
    document = channel_document()
    top = curve_named(document, "top")
    top["points"] = top["points"][::-1]
    geometry = load_geometry(document)
    (loop,) = geometry.loops()
    assert loop.flipped == (False, False, True, False)
    assert loop.signed_area == pytest.approx(1.0)
    graph = geometry.boundary_graph()
    assert len(graph.points) == 5
    assert geometry.fluid_area() == pytest.approx(1.0)


def test_single_open_curve_closing_on_itself_is_a_loop() -> None:
    document = {"format": FORMAT, "curves": [
        {"name": "ring", "kind": "boundary", "closed": False,
         "points": [[0, 0], [2, 0], [2, 2], [0, 2], [0, 0]]}]}
    geometry = load_geometry(document)
    assert geometry.fluid_area() == pytest.approx(4.0)
    assert len(geometry.boundary_graph().points) == 4


def test_islands_inside_holes_count_as_fluid() -> None:
    document = {"format": FORMAT, "curves": [
        {"name": "outer", "kind": "farfield", "points": box(0, 0, 10, 10)},
        {"name": "hole", "kind": "wall", "points": box(2, 2, 8, 8)[::-1]},
        {"name": "island", "kind": "wall", "points": box(4, 4, 6, 6)},
    ]}
    geometry = load_geometry(document)
    assert geometry.nesting_depth() == {"outer": 0, "hole": 1, "island": 2}
    assert geometry.fluid_area() == pytest.approx(100 - 36 + 4)
    loops = geometry.loops()
    assert loops[1].signed_area == pytest.approx(-36.0)


def test_many_holes_nest_at_depth_one() -> None:
    curves = [{"name": "outer", "kind": "farfield", "points": box(0, 0, 300, 300)}]
    for i, j in itertools.product(range(30), range(30)):
        curves.append({"name": f"hole_{i}_{j}", "kind": "wall",
                       "points": box(10 * i + 1, 10 * j + 1, 10 * i + 6, 10 * j + 6)})
    geometry = load_geometry({"format": FORMAT, "curves": curves})
    depths = geometry.nesting_depth()
    assert depths.pop("outer") == 0 and set(depths.values()) == {1}
    assert geometry.fluid_area() == pytest.approx(300 ** 2 - 900 * 25)


# --------------------------------------------------------------------------------------------
# One test per rule of the format
# --------------------------------------------------------------------------------------------

class Case(NamedTuple):
    """One broken rule: how to break the base document and what the error must say.

    Where the sweep may meet either of two offending segments first, ``point`` lists the
    acceptable indices and ``pointer`` has a ``{point}`` placeholder.
    """

    mutate: Callable[[Document], Any]  # changes the document in place, or returns a source
    pointer: str
    curve: str | None
    point: int | None | tuple[int, ...]
    detail: str  # a fragment of the error's detail


BASE_CURVES = ("farfield", "body", "wake")


def _parent(document: Document, path: tuple) -> Any:
    """The container of ``path``'s last key; a path starting with a curve name enters that curve."""
    target: Any = curve_named(document, path[0]) if path[0] in BASE_CURVES else document
    for key in path[1 if path[0] in BASE_CURVES else 0:-1]:
        target = target[key]
    return target


def _set(path: tuple, value: Any) -> Callable[[Document], None]:
    def mutate(document: Document) -> None:
        _parent(document, path)[path[-1]] = value
    return mutate


def _delete(path: tuple) -> Callable[[Document], None]:
    def mutate(document: Document) -> None:
        del _parent(document, path)[path[-1]]
    return mutate


def _text(text: str) -> Callable[[Document], str]:
    return lambda document: text


def _json_with(marker: str, literal: str) -> Callable[[Document], str]:
    """The base document as JSON text with the number ``marker`` replaced by ``literal``."""
    def mutate(document: Document) -> str:
        curve_named(document, "body")["points"][3] = [1, 123456.5]
        return json.dumps(document).replace(marker, literal)
    return mutate


def _add_curve(curve: dict) -> Callable[[Document], None]:
    return lambda document: document["curves"].append(curve)


def _replace_points(name: str, points: list) -> Callable[[Document], None]:
    return _set((name, "points"), points)


# Crosses the body's segment 1 twice: with its segment 0 and with its segment 2.
FLAP_ACROSS_BODY = {"name": "flap", "kind": "wall", "points": [[0.5, 0.2], [1.5, 0.1], [1.5, 0.3]]}

CASES: dict[str, Case] = {
    # invalid JSON, wrong top-level structure
    "invalid json": Case(_text('{"format": "frod.geometry/1",\n "curves": [}'), "", None, None,
                         "invalid JSON: Expecting value at line 2, column 13"),
    "not utf-8": Case(lambda d: b'{"format": "\xff"}', "", None, None, "not UTF-8"),
    "not an object": Case(_text("[1, 2]"), "", None, None, "must be a JSON object"),
    "repeated key": Case(_text('{"format": "frod.geometry/1", "format": "x", "curves": []}'),
                         "/format", None, None, "given twice"),
    # format
    "wrong format": Case(_set(("format",), "frod.geometry/2"), "/format", None, None,
                         "format must be 'frod.geometry/1'"),
    "format not a string": Case(_set(("format",), 1), "/format", None, None, "format must be"),
    "missing format": Case(_delete(("format",)), "/format", None, None,
                           "missing required field 'format'"),
    # unknown fields
    "unknown top field": Case(_set(("colour",), "red"), "/colour", None, None,
                              "unknown field 'colour'"),
    "unknown curve field": Case(_set(("body", "spacing"), 0.1), "/curves/1/spacing", "body", None,
                                "unknown field 'spacing'"),
    "unknown layers field": Case(_set(("layers", "growth"), 1.2), "/layers/growth", None, None,
                                 "unknown field 'growth'"),
    "pointer escapes key": Case(_set(("a/b~c",), 1), "/a~1b~0c", None, None, "unknown field"),
    # curves and their fields: types
    "curves not a list": Case(_set(("curves",), {"a": 1}), "/curves", None, None,
                              "curves must be a list"),
    "curve not an object": Case(_add_curve([1, 2]), "/curves/3", None, None,
                                "a curve must be a JSON object"),
    "missing points": Case(_delete(("body", "points")), "/curves/1/points", "body", None,
                           "missing required field 'points'"),
    "missing kind": Case(_delete(("body", "kind")), "/curves/1/kind", "body", None,
                         "missing required field 'kind'"),
    "name not a string": Case(_set(("body", "name"), 5), "/curves/1/name", None, None,
                              "name must be a string"),
    "closed not a bool": Case(_set(("body", "closed"), 1), "/curves/1/closed", "body", None,
                              "closed must be true or false"),
    "points not a list": Case(_replace_points("body", "0,0 1,0"), "/curves/1/points", "body",
                              None, "points must be a list"),
    "point not a pair": Case(_replace_points("body", [[0, 0], [1, 0, 0], [1, 1]]),
                             "/curves/1/points/1", "body", 1, "a point must be a pair"),
    "point is a number": Case(_replace_points("body", [[0, 0], [1, 0], 7]),
                              "/curves/1/points/2", "body", 2, "a point must be a pair"),
    "coordinate is a string": Case(_replace_points("body", [[0, 0], [1, "0"], [1, 1]]),
                                   "/curves/1/points/1/1", "body", 1, "must be a number"),
    "coordinate is a bool": Case(_replace_points("body", [[0, 0], [True, 0], [1, 1]]),
                                 "/curves/1/points/1/0", "body", 1, "must be a number"),
    "coordinate is null": Case(_replace_points("body", [[0, 0], [1, 0], [1, None]]),
                               "/curves/1/points/2/1", "body", 2, "must be a number"),
    "bool array of points": Case(_replace_points("body", np.ones((4, 2), dtype=bool)),
                                 "/curves/1/points", "body", None, "array of numbers"),
    # non-finite coordinates
    "NaN literal": Case(_json_with("123456.5", "NaN"), "/curves/1/points/3/1", "body", 3,
                        "not finite"),
    "Infinity literal": Case(_json_with("123456.5", "-Infinity"), "/curves/1/points/3/1",
                             "body", 3, "not finite"),
    "overflowing literal": Case(_json_with("123456.5", "1e999"), "/curves/1/points/3/1",
                                "body", 3, "not finite"),
    "huge integer": Case(_json_with("123456.5", "1" + "0" * 400), "/curves/1/points/3/1",
                         "body", 3, "not finite"),
    "nan in a dict": Case(_replace_points("wake", [[1, 0.5], [2, math.nan]]),
                          "/curves/2/points/1/1", "wake", 1, "not finite"),
    "beyond the exact range": Case(_replace_points("wake", [[1, 0.5], [1e300, 0.5]]),
                                   "/curves/2/points/1/0", "wake", 1, "exceeds the limit"),
    "below the exact range": Case(_replace_points("wake", [[1e-30, 5e-31], [1.5e-30, 1e-297]]),
                                  "/curves/2/points/1/1", "wake", 1, "below 1e-40"),
    # too few points
    "closed curve of two points": Case(_replace_points("body", [[0, 0], [1, 0]]),
                                       "/curves/1/points", "body", None, "at least 3 points"),
    "two points and the repeat": Case(_replace_points("body", [[0, 0], [1, 0], [0, 0]]),
                                      "/curves/1/points", "body", None,
                                      "at least 3 points, got 2"),
    "open curve of one point": Case(_replace_points("wake", [[1, 0.5]]), "/curves/2/points",
                                    "wake", None, "at least 2 points"),
    # zero-length segments
    "repeated point": Case(_replace_points("body", [[0, 0], [1, 0], [1, 0], [1, 1], [0, 1]]),
                           "/curves/1/points/2", "body", 2, "point 2 repeats point 1"),
    "repeated closing point twice": Case(
        _replace_points("body", [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0], [0, 0]]),
        "/curves/1/points/4", "body", 4, "zero-length segment: point 4 repeats point 0"),
    "repeated wake point": Case(_replace_points("wake", [[1, 0.5], [2, 0.5], [2, 0.5]]),
                                "/curves/2/points/2", "wake", 2, "zero-length segment"),
    # kinds, closed wakes
    "unknown kind": Case(_set(("body", "kind"), "inlet"), "/curves/1/kind", "body", None,
                         "unknown kind 'inlet'"),
    "kind not a string": Case(_set(("body", "kind"), 3), "/curves/1/kind", "body", None,
                              "unknown kind 3"),
    "closed wake": Case(_set(("wake", "closed"), True), "/curves/2/closed", "wake", None,
                        "a wake must be an open curve"),
    # names
    "duplicate name": Case(_set(("wake", "name"), "body"), "/curves/2/name", "body", None,
                           "duplicate curve name 'body'"),
    "name starts with a digit": Case(_set(("body", "name"), "1body"), "/curves/1/name", None,
                                     None, "invalid name '1body'"),
    "name with a space": Case(_set(("body", "name"), "main body"), "/curves/1/name", None,
                              None, "invalid name"),
    "empty name": Case(_set(("body", "name"), ""), "/curves/1/name", None, None, "invalid name"),
    "non-ascii name": Case(_set(("body", "name"), "aile_é"), "/curves/1/name", None, None,
                           "invalid name"),
    "name too long": Case(_set(("body", "name"), "b" * 65), "/curves/1/name", None, None,
                          "longer than 64 characters"),
    # disconnect
    "disconnect unknown curve": Case(_set(("disconnect",), [["body", "flap"]]),
                                     "/disconnect/0/1", None, None,
                                     "disconnect names unknown curve 'flap'"),
    "disconnect same curve": Case(_set(("disconnect",), [["body", "body"]]), "/disconnect/0",
                                  "body", None, "with itself"),
    "disconnect triple": Case(_set(("disconnect",), [["body", "wake", "farfield"]]),
                              "/disconnect/0", None, None, "pair of curve names"),
    "disconnect not a list": Case(_set(("disconnect",), "body,wake"), "/disconnect", None,
                                  None, "disconnect must be a list"),
    "disconnect number": Case(_set(("disconnect",), [["body", 2]]), "/disconnect/0/1", None,
                              None, "must name curves"),
    # parameters out of range
    "tolerance too small": Case(_set(("tolerance",), 0.4), "/tolerance", None, None,
                                "tolerance must be in [0.5, 1.0], got 0.4"),
    "tolerance too large": Case(_set(("tolerance",), 1.01), "/tolerance", None, None,
                                "tolerance must be in"),
    "tolerance is a bool": Case(_set(("tolerance",), True), "/tolerance", None, None,
                                "tolerance must be a number"),
    "tolerance is NaN": Case(_set(("tolerance",), math.nan), "/tolerance", None, None,
                             "tolerance must be finite"),
    "layers not an object": Case(_set(("layers",), [0.1, 100]), "/layers", None, None,
                                 "layers must be an object"),
    "zero thickness": Case(_set(("layers", "thickness"), 0), "/layers/thickness", None, None,
                           "layers.thickness must be > 0"),
    "negative thickness": Case(_set(("layers", "thickness"), -0.1), "/layers/thickness", None,
                               None, "must be > 0"),
    "infinite thickness": Case(_set(("layers", "thickness"), math.inf), "/layers/thickness",
                               None, None, "must be finite"),
    "thickness as a string": Case(_set(("layers", "thickness"), "0.1"), "/layers/thickness",
                                  None, None, "must be a number"),
    "missing thickness": Case(_delete(("layers", "thickness")), "/layers/thickness", None, None,
                              "missing required field 'thickness'"),
    "aspect ratio below one": Case(_set(("layers", "max_aspect_ratio"), 0.5),
                                   "/layers/max_aspect_ratio", None, None, "must be >= 1"),
    "aspect ratio is a bool": Case(_set(("layers", "max_aspect_ratio"), False),
                                   "/layers/max_aspect_ratio", None, None, "must be a number"),
    "unknown law": Case(_set(("layers", "law"), "linear"), "/layers/law", None, None,
                        "unknown layers.law 'linear'"),
    # crossing and touching
    "curves cross": Case(_add_curve(FLAP_ACROSS_BODY), "/curves/3/points/{point}", "flap",
                         (0, 2), "curve 'flap' crosses curve 'body'"),
    "curve crosses itself": Case(_replace_points("body", [[0, 0], [1, 1], [1, 0.5], [1, 0],
                                                          [0, 1]]),
                                 "/curves/1/points/3", "body", 3,
                                 "curve 'body' crosses itself (segments 0 and 3)"),
    "vertex on a segment": Case(_add_curve({"name": "flap", "kind": "wall",
                                            "points": [[1, 0.25], [2, 0], [2, 0.3]]}),
                                "/curves/3/points/{point}", "flap", (0, 2),
                                "curve 'flap' touches curve 'body'"),
    "shared vertex": Case(_add_curve({"name": "flap", "kind": "wall",
                                      "points": [[1, 1], [2, 1], [2, 2]]}),
                          "/curves/3/points/0", "flap", 0,
                          "curve 'flap' touches curve 'body' (point 0 of 'flap' is point 3 "
                          "of 'body')"),
    "curve touches itself": Case(_replace_points("body", [[0, 0], [1, 0], [0.5, 0.5], [1, 1],
                                                          [0, 1], [0.5, 0.5]]),
                                 "/curves/1/points/5", "body", 5,
                                 "curve 'body' touches itself: point 5 repeats point 2"),
    "collinear overlap": Case(_add_curve({"name": "flap", "kind": "wall",
                                          "points": [[1, 0.6], [1, 0.9], [2, 0.7]]}),
                              "/curves/3/points/{point}", "flap", (0, 1, 2), "curve 'body'"),
    "folded back segment": Case(_replace_points("wake", [[1, 0.5], [3, 0.5], [2, 0.5]]),
                                "/curves/2/points/1", "wake", 1,
                                "curve 'wake' overlaps itself (segments 0 and 1)"),
    "wake along the wall": Case(_replace_points("wake", [[1, 0.5], [1, 0.7], [2, 0.9]]),
                                "/curves/2/points/0", "wake", 0,
                                "curve 'wake' overlaps curve 'body'"),
    "wake ends on the wall": Case(_replace_points("wake", [[1, 0.5], [2, 0.5], [2, 2], [0, 1]]),
                                  "/curves/2/points/3", "wake", 3,
                                  "curve 'wake' touches curve 'body' (point 3 of 'wake' is "
                                  "point 4 of 'body')"),
    # one point written twice with rounding in between (exact comparison sees two points)
    "wake start rounded off its wall node": Case(
        _replace_points("wake", [[math.nextafter(1.0, 2.0), 0.5], [2, 0.5], [3, 0.5]]),
        "/curves/2/points/0", "wake", 0,
        "curve 'wake' nearly touches curve 'body': point 0 is 2.2e-16 from point 2 of 'body'"),
    "closing point rounded": Case(_replace_points("body", [[0, 0], [1, 0], [1, 0.5], [1, 1],
                                                           [0, 1], [1e-17, 0]]),
                                  "/curves/1/points/5", "body", 5,
                                  "curve 'body' has a face 1e-17 long (points 0 to 5) beside "
                                  "faces of 1: one point written twice?"),
    "wake starts on the farfield": Case(_replace_points("wake", [[10, 10], [5, 5]]),
                                        "/curves/2/points/0", "wake", 0,
                                        "a wake may start only on a wall node"),
    "two wakes from one node": Case(_add_curve({"name": "wake2", "kind": "wake",
                                                "points": [[1, 0.5], [2, 2]]}),
                                    "/curves/3/points/0", "wake2", 0,
                                    "starts on the same node as wake 'wake'"),
    # domain
    "no curves": Case(lambda d: d.update(curves=[], disconnect=[]), "/curves", None, None,
                      "no enclosing loop"),
    "only a wake": Case(lambda d: d.update(curves=[curve_named(d, "wake")], disconnect=[]),
                        "/curves", None, None, "no enclosing loop"),
    "two outermost loops": Case(_add_curve({"name": "island", "kind": "wall",
                                            "points": box(20, 0, 21, 1)}),
                                "/curves/3", "island", None,
                                "curve 'island' lies outside the loop of 'farfield'"),
    "body outside the farfield": Case(_replace_points("farfield", box(5, 5, 10, 10)),
                                      "/curves/1", "body", None, "lies outside the loop"),
    "open curve not chained": Case(_add_curve({"name": "fence", "kind": "boundary",
                                               "closed": False, "points": [[3, 3], [4, 4]]}),
                                   "/curves/3/points/0", "fence", 0,
                                   "does not chain into a closed loop"),
    "open end meets a wake start only": Case(
        lambda d: d.update(curves=[
            {"name": "farfield", "kind": "farfield", "points": box(-10, -10, 10, 10)},
            {"name": "plate", "kind": "wall", "closed": False, "points": [[0, 0], [1, 0]]},
            {"name": "wake", "kind": "wake", "points": [[1, 0], [2, 0]]}], disconnect=[]),
        "/curves/1/points/0", "plate", 0, "does not chain into a closed loop"),
    "wake outside the farfield": Case(_add_curve({"name": "shock", "kind": "wake",
                                                  "points": [[11, 0], [12, 0]]}),
                                      "/curves/3/points/0", "shock", 0,
                                      "wake 'shock' lies outside the fluid"),
    "wake inside the body": Case(_replace_points("wake", [[0.2, 0.2], [0.8, 0.8]]),
                                 "/curves/2/points/0", "wake", 0, "lies outside the fluid"),
    "wake into the body": Case(_replace_points("wake", [[1, 0.5], [0.5, 0.5]]),
                               "/curves/2/points/1", "wake", 1, "lies outside the fluid"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_each_broken_rule_is_reported_with_its_location(name: str) -> None:
    case = CASES[name]
    document = base_document()
    source = case.mutate(document)
    with pytest.raises(GeometryError) as caught:
        load_geometry(document if source is None else source)
    error = caught.value
    assert case.detail in error.detail
    assert error.curve == case.curve
    if isinstance(case.point, tuple):
        assert error.point in case.point
    else:
        assert error.point == case.point
    assert error.pointer == case.pointer.format(point=error.point)
    message = str(error)
    assert "\n" not in message and len(message) < 200
    if error.curve is not None:
        assert message.startswith(f"curve {error.curve!r}")


def test_error_message_is_one_line_naming_both_segments() -> None:
    document = base_document()
    document["curves"].append(FLAP_ACROSS_BODY)
    with pytest.raises(GeometryError) as caught:
        load_geometry(document)
    k = caught.value.point
    assert str(caught.value) == (f"curve 'flap', point {k}: curve 'flap' crosses curve 'body' "
                                 f"(segment {k} of 'flap', segment 1 of 'body')")


def test_chain_ends_that_differ_by_rounding_are_named_as_near_points() -> None:
    """Not "does not chain": the message says which two ends were meant to be one."""
    document = channel_document()
    document["curves"][2]["points"][0] = [1.0, math.nextafter(1.0, 2.0)]
    with pytest.raises(GeometryError) as caught:
        load_geometry(document)
    assert caught.value.curve == "top" and caught.value.point == 0
    assert "nearly touches curve 'outlet': point 0 is 2.2e-16 from point 1 of 'outlet'" in (
        caught.value.detail)


@pytest.mark.parametrize("gap", [1e-4, 1e-2])
def test_a_thin_gap_between_points_is_not_a_near_point(gap: float) -> None:
    """A wake starting just off its trailing edge, 1e-4 of the faces there, is the user's
    geometry (thin gaps and cusps exist): only rounding-size gaps are refused."""
    document = base_document()
    curve_named(document, "wake")["points"] = [[1 + gap * 0.5, 0.5], [2, 0.5], [3, 0.5]]
    assert len(load_geometry(document).curves) == 3


def test_near_points_are_found_in_a_column_of_equal_x() -> None:
    """A vertical inlet of many points: the near pair sits among points of the same x."""
    document = channel_document()
    column = [[0.0, 1.0 - k / 400] for k in range(401)]
    column[200] = [0.0, column[199][1] - 1e-12 * (1 / 400)]
    document["curves"][3]["points"] = column
    with pytest.raises(GeometryError) as caught:
        load_geometry(document)
    assert caught.value.curve == "inlet" and caught.value.point == 200
    assert "long (points 199 to 200) beside faces of 0.0025" in caught.value.detail


def test_chain_junction_of_three_curves_is_rejected() -> None:
    document = channel_document()
    document["curves"].append({"name": "spur", "kind": "boundary", "closed": False,
                               "points": [[1, 0], [0.5, 0.5], [0, 1]]})
    with pytest.raises(GeometryError) as caught:
        load_geometry(document)
    error = caught.value
    assert error.curve == "spur" and error.point == 0 and error.pointer == "/curves/4/points/0"
    assert "three curves meet" in error.detail


def test_chain_end_on_the_middle_of_another_curve_is_rejected() -> None:
    document = channel_document()
    curve_named(document, "outlet")["points"][0] = [0.5, 0]
    curve_named(document, "outlet")["points"].insert(1, [1, 0.1])
    with pytest.raises(GeometryError) as caught:
        load_geometry(document)
    error = caught.value
    assert (error.curve, error.point, error.pointer) == ("outlet", 0, "/curves/1/points/0")
    assert "touches curve 'bottom'" in error.detail


# --------------------------------------------------------------------------------------------
# Exactness
# --------------------------------------------------------------------------------------------

def _naive_orientation(a, b, c) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _naive_segments_meet(p, q, r, s) -> bool:
    """Segment intersection with rounded orientations: what a float-only loader would do."""
    d1, d2 = _naive_orientation(r, s, p), _naive_orientation(r, s, q)
    d3, d4 = _naive_orientation(p, q, r), _naive_orientation(p, q, s)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return True

    def on(a, b, c, d):  # c collinear with a-b per the rounded test, and within its box
        return d == 0 and min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) \
            and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])
    return on(r, s, p, d1) or on(r, s, q, d2) or on(p, q, r, d3) or on(p, q, s, d4)


def _closed_segments(points: list) -> list:
    return list(zip(points, points[1:] + points[:1]))


def _exactly_collinear_triple_that_rounding_misses():
    """Points a, b on y = 3 x and p on segment ab, with a naive orientation that is not 0.

    Every x keeps 50 significant bits so that 3 x is a double: the three points are exactly
    collinear, but the rounded differences and products of the naive formula are not. The
    rounded sign must also be the same (up to the permutation's parity) whatever the order the
    naive formula takes the points in, so that no naive test can stumble on the contact.
    """
    rng = np.random.default_rng(2024)

    def three_x_exact(value: float) -> float:
        mantissa, exponent = math.frexp(value)
        return math.ldexp(math.floor(mantissa * 2 ** 50) / 2 ** 50, exponent)

    for _ in range(1000):
        xa, xp, xb = (three_x_exact(rng.uniform(lo, hi)) for lo, hi in
                      ((0.1, 0.2), (3.0, 5.0), (700.0, 900.0)))
        a, p, b = (xa, 3 * xa), (xp, 3 * xp), (xb, 3 * xb)
        naive = _naive_orientation(a, b, p)
        if naive != 0 and all(
                np.sign(_naive_orientation(*order)) == np.sign(naive) * parity
                for order, parity in (((b, p, a), 1), ((p, a, b), 1), ((b, a, p), -1),
                                      ((a, p, b), -1), ((p, b, a), -1))):
            return a, b, p, naive
    raise AssertionError("no example found")


def test_vertex_exactly_on_a_segment_is_found_where_rounding_hides_it() -> None:
    a, b, p, naive = _exactly_collinear_triple_that_rounding_misses()
    assert orient2d_py(*a, *b, *p) == 0.0
    # Build the flap on the side where the rounded test puts p, the main body on the other.
    side = np.array([-3.0, 1.0]) if naive > 0 else np.array([3.0, -1.0])  # normal to y = 3 x
    along = np.array([1.0, 3.0])
    flap = [list(p), (p + 0.5 * along + side).tolist(), (p - 0.5 * along + side).tolist()]
    main = [list(a), ((np.add(a, b) / 2) - 100 * side).tolist(), list(b)]
    document = {"format": FORMAT, "curves": [
        {"name": "farfield", "kind": "farfield", "points": box(-1e4, -1e4, 1e4, 1e4)},
        {"name": "main", "kind": "wall", "points": main},
        {"name": "flap", "kind": "wall", "points": flap},
    ]}
    assert not any(_naive_segments_meet(*s, *t)
                   for s in _closed_segments(flap) for t in _closed_segments(main))
    with pytest.raises(GeometryError) as caught:
        load_geometry(document)
    assert caught.value.curve == "flap"
    assert "touches curve 'main'" in caught.value.detail
    # Moving p off the line by one ulp, away from the main body, makes the geometry valid.
    flap[0] = [p[0], float(np.nextafter(p[1], math.inf if side[1] > 0 else -math.inf))]
    assert load_geometry(document).fluid_area() > 0


def _exact_conflict(points: list, s: tuple, t: tuple) -> bool:
    """Reference: do segments s and t (node pairs) meet other than at one shared node?"""
    def orient(a, b, c):
        value = (points[b][0] - points[a][0]) * (points[c][1] - points[a][1]) \
            - (points[b][1] - points[a][1]) * (points[c][0] - points[a][0])
        return (value > 0) - (value < 0)

    def between(c, a, b):  # c collinear with a-b: strictly between them?
        lo, hi = sorted((points[a], points[b]))
        return lo < points[c] < hi

    shared = set(s) & set(t)
    if len(shared) == 2:
        return True
    if shared:
        (node,) = shared
        far_s, far_t = (s[0] if s[1] == node else s[1]), (t[0] if t[1] == node else t[1])
        return orient(node, far_s, far_t) == 0 and \
            (points[far_s] > points[node]) == (points[far_t] > points[node])
    (a, b), (c, d) = s, t
    if orient(a, b, c) == 0 and orient(a, b, d) == 0:
        lo_s, hi_s = sorted((points[a], points[b]))
        lo_t, hi_t = sorted((points[c], points[d]))
        return not (hi_s < lo_t or hi_t < lo_s)
    if orient(a, b, c) * orient(a, b, d) < 0 and orient(c, d, a) * orient(c, d, b) < 0:
        return True
    return any(orient(*seg, n) == 0 and between(n, *seg)
               for seg, ends in ((s, t), (t, s)) for n in ends)


@st.composite
def grid_segments(draw):
    """Segments between distinct points of a small integer grid: full of degeneracies."""
    size = draw(st.integers(2, 6))
    cells = draw(st.lists(st.tuples(st.integers(0, size), st.integers(0, size)),
                          min_size=2, max_size=14, unique=True))
    pairs = draw(st.lists(st.tuples(st.integers(0, len(cells) - 1),
                                    st.integers(0, len(cells) - 1))
                          .filter(lambda p: p[0] != p[1]), min_size=1, max_size=9))
    return cells, pairs


@settings(max_examples=300, deadline=None)
@given(grid_segments())
def test_sweep_agrees_with_the_quadratic_reference(case) -> None:
    cells, pairs = case
    found = first_conflict(np.array(cells, dtype=float), np.array(pairs, dtype=np.int64))
    expected = any(_exact_conflict(cells, s, t) for s, t in itertools.combinations(pairs, 2))
    assert (found[0] >= 0) == expected
    if expected:
        assert _exact_conflict(cells, pairs[found[0]], pairs[found[1]]) and found[2] in (1, 2, 3)


def test_sweep_accepts_a_triangulation_of_a_grid() -> None:
    """Edges of a triangulation meet only at shared nodes, with many collinear ones."""
    n = 30
    xs, ys = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    points = np.column_stack((xs.ravel(), ys.ravel()))
    index = np.arange(n * n).reshape(n, n)
    horizontal = np.column_stack((index[:, :-1].ravel(), index[:, 1:].ravel()))
    vertical = np.column_stack((index[:-1, :].ravel(), index[1:, :].ravel()))
    diagonal = np.column_stack((index[:-1, :-1].ravel(), index[1:, 1:].ravel()))
    edges = np.concatenate((horizontal, vertical, diagonal))
    assert first_conflict(points, edges)[0] == -1
    # One anti-diagonal in a cell crosses that cell's diagonal and nothing else.
    crossing = np.array([[index[5, 7], index[4, 8]]])
    s, t, kind = first_conflict(points, np.concatenate((edges, crossing)))
    assert {s, t} == {len(edges), len(horizontal) + len(vertical) + 4 * (n - 1) + 7} and kind == 1


# --------------------------------------------------------------------------------------------
# Random simple polygons
# --------------------------------------------------------------------------------------------

@st.composite
def star_polygon(draw, scale: float = 1.0, centre: tuple = (0.0, 0.0)) -> np.ndarray:
    """A polygon star-shaped about its centre: one vertex per angular sector, radius in
    [scale / 2, scale]. Sectors keep every gap below 90 degrees, so the polygon is simple and
    holds the disc of radius ``scale / 2 * cos(45°)``."""
    n = draw(st.integers(8, 40))
    offsets = draw(st.lists(st.floats(0.05, 0.95), min_size=n, max_size=n))
    radii = draw(st.lists(st.floats(0.5, 1.0), min_size=n, max_size=n))
    angles = 2 * np.pi * (np.arange(n) + np.array(offsets)) / n
    r = scale * np.array(radii)
    return np.column_stack((centre[0] + r * np.cos(angles), centre[1] + r * np.sin(angles)))


def _shoelace(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@st.composite
def polygon_with_holes(draw) -> Document:
    outer = draw(star_polygon())
    n_holes = draw(st.integers(0, 2))
    # Holes of radius <= 0.1 within 0.12 of the centre stay inside the disc of radius 0.35
    # that the outer polygon holds, and apart from each other.
    centres = [(0.0, 0.0)] if n_holes == 1 else [(-0.12, 0.0), (0.12, 0.0)][:n_holes]
    holes = [draw(star_polygon(scale=0.1, centre=c)) for c in centres]
    flips = draw(st.lists(st.booleans(), min_size=n_holes + 1, max_size=n_holes + 1))
    curves = [{"name": "outer", "kind": "farfield",
               "points": (outer[::-1] if flips[0] else outer).tolist()}]
    for k, (hole, flip) in enumerate(zip(holes, flips[1:])):
        curves.append({"name": f"hole{k}", "kind": "wall",
                       "points": (hole[::-1] if flip else hole).tolist()})
    return {"format": FORMAT, "curves": curves}


POLYGON_SETTINGS = settings(max_examples=60, deadline=None,
                            suppress_health_check=[HealthCheck.too_slow])


@POLYGON_SETTINGS
@given(polygon_with_holes())
def test_random_polygons_with_holes_load(document: Document) -> None:
    geometry = load_geometry(document)
    areas = [abs(_shoelace(np.array(c["points"]))) for c in document["curves"]]
    assert geometry.fluid_area() == pytest.approx(areas[0] - sum(areas[1:]), rel=1e-9)
    assert [loop.depth for loop in geometry.loops()] == [0] + [1] * (len(areas) - 1)
    graph = geometry.boundary_graph()
    n = sum(len(c["points"]) for c in document["curves"])
    assert graph.points.shape == (n, 2) and graph.segments.shape == (n, 2)
    assert_same_geometry(load_geometry(geometry.to_dict()), geometry)


@POLYGON_SETTINGS
@given(polygon_with_holes().filter(lambda d: len(d["curves"]) > 1), st.data())
def test_moving_one_vertex_across_a_boundary_is_rejected(document: Document, data) -> None:
    curves = document["curves"]
    hole = curves[1]["points"]
    if data.draw(st.booleans(), label="move a hole vertex out"):
        moved = "hole0"
        k = data.draw(st.integers(0, len(hole) - 1), label="vertex")
        x, y = hole[k]
        length = math.hypot(x, y)
        hole[k] = [2 * x / length, 2 * y / length]  # beyond the outer polygon's reach
    else:
        moved = "outer"
        outer = curves[0]["points"]
        k = data.draw(st.integers(0, len(outer) - 1), label="vertex")
        outer[k] = [0.0, 0.0] if len(curves) == 2 else [-0.12, 0.0]  # hole0's centre
    with pytest.raises(GeometryError) as caught:
        load_geometry(document)
    error = caught.value
    # Only the moved vertex's two segments changed, so every offending pair involves them.
    assert f"curve {moved!r}" in error.detail
    assert any(verb in error.detail for verb in ("crosses", "touches", "overlaps"))
    names = [c["name"] for c in curves]
    assert error.pointer == f"/curves/{names.index(error.curve)}/points/{error.point}"


# --------------------------------------------------------------------------------------------
# Speed: the sweep is O(n log n)
# --------------------------------------------------------------------------------------------

def _timed_load(document: Document) -> tuple[Geometry, float]:
    start = time.perf_counter()
    geometry = load_geometry(document)
    return geometry, time.perf_counter() - start


def test_200k_segment_star_polygon_loads_quickly() -> None:
    n = 200_000
    angles = 2 * np.pi * np.arange(n) / n
    radii = 1 + 0.3 * np.sin(7 * angles)
    points = np.column_stack((radii * np.cos(angles), radii * np.sin(angles)))
    geometry, seconds = _timed_load({"format": FORMAT, "curves": [
        {"name": "star", "kind": "farfield", "points": points.tolist()}]})
    assert len(geometry.boundary_graph().segments) == n
    assert seconds < 3.0
    assert geometry.fluid_area() == pytest.approx(np.pi * (1 + 0.3 ** 2 / 2), rel=1e-6)


def test_200k_segment_comb_loads_quickly() -> None:
    """A comb: every vertical line through the teeth cuts 100k segments, which a sweep status
    kept in a plain sorted array would pay for quadratically."""
    teeth, length = 50_000, 10.0
    points = [[0.0, 0.0]]
    for i in range(teeth):
        y = 2.0 * i
        points += [[length, y], [length, y + 1], [1.0, y + 1], [1.0, y + 2]]
    points[-1] = [0.0, 2.0 * teeth]
    geometry, seconds = _timed_load({"format": FORMAT, "curves": [
        {"name": "comb", "kind": "boundary", "points": points}]})
    assert len(geometry.boundary_graph().segments) == 4 * teeth + 1
    assert seconds < 3.0
    # A crossing placed in the middle of the comb is still found, and named.
    points[2 * teeth + 2] = [length + 1.0, 2.0 * (teeth // 2) - 1.5]
    with pytest.raises(GeometryError) as caught:
        load_geometry({"format": FORMAT, "curves": [
            {"name": "comb", "kind": "boundary", "points": points}]})
    assert caught.value.curve == "comb" and "crosses itself" in caught.value.detail
