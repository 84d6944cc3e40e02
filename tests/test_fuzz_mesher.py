"""Fuzzing the geometry loader and the whole FroD mesher (issue 7, mesher half).

Properties, on random documents from :mod:`strategies`:

- every valid document meshes into a conforming mesh: the boundary nodes come first and
  unchanged, every boundary segment is an edge of the mesh, every triangle is counter-clockwise
  with positive area (exactly decided), no directed edge is used twice, the only edges without a
  twin are the loop segments, the triangles' areas add up to ``Geometry.fluid_area()`` and no
  triangle's centroid lies outside the fluid (even-odd against ``Geometry.loops()``);
- each mesh is made in a child process with a wall-clock limit, an address-space limit and a
  triangle budget, so a hang, a crash or runaway memory is a failure of one example, not of the
  test session; ``MeshLimitExceeded`` is accepted only when an upper bound on the mesh size
  (:func:`mesh_size_bound`) says the geometry may genuinely need that many triangles;
- every invalid document, and arbitrary JSON, raises ``GeometryError`` and nothing else, with a
  pointer, curve and point index that locate something in the document, and the same verdict
  whether the document is given as a mapping or as JSON text.

Example counts: 300 in all by default (``make test``); ``HYPOTHESIS_PROFILE=fuzz`` (``make
fuzz``) runs 20 000. Hypothesis prints the seed and a reproduction blob of any failure.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import resource
import signal
import time
import traceback
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings

import mesher_core as mc
from strategies import (MUTATIONS, InvalidCase, invalid_geometries, json_junk,
                        valid_geometries)

FUZZ_DIR = Path(__file__).resolve().parent / "fuzz"
REGRESSION_DIR = FUZZ_DIR / "regressions"

# --------------------------------------------------------------------------------------------
# Example budgets
# --------------------------------------------------------------------------------------------

settings.register_profile("fuzz", max_examples=20_000, deadline=None, print_blob=True)
_LONG_RUN = os.environ.get("HYPOTHESIS_PROFILE") == "fuzz"
_TOTAL_EXAMPLES = settings.get_profile("fuzz").max_examples if _LONG_RUN else 300
_SHARES = {"valid": 0.5, "invalid": 0.3, "junk": 0.2}


def _fuzz_settings(kind: str) -> settings:
    """Settings of one fuzz test: its share of the examples, no deadline (meshing times vary
    with the machine's load; the child's wall-clock limit catches hangs instead)."""
    return settings(max_examples=max(1, round(_TOTAL_EXAMPLES * _SHARES[kind])),
                    deadline=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.large_base_example])


MAX_TRIANGLES = 200_000
MESH_TIMEOUT_S = 20.0
# Address space a meshing child may add to what it inherits from the test process.
MEMORY_BUDGET_BYTES = 2 << 30


# --------------------------------------------------------------------------------------------
# Running the mesher under a budget
# --------------------------------------------------------------------------------------------

@dataclass
class Outcome:
    """How one guarded meshing run ended.

    ``status`` is ``mesh`` (then ``points``, ``triangles``, ``boundary_edges`` are set),
    ``error`` (``error_type``, ``message``, ``mesher_error`` tell which), ``timeout`` or
    ``crash`` (the child died without a word; ``exitcode`` says how).
    """

    status: str
    seconds: float
    points: np.ndarray | None = None
    triangles: np.ndarray | None = None
    boundary_edges: dict[str, np.ndarray] = field(default_factory=dict)
    error_type: str = ""
    message: str = ""
    mesher_error: bool = False
    details: str = ""
    exitcode: int | None = None

    def describe(self) -> str:
        if self.status == "error":
            return f"{self.error_type}: {self.message}\n{self.details}"
        if self.status == "crash":
            return f"the meshing process died (exit code {self.exitcode})"
        return f"{self.status} after {self.seconds:.1f} s"


def _virtual_memory_bytes() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _mesh_child(document: Any, max_triangles: int | None, memory_budget: int,
                reply: Any) -> None:
    """Child side of :func:`mesh_guarded`: cap the address space, mesh, send what happened."""
    limit = _virtual_memory_bytes() + memory_budget
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        mesh = mc.generate(document, max_triangles=max_triangles)
        reply.send(("mesh", np.asarray(mesh.points), np.asarray(mesh.triangles),
                    {name: np.asarray(e) for name, e in mesh.boundary_edges.items()}))
    except BaseException as exc:  # noqa: BLE001 - the parent judges every exception
        reply.send(("error", type(exc).__name__, str(exc), isinstance(exc, mc.MesherError),
                    traceback.format_exc(limit=-8)))
    finally:
        reply.close()


def mesh_guarded(document: Any, *, max_triangles: int | None = MAX_TRIANGLES,
                 timeout_s: float = MESH_TIMEOUT_S,
                 memory_budget: int = MEMORY_BUDGET_BYTES) -> Outcome:
    """Run ``mesher_core.generate(document)`` in a forked child under a time and memory limit.

    A signal alarm in this process would not do: compiled kernel loops do not return to the
    interpreter, so they could neither be interrupted nor survive a segmentation fault.
    """
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_mesh_child, args=(document, max_triangles, memory_budget,
                                                      send), daemon=True)
    started = time.perf_counter()
    child.start()
    send.close()
    message = None
    try:
        if receive.poll(timeout_s):
            message = receive.recv()
        else:
            child.kill()
            child.join()
            return Outcome("timeout", time.perf_counter() - started)
    except EOFError:
        pass
    finally:
        receive.close()
    child.join(timeout=10)
    seconds = time.perf_counter() - started
    if message is None:
        if child.is_alive():
            child.kill()
            child.join()
        return Outcome("crash", seconds, exitcode=child.exitcode)
    if message[0] == "mesh":
        _, points, triangles, edges = message
        return Outcome("mesh", seconds, points=points, triangles=triangles,
                       boundary_edges=edges)
    _, error_type, text, mesher_error, details = message
    return Outcome("error", seconds, error_type=error_type, message=text,
                   mesher_error=mesher_error, details=details)


# --------------------------------------------------------------------------------------------
# Exact-enough geometry checks
# --------------------------------------------------------------------------------------------

# Shewchuk's static error bound of the orientation determinant in doubles.
_ORIENT_ERROR_BOUND = (3.0 + 16.0 * 2.0 ** -53) * 2.0 ** -53


def _exact_orientation(a, b, c) -> int:
    ax, ay, bx, by, cx, cy = (Fraction(float(v)) for v in (*a, *b, *c))
    det = (ax - cx) * (by - cy) - (ay - cy) * (bx - cx)
    return (det > 0) - (det < 0)


def orientations(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Exact sign of each triangle's orientation: doubles, and fractions where doubles could
    be wrong."""
    a, b, c = (points[triangles[:, k]] for k in range(3))
    left = (a[:, 0] - c[:, 0]) * (b[:, 1] - c[:, 1])
    right = (a[:, 1] - c[:, 1]) * (b[:, 0] - c[:, 0])
    det = left - right
    sign = np.sign(det).astype(np.int64)
    uncertain = np.flatnonzero(np.abs(det) <= _ORIENT_ERROR_BOUND * (np.abs(left) + np.abs(right)))
    for k in uncertain.tolist():
        sign[k] = _exact_orientation(a[k], b[k], c[k])
    return sign


def _loop_coordinates(geometry: mc.Geometry) -> list[np.ndarray]:
    points = geometry.boundary_graph().points
    return [points[loop.nodes] for loop in geometry.loops()]


def inside_fluid(queries: np.ndarray, loops: list[np.ndarray]) -> np.ndarray:
    """Even-odd test of points against the loops, by ray casting in doubles (vectorised)."""
    inside = np.zeros(len(queries), dtype=bool)
    # Chunks of queries small enough that a (queries x segments) array stays near 2e6 items.
    step = max(1, 2_000_000 // max(1, max((len(loop) for loop in loops), default=1)))
    for chunk in range(0, len(queries), step):
        x = queries[chunk:chunk + step, 0][:, None]
        y = queries[chunk:chunk + step, 1][:, None]
        crossings = np.zeros((len(x), 1), dtype=np.int64)
        for loop in loops:
            a, b = loop, np.roll(loop, -1, axis=0)
            straddles = (a[:, 1] > y) != (b[:, 1] > y)
            with np.errstate(divide="ignore", invalid="ignore"):
                at = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
            crossings += np.sum(straddles & (x < at), axis=1, keepdims=True)
        inside[chunk:chunk + step] = (crossings[:, 0] % 2) == 1
    return inside


def _exactly_inside(point: tuple[Fraction, Fraction], loops: list[np.ndarray]) -> bool:
    x, y = point
    crossings = 0
    for loop in loops:
        for k in range(len(loop)):
            ax, ay = (Fraction(float(v)) for v in loop[k])
            bx, by = (Fraction(float(v)) for v in loop[(k + 1) % len(loop)])
            if (ay > y) != (by > y) and x < ax + (y - ay) * (bx - ax) / (by - ay):
                crossings += 1
    return crossings % 2 == 1


def centroids_outside(points: np.ndarray, triangles: np.ndarray, geometry: mc.Geometry,
                      sample: int = 20_000) -> list[int]:
    """Triangles (a deterministic sample of them, plus all touching a boundary node) whose
    centroid is outside the fluid; doubles first, then fractions for every suspect."""
    loops = _loop_coordinates(geometry)
    n_boundary = len(geometry.boundary_graph().points)
    chosen = np.flatnonzero((triangles < n_boundary).any(axis=1))
    if len(triangles) > sample:
        chosen = np.union1d(chosen, np.random.default_rng(0).choice(len(triangles), sample,
                                                                     replace=False))
    else:
        chosen = np.arange(len(triangles))
    centres = points[triangles[chosen]].mean(axis=1)
    suspects = chosen[~inside_fluid(centres, loops)]
    bad = []
    for k in suspects.tolist():
        corners = [tuple(Fraction(float(v)) for v in points[i]) for i in triangles[k]]
        centre = (sum(c[0] for c in corners) / 3, sum(c[1] for c in corners) / 3)
        if not _exactly_inside(centre, loops):
            bad.append(k)
    return bad


def assert_conforming(outcome: Outcome, geometry: mc.Geometry) -> None:
    """Every property of a conforming mesh of ``geometry`` (see the module docstring)."""
    graph = geometry.boundary_graph()
    points, triangles = outcome.points, outcome.triangles
    n_boundary, n = len(graph.points), len(points)
    assert points.ndim == 2 and points.shape[1] == 2 and np.isfinite(points).all()
    np.testing.assert_array_equal(points[:n_boundary], graph.points,
                                  err_msg="boundary nodes must come first, unchanged")
    assert triangles.ndim == 2 and triangles.shape[1] == 3 and len(triangles) > 0
    assert triangles.min() >= 0 and triangles.max() < n, "triangle refers to no node"

    used = np.zeros(n, dtype=bool)
    used[triangles.ravel()] = True
    assert used.all(), f"{int((~used).sum())} nodes belong to no triangle, e.g. " \
                       f"{np.flatnonzero(~used)[:5].tolist()}"

    sign = orientations(points, triangles)
    assert (sign > 0).all(), (f"{int((sign <= 0).sum())} triangles not counter-clockwise with "
                              f"positive area, e.g. {triangles[sign <= 0][:3].tolist()}")

    directed = np.concatenate((triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]))
    keys = directed[:, 0] * n + directed[:, 1]
    unique, counts = np.unique(keys, return_counts=True)
    assert (counts == 1).all(), (f"directed edges used twice (overlapping triangles), e.g. "
                                 f"{[divmod(int(k), n) for k in unique[counts > 1][:3]]}")
    twinless = directed[~np.isin(directed[:, 1] * n + directed[:, 0], keys)]
    rim = {tuple(sorted(e)) for e in twinless.tolist()}
    loop_edges = {tuple(sorted(e)) for e in graph.segments[graph.loop_segment].tolist()}
    wake_edges = {tuple(sorted(e)) for e in graph.segments[~graph.loop_segment].tolist()}
    all_edges = {tuple(sorted(e)) for e in directed.tolist()}
    missing = (loop_edges | wake_edges) - all_edges
    assert not missing, f"boundary segments that are no mesh edge: {sorted(missing)[:5]}"
    assert rim == loop_edges, (f"mesh rim differs from the loops: extra "
                               f"{sorted(rim - loop_edges)[:5]}, missing "
                               f"{sorted(loop_edges - rim)[:5]}")

    for k, curve in enumerate(geometry.curves):
        np.testing.assert_array_equal(outcome.boundary_edges[curve.name],
                                      graph.segments[graph.segment_curve == k],
                                      err_msg=f"boundary edges of {curve.name!r}")

    a, b, c = (points[triangles[:, k]] for k in range(3))
    doubled = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    area = 0.5 * math.fsum(doubled.tolist())
    expected = geometry.fluid_area()
    assert abs(area - expected) <= 1e-9 * expected, \
        f"triangles cover {area!r}, the fluid is {expected!r} (rel {abs(area / expected - 1):.2e})"

    outside = centroids_outside(points, triangles, geometry)
    assert not outside, (f"{len(outside)} triangles lie outside the fluid, e.g. "
                         f"{triangles[outside[:3]].tolist()}")


# --------------------------------------------------------------------------------------------
# How big may a mesh genuinely be?
# --------------------------------------------------------------------------------------------

def node_spacing(geometry: mc.Geometry) -> np.ndarray:
    """FroD's boundary spacing: at each node, the mean length of its boundary faces."""
    graph = geometry.boundary_graph()
    p, s = graph.points, graph.segments
    lengths = np.hypot(*(p[s[:, 1]] - p[s[:, 0]]).T)
    total = np.bincount(s.ravel(), weights=np.repeat(lengths, 2), minlength=len(p))
    faces = np.bincount(s.ravel(), minlength=len(p))
    return total / np.maximum(faces, 1)


def mesh_size_bound(geometry: mc.Geometry) -> float:
    """A generous upper bound on the triangles FroD may need for ``geometry``.

    Isotropic part: over a constrained Delaunay triangulation of the boundary (Triangle's, the
    same background FroD interpolates its spacing in), a triangle's spacing is at least the
    smallest of its corners' spacings ``h``; cells no smaller than equilateral ones of side
    ``0.5 h`` (the smallest spacing tolerance) cover its area. Layers: per wall or wake node, at
    most the layer count of the law (``K = ln Sigma / ln q``) plus two, two cells each, per side.
    """
    import triangle

    graph = geometry.boundary_graph()
    h = node_spacing(geometry)
    cdt = triangle.triangulate({"vertices": np.array(graph.points),  # Triangle writes into
                                "segments": np.array(graph.segments)}, "p")  # its input
    corners = cdt["triangles"]
    xy = cdt["vertices"]
    inner = np.flatnonzero(inside_fluid(xy[corners].mean(axis=1), _loop_coordinates(geometry)))
    corners = corners[inner]
    a, b, c = (xy[corners[:, k]] for k in range(3))
    areas = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                         - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    smallest = h[np.minimum(corners, len(h) - 1)].min(axis=1)
    isotropic = float(np.sum(areas / (math.sqrt(3) / 4 * (0.5 * smallest) ** 2)))
    layers = geometry.layers
    if layers is None or layers.max_aspect_ratio <= 1:
        return isotropic
    stretched = {i for k, cv in enumerate(geometry.curves) if cv.kind in ("wall", "wake")
                 for i in graph.curve_nodes[k].tolist()}
    longest = max(float(h.max()), 1e-300)
    q = 1 + (longest / layers.thickness) * (1 - 1 / layers.max_aspect_ratio)
    count = math.log(layers.max_aspect_ratio) / math.log(q) + 2
    return isotropic + 4 * len(stretched) * count


# --------------------------------------------------------------------------------------------
# Valid documents mesh conformingly, within budget
# --------------------------------------------------------------------------------------------

def _features(document: dict) -> None:
    """Record what an example exercised (``pytest --hypothesis-show-statistics``)."""
    kinds = [c["kind"] for c in document["curves"]]
    event(f"curves: {min(len(kinds), 8)}{'+' if len(kinds) >= 8 else ''}")
    if "wake" in kinds:
        event("wake")
    if document.get("layers"):
        event("layers")
    if document.get("disconnect"):
        event("disconnect")
    if any(not c.get("closed", True) and c["kind"] != "wake" for c in document["curves"]):
        event("chained outer loop")


def check_valid_document(document: dict) -> Outcome:
    """Mesh a valid document under budget and assert the result conforms."""
    geometry = mc.load_geometry(document)  # a GeometryError here is a bug too
    outcome = mesh_guarded(document)
    if outcome.status == "error" and outcome.error_type == "MeshLimitExceeded":
        bound = mesh_size_bound(geometry)
        assert bound > MAX_TRIANGLES, (
            f"MeshLimitExceeded, but the geometry needs at most {bound:.0f} triangles: "
            f"runaway refinement? {outcome.message}")
        event("mesh limit exceeded (genuinely large)")
        return outcome
    assert outcome.status == "mesh", outcome.describe()
    assert_conforming(outcome, geometry)
    return outcome


@_fuzz_settings("valid")
@given(valid_geometries())
def test_valid_geometries_mesh_conformingly(document: dict) -> None:
    _features(document)
    check_valid_document(document)


# Minimal inputs of the bugs found: strict xfails while a bug is open, plain tests once fixed.

UNIT_SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]


def test_layers_without_walls_give_an_isotropic_mesh() -> None:
    """Found by the fuzzer: ValueError from np.max over no wall faces (stretched rim)."""
    document = {"format": "frod.geometry/1",
                "curves": [{"name": "far", "kind": "farfield", "points": UNIT_SQUARE}],
                "layers": {"thickness": 0.1, "max_aspect_ratio": 10}}
    outcome = mesh_guarded(document)
    assert outcome.status == "mesh", outcome.describe()
    assert_conforming(outcome, mc.load_geometry(document))


def _island_with_a_thick_layer(law: str) -> dict:
    """A 3e-4 wall square (20 nodes) in a boundary circle of radius 2e-3, layer 0.3 thick."""
    circle = [[2e-3 * math.cos(2 * math.pi * k / 20), 2e-3 * math.sin(2 * math.pi * k / 20)]
              for k in range(20)]
    half, n = 1.5e-4, 5
    square = ([[-half + 2 * half * j / n, -half] for j in range(n)]
              + [[half, -half + 2 * half * j / n] for j in range(n)]
              + [[half - 2 * half * j / n, half] for j in range(n)]
              + [[-half, half - 2 * half * j / n] for j in range(n)])
    return {"format": "frod.geometry/1", "curves": [
        {"name": "outer", "kind": "boundary", "points": circle},
        {"name": "body", "kind": "wall", "points": square}],
        "layers": {"thickness": 0.3, "max_aspect_ratio": 10, "law": law}}


def test_supercircle_layers_with_many_layers_do_not_hang() -> None:
    """Found by the fuzzer: 12 800 supercircle layers (thickness far above the longest wall
    face) ran for minutes; the exponent is now fitted once and the layers' budget is checked
    before the first row."""
    outcome = mesh_guarded(_island_with_a_thick_layer("supercircle"), timeout_s=15)
    assert outcome.status == "mesh" or outcome.error_type == "MeshLimitExceeded", \
        outcome.describe()


# Found by the fuzzer: a wall loop (the fluid inside it) with a short wake from its node (1, 0)
# inwards, and a `disconnect` between the wall and that wake. The liaison repair took the
# circumcentre of collinear points, which gave NaN nodes, ValueError('spacing must be
# positive') or frontal rows of one node each until max_triangles (99 994 rows, 8 s for a
# triangle of area 1.3). Without the `disconnect` each of these meshed fine.
WAKE_DISCONNECT_CASES = {
    "triangle: frontal rows never stop": (
        [[1.0, 0.0], [-0.5, 0.866025], [-0.5, -0.866025]], [0.9, 0.0]),
    "diamond: ValueError 'spacing must be positive'": (
        [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], [0.5, 0.0]),
    "diamond: NaN nodes in the mesh": (
        [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], [0.9, 0.0]),
}


@pytest.mark.parametrize("case", sorted(WAKE_DISCONNECT_CASES))
def test_disconnect_between_a_wall_and_its_wake(case: str) -> None:
    wall, wake_end = WAKE_DISCONNECT_CASES[case]
    document = {"format": "frod.geometry/1", "curves": [
        {"name": "wall", "kind": "wall", "points": wall},
        {"name": "wake", "kind": "wake", "points": [wall[0], wake_end]}],
        "disconnect": [["wall", "wake"]]}
    outcome = mesh_guarded(document, timeout_s=20)
    assert outcome.status == "mesh", outcome.describe()
    assert_conforming(outcome, mc.load_geometry(document))


# --------------------------------------------------------------------------------------------
# Invalid documents and junk: GeometryError, nothing else, pointing at the fault
# --------------------------------------------------------------------------------------------

class _LoaderTimeout(Exception):
    pass


def _load_with_alarm(source: Any, seconds: int = 10) -> Any:
    """``load_geometry(source)``; its result or the exception it raised (a GeometryError or
    not); fails the test if it takes longer than ``seconds``."""
    def ring(signum, frame):
        raise _LoaderTimeout(f"load_geometry took more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        return mc.load_geometry(source)
    except _LoaderTimeout:
        raise
    except Exception as exc:  # noqa: BLE001 - the caller judges the exception
        return exc
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _resolve(document: Any, pointer: str) -> tuple[bool, Any]:
    """Follow an RFC 6901 pointer; (True, value) if it resolves, (False, deepest value)."""
    value = document
    for raw in pointer.split("/")[1:]:
        part = raw.replace("~1", "/").replace("~0", "~")
        if isinstance(value, dict) and part in value:
            value = value[part]
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            return False, value
    return True, value


def assert_clear_error(error: BaseException, document: Any) -> None:
    """A GeometryError whose pointer, curve and point index locate something real."""
    assert isinstance(error, mc.GeometryError), (
        f"{type(error).__name__} instead of GeometryError: {error!r}")
    assert error.detail and str(error)
    pointer = error.pointer
    assert pointer == "" or pointer.startswith("/"), pointer
    if pointer:
        found, _ = _resolve(document, pointer)
        if not found:
            # Only a missing field may be named by a pointer that does not resolve, and then
            # its parent must.
            parent = pointer.rsplit("/", 1)[0]
            assert "missing" in error.detail and _resolve(document, parent)[0], (
                f"pointer {pointer!r} of {error} leads nowhere in the document")
    if error.curve is not None:
        names = [c.get("name") for c in document.get("curves", [])
                 if isinstance(c, dict)] if isinstance(document, dict) else []
        assert error.curve in names, f"{error} names curve {error.curve!r}, not in the document"
        if error.point is not None:
            counts = [len(c["points"]) for c in document["curves"]
                      if isinstance(c, dict) and c.get("name") == error.curve
                      and isinstance(c.get("points"), list)]
            assert any(0 <= error.point < k for k in counts), (
                f"{error} names point {error.point}, outside curve {error.curve!r}")


def _as_json_text(document: Any) -> str | None:
    try:
        return json.dumps(document)
    except (TypeError, ValueError):
        return None


def _verdicts(document: Any) -> list[tuple[str, Any]]:
    """Load ``document`` as a mapping (when it is one) and as JSON text (when it has one)."""
    verdicts = []
    if isinstance(document, dict):
        verdicts.append(("mapping", _load_with_alarm(document)))
    text = _as_json_text(document)
    if text is not None:
        # A str that does not start like JSON would be taken as a file name; bytes never are.
        verdicts.append(("JSON text", _load_with_alarm(text if text[:1] in "{[" else
                                                       text.encode())))
    return verdicts


@pytest.mark.parametrize("rule", MUTATIONS)
def test_invalid_geometries_raise_a_clear_geometry_error(rule: str) -> None:
    """Each broken rule gets its share of the examples (sampling rules would favour some)."""
    examples = max(1, round(_TOTAL_EXAMPLES * _SHARES["invalid"] / len(MUTATIONS)))
    settings(_fuzz_settings("invalid"), max_examples=examples)(
        given(invalid_geometries(rule))(_check_invalid_case))()


def _check_invalid_case(case: InvalidCase) -> None:
    verdicts = _verdicts(case.document)
    assert verdicts
    for how, result in verdicts:
        assert isinstance(result, BaseException), f"{case.rule!r} accepted as {how}"
        assert_clear_error(result, case.document)
    messages = {str(result) for _, result in verdicts}
    assert len(messages) == 1, f"the verdict depends on how the document is given: {verdicts}"


@_fuzz_settings("junk")
@given(json_junk())
def test_arbitrary_json_raises_only_geometry_error(document: Any) -> None:
    verdicts = _verdicts(document)
    for how, result in verdicts:
        if isinstance(result, mc.Geometry):
            event("junk that is a valid geometry")
            continue
        assert_clear_error(result, document)
    outcomes = {"valid" if isinstance(r, mc.Geometry) else str(r) for _, r in verdicts}
    assert len(outcomes) <= 1, f"the verdict depends on how the document is given: {verdicts}"


# --------------------------------------------------------------------------------------------
# Mesh size budget
# --------------------------------------------------------------------------------------------

def _circle(radius: float, n: int) -> list[list[float]]:
    angles = 2 * np.pi * np.arange(n) / n
    return np.column_stack((radius * np.cos(angles), radius * np.sin(angles))).tolist()


def _box(half: float, per_side: int) -> list[list[float]]:
    t = np.linspace(-half, half, per_side + 1)[:-1]
    sides = [np.column_stack((t, np.full(per_side, -half))),
             np.column_stack((np.full(per_side, half), t)),
             np.column_stack((-t, np.full(per_side, half))),
             np.column_stack((np.full(per_side, -half), -t))]
    return np.concatenate(sides).tolist()


def test_tiny_body_in_a_huge_far_field_needs_a_small_graded_mesh() -> None:
    """A 1e-3-spaced body in a 1e6-wide far field: the spacing grades, so the mesh is small
    (it would need ~1e18 triangles at the body's spacing everywhere)."""
    document = {"format": mc._geometry.FORMAT, "curves": [
        {"name": "far", "kind": "farfield", "points": _box(5e5, 10)},
        {"name": "body", "kind": "wall", "points": _circle(0.05, 314)}]}
    outcome = mesh_guarded(document, max_triangles=MAX_TRIANGLES, timeout_s=20)
    assert outcome.status == "mesh", outcome.describe()
    assert len(outcome.triangles) < 50_000
    assert_conforming(outcome, mc.load_geometry(document))


# About 2.3 triangles per h^2 of area: a disc of radius 15.9 at spacing 1e-3 needs ~1.8e9.
BILLION_TRIANGLE_DISC = {"format": "frod.geometry/1", "curves": [
    {"name": "wall", "kind": "wall", "points": _circle(100_000 * 1e-3 / (2 * np.pi), 100_000)}]}
# Loading and the background of 100 000 nodes take ~1.5 s here; one frontal row took 12 s.
FAIL_FAST_S = 5.0


def test_a_billion_triangle_geometry_fails_fast_with_mesh_limit_exceeded() -> None:
    """Found by this module: the limit used to be checked only after each frontal row, so this
    failed after inserting 100 000 nodes into a co-circular boundary (12 s), not up front."""
    geometry = mc.load_geometry(BILLION_TRIANGLE_DISC)
    spacing = float(node_spacing(geometry).min())
    # It really would need that many: equilateral cells of side h cover the disc ~1.8e9 times.
    assert geometry.fluid_area() / (math.sqrt(3) / 4 * spacing ** 2) > 1e9
    outcome = mesh_guarded(BILLION_TRIANGLE_DISC, max_triangles=MAX_TRIANGLES, timeout_s=60)
    assert outcome.status == "error" and outcome.error_type == "MeshLimitExceeded", \
        outcome.describe()
    assert "200000" in outcome.message
    assert outcome.seconds < FAIL_FAST_S, f"failed only after {outcome.seconds:.1f} s"


def test_collinear_boundary_runs_triangulate_as_fast_as_a_circle() -> None:
    """Found by this module: long runs of exactly collinear boundary nodes triangulated in
    quadratic time (Hilbert-ordered insertion; a square of 64 000 nodes took 4-30 s against
    0.2-1 s for a circle of as many), so such a geometry could not even fail fast on its
    budget. The kernel now inserts in randomised Hilbert-sorted rounds."""
    per_side = 16_000
    spacing = 1e-3
    square = {"format": "frod.geometry/1", "curves": [
        {"name": "box", "kind": "wall", "points": _box(per_side * spacing / 2, per_side)}]}
    circle = {"format": "frod.geometry/1", "curves": [
        {"name": "ring", "kind": "wall",
         "points": _circle(4 * per_side * spacing / (2 * np.pi), 4 * per_side)}]}
    seconds = {}
    for name, document in (("square", square), ("circle", circle)):
        # A budget of one triangle: the estimate from the background stops it before any row.
        outcome = mesh_guarded(document, max_triangles=1, timeout_s=60)
        assert outcome.error_type == "MeshLimitExceeded", outcome.describe()
        seconds[name] = outcome.seconds
    assert seconds["square"] < 3 * seconds["circle"] + 0.5, seconds


@pytest.mark.parametrize("budget_mb", [8, 16, 24, 32])
@pytest.mark.parametrize("name", ["box", "naca0012-wake-ns"])
def test_an_address_space_limit_gives_memory_error_never_a_crash(name: str, budget_mb: int,
                                                                 shared_dir: Path) -> None:
    """What a per-job RLIMIT_AS would do: under a tight limit the mesher either finishes or
    raises MemoryError; the compiled kernels never die of a failed allocation."""
    import numpy.random  # noqa: F401 - the loader's first use would import it under the limit

    document = ({"format": "frod.geometry/1",
                 "curves": [{"name": "box", "kind": "wall", "points": _box(0.15, 300)}]}
                if name == "box" else json.loads((shared_dir / "geometries" / f"{name}.json")
                                                 .read_text()))
    outcome = mesh_guarded(document, max_triangles=None, memory_budget=budget_mb << 20)
    assert outcome.status == "mesh" or outcome.error_type == "MemoryError", outcome.describe()


# --------------------------------------------------------------------------------------------
# Kept inputs: atheris crash inputs and minimal failing examples
# --------------------------------------------------------------------------------------------

def _kept_inputs() -> list[Path]:
    return sorted(p for p in REGRESSION_DIR.glob("*") if p.is_file() and p.name != "README.md") \
        if REGRESSION_DIR.is_dir() else []


def _fuzz_inputs_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("_frod_fuzz_inputs", FUZZ_DIR / "inputs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _cdt_child(data: bytes, reply: Any) -> None:
    try:
        _fuzz_module("cdt_program").run_cdt_program(data)
        reply.send("ok")
    except BaseException:  # noqa: BLE001 - the parent reports it
        reply.send(traceback.format_exc(limit=-6))
    finally:
        reply.close()


def _run_cdt_program_guarded(data: bytes, timeout_s: float = 60.0) -> str:
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_cdt_child, args=(data, send), daemon=True)
    child.start()
    send.close()
    try:
        answer = receive.recv() if receive.poll(timeout_s) else "timeout"
    except EOFError:
        answer = None
    finally:
        receive.close()
    child.join(timeout=10)
    if child.is_alive():
        child.kill()
        child.join()
    return answer if answer is not None else f"the child died (exit code {child.exitcode})"


def _fuzz_module(name: str):
    """A module of ``tests/fuzz`` that imports its siblings (``inputs``) by name."""
    import importlib
    import sys

    if str(FUZZ_DIR) not in sys.path:
        sys.path.append(str(FUZZ_DIR))
    return importlib.import_module(name)


@pytest.mark.parametrize("path", _kept_inputs(), ids=lambda p: p.name)
def test_kept_fuzz_inputs(path: Path) -> None:
    """Every input the fuzzers kept (``tests/fuzz/regressions``): ``loader-*`` are atheris
    loader inputs, ``mesher-raw-*`` atheris mesher inputs, ``*.json`` plain documents. Loading
    gives a Geometry or a clear GeometryError; a valid geometry meshes conformingly.
    ``cdt-*`` are programs of the CDT target (``tests/fuzz/cdt_program.py``), which must run
    with every exact check passing."""
    data = path.read_bytes()
    if path.name.startswith("cdt-"):
        # in a child: a kernel that crashes again fails this test, not the session
        outcome = _run_cdt_program_guarded(data)
        assert outcome == "ok", outcome
        return
    inputs = _fuzz_inputs_module()
    if path.name.startswith("loader-"):
        source = inputs.loader_source(data)
        document = source if isinstance(source, dict) else None
    elif path.name.startswith("mesher-raw-"):
        source = document = inputs.mesher_document(data)
    else:
        source = document = json.loads(data)
    result = _load_with_alarm(source)
    if isinstance(result, BaseException):
        assert_clear_error(result, document)
        return
    if not path.name.startswith("loader-"):
        check_valid_document(result.to_dict())


def test_fluid_area_of_a_loop_with_a_far_vertex() -> None:
    """Found by the atheris loader target: the shoelace products rounded the area of this
    triangle to 0.0; the area is now exact, then rounded once. The document itself is
    refused: its face of 12 between faces of 1e17 is rounding-size for that extent."""
    points = [[0.0, 1e17], [-8.0, 4.0], [-8.0, -8.0]]
    geometry = mc.Geometry(curves=(mc.Curve(name="c", kind="farfield", closed=True,
                                            points=np.array(points)),))
    assert geometry.fluid_area() == 48.0
    with pytest.raises(mc.GeometryError, match="has a face 12 long .points 1 to 2. beside"):
        mc.load_geometry({"format": "frod.geometry/1", "curves": [
            {"name": "c", "kind": "farfield", "points": points}]})
