"""Quality sweep: FroD's largest angles on unseen geometries, against Triangle (not a test).

Meshes every document of :func:`bench._sweep_geometries.sweep_cases` (66: NACA, CST, Bezier,
Joukowski and Kármán-Trefftz aerofoils, high-lift and other multi-element sets, channels,
blunt bodies, nested and nearly touching bodies, swarms of small bodies, of 5,000 to 60,000
FroD triangles) in up to three settings:

- ``iso``: the document as it is (isotropic), with FroD and with Triangle ``pq30YY`` (the
  baseline: 30 degree minimum angle, no Steiner point on any curve, so both engines keep
  the user's boundary nodes);
- ``ar10`` and ``ar1000``: FroD with stretched layers of maximum aspect ratio 10 and 1000,
  3 % of the body's size thick (:func:`bench._sweep_geometries.with_layers`), for the
  cases that have walls.

Each run happens in a child process with a time limit (``--timeout``), so a crash or a hang
is reported, not fatal; the child is restarted after one. Every mesh is then checked here
with NumPy alone, whatever mesher_core says of it: each triangle counter-clockwise with a
positive area, every edge in at most two triangles and never twice in one direction, every
input node a mesh node, every input segment a mesh edge (in one triangle on the domain's
boundary, in two along a wake), no other edge in only one triangle, no duplicate and no
unused point, and the triangles' total area equal to the domain's area from the input loops
(shoelace with even-odd nesting) within :data:`AREA_TOLERANCE` relative.

Per run it reports triangles, the largest and smallest angle (from
:func:`mesher_core.cell_quality`), the shares of cells whose largest angle exceeds 120 and
135 degrees, the meshing time, where the worst cell is (its centroid, the nearest input
node, the corner angle there, and nearby curves), and for ``iso`` Triangle's largest angle
and triangles. A summary follows: mean largest angle of FroD and Triangle, runs over 120,
130 and 140 degrees, the 10 worst runs, and every failure or non-conforming mesh with a
command that reproduces it.

Usage::

    python bench/quality.py [--out FILE.json] [--only SUBSTRING[,SUBSTRING...]]
                            [--settings iso,ar10,ar1000] [--timeout 120] [--root PATH]
                            [--write-geometries DIR]
    python bench/quality.py --compare OLD.json NEW.json
    python bench/quality.py --list

``--root PATH`` (or ``$FROD_ROOT``) meshes with the ``mesher_core`` of another checkout (a
worktree with its extensions built): its root goes first on ``sys.path`` in the child
processes, which alone import ``mesher_core``; the geometries are always this checkout's.
``--compare`` prints, run by run, how the largest angle changed between two ``--out``
files. Everything is deterministic; ``--seed`` reseeds NumPy's and Python's global
generators before every meshing run in case an engine draws from them. On this machine the
whole sweep (198 FroD and 66 Triangle runs) takes about 30 s of one core.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import platform
import random
import signal
import subprocess
import sys
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
# Run as a script, Python puts bench/ first on the path, where bench/service.py would shadow
# the service package: the project root goes there instead (bench is imported as a package).
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != BENCH]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench._sweep_geometries import has_walls, sweep_cases, with_layers  # noqa: E402

#: Settings: name -> maximum aspect ratio of the layers (None: isotropic).
SETTINGS = {"iso": None, "ar10": 10.0, "ar1000": 1000.0}
TRIANGLE_OPTIONS = "pq30YY"
TIMEOUT = 120.0
#: FroD runs fail beyond this many triangles (a guard against runaway meshes).
MAX_TRIANGLES = 3_000_000
#: Relative tolerance of the mesh's total area against the domain's.
AREA_TOLERANCE = 1e-9
#: Largest-angle thresholds of the summary's run counts (degrees).
THRESHOLDS = (120.0, 130.0, 140.0)
#: Changes of the largest angle below this (degrees) count as unchanged in ``--compare``.
COMPARE_EPSILON = 0.01
WORST_RUNS = 10
#: A part of a curve this many nodes away along it, yet as near as the worst cell's
#: neighbourhood, makes the place "thin" (a sharp trailing edge, a cusp).
THIN_NODES = 5


# ------------------------------------------------------------------------ child process
def _child(connection, root: str) -> None:
    """Body of the meshing process: import ``mesher_core`` from ``root``, then mesh tasks."""
    sys.path.insert(0, root)
    try:
        import mesher_core
    except BaseException as exc:  # report, whatever it is, rather than die silently
        connection.send({"ready": False, "error": f"{type(exc).__name__}: {exc}"})
        return
    connection.send({"ready": True, "module": mesher_core.__file__})
    while True:
        task = connection.recv()
        if task is None:
            return
        connection.send(_mesh(mesher_core, task))


def _mesh(mesher_core, task: dict) -> dict:
    """Mesh one task (``document``, ``engine``, ``seed``, ``max_triangles``) in the child."""
    np.random.seed(task["seed"])
    random.seed(task["seed"])
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            geometry = mesher_core.load_geometry(task["document"])
            started = time.perf_counter()
            if task["engine"] == "triangle":
                mesh = mesher_core.generate(geometry, "triangle",
                                            triangle_options=TRIANGLE_OPTIONS)
            else:
                mesh = mesher_core.generate(geometry, "frod",
                                            max_triangles=task["max_triangles"])
            seconds = time.perf_counter() - started
        cells = mesher_core.cell_quality(mesh)
    except Exception as exc:
        return {"status": "error", "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=6)}
    return {"status": "ok", "seconds": seconds, "points": np.asarray(mesh.points),
            "triangles": np.asarray(mesh.triangles),
            "max_angle": np.asarray(cells["max_angle"]),
            "min_angle": np.asarray(cells["min_angle"]),
            "warnings": [str(w.message) for w in caught]}


class Worker:
    """One meshing child process, started on demand and replaced after a crash or a hang."""

    def __init__(self, root: Path) -> None:
        self.root = str(root)
        self.context = multiprocessing.get_context("fork")
        self.process = None
        self.connection = None
        self.module: str | None = None

    def start(self) -> None:
        """Fork the child and check which ``mesher_core`` it imported."""
        parent, child = self.context.Pipe()
        self.process = self.context.Process(target=_child, args=(child, self.root),
                                            daemon=True)
        self.process.start()
        child.close()
        self.connection = parent
        if not parent.poll(120):
            self.stop()
            raise RuntimeError("the meshing process did not start")
        hello = parent.recv()
        if not hello["ready"]:
            raise RuntimeError(f"cannot import mesher_core from {self.root}: {hello['error']}")
        self.module = hello["module"]
        if not Path(self.module).resolve().is_relative_to(Path(self.root).resolve()):
            raise RuntimeError(f"mesher_core was imported from {self.module}, not from "
                               f"{self.root}")

    def run(self, task: dict, timeout: float) -> dict:
        """The child's answer to ``task``, or a ``timeout`` / ``crash`` status."""
        if self.process is None or not self.process.is_alive():
            self.start()
        started = time.perf_counter()
        self.connection.send(task)
        if self.connection.poll(timeout):
            try:
                return self.connection.recv()
            except EOFError:
                pass
            self.process.join(5)
            code = self.process.exitcode
            self.process = None
            if code is not None and code < 0:
                cause = f"killed by {signal.Signals(-code).name}"
            else:
                cause = f"exit code {code}"
            return {"status": "crash", "error": f"meshing process died ({cause}) after "
                                                f"{time.perf_counter() - started:.1f} s"}
        self.stop()
        return {"status": "timeout", "error": f"no mesh within {timeout:g} s"}

    def stop(self) -> None:
        """Kill the child (SIGKILL: it may be stuck in compiled code) and reap it."""
        if self.process is None:
            return
        if self.process.is_alive():
            self.process.kill()
        self.process.join(5)
        self.process = None

    def close(self) -> None:
        """Ask an idle child to finish, then make sure it has."""
        if self.process is not None and self.process.is_alive():
            try:
                self.connection.send(None)
                self.process.join(10)
            except OSError:
                pass
        self.stop()


# ------------------------------------------------------------------ the input boundary
class Boundary:
    """The input curves of a document as unique nodes, segments and closed loops.

    Parsed here, independently of mesher_core: nodes are points with equal coordinates,
    a closed curve repeating its first point at the end drops the repetition, and open
    non-wake curves are chained end to end into loops.
    """

    def __init__(self, doc: dict) -> None:
        index: dict[tuple[float, float], int] = {}
        points: list[tuple[float, float]] = []
        self.curve_names: list[str] = []
        self.curve_kinds: list[str] = []
        self.curve_nodes: list[np.ndarray] = []
        self.curve_closed: list[bool] = []
        segments, segment_curve = [], []
        for number, curve in enumerate(doc["curves"]):
            kind = curve["kind"]
            closed = bool(curve.get("closed", kind != "wake"))
            raw = [(float(x), float(y)) for x, y in curve["points"]]
            if closed and len(raw) > 1 and raw[0] == raw[-1]:
                raw = raw[:-1]
            nodes = []
            for point in raw:
                if point not in index:
                    index[point] = len(points)
                    points.append(point)
                nodes.append(index[point])
            nodes = np.array(nodes, dtype=np.int64)
            pairs = np.column_stack([nodes, np.roll(nodes, -1)]) if closed else \
                np.column_stack([nodes[:-1], nodes[1:]])
            segments.append(pairs)
            segment_curve.append(np.full(len(pairs), number))
            self.curve_names.append(curve["name"])
            self.curve_kinds.append(kind)
            self.curve_nodes.append(nodes)
            self.curve_closed.append(closed)
        self.points = np.array(points, dtype=np.float64).reshape(-1, 2)
        self.segments = np.vstack(segments)
        self.segment_curve = np.concatenate(segment_curve)
        is_wake = np.array([k == "wake" for k in self.curve_kinds])
        self.loop_segment = ~is_wake[self.segment_curve]
        self.loops = self._loops()

    def _loops(self) -> list[np.ndarray]:
        """Node indices of every closed loop (closed curves and chains of open curves)."""
        loops, chains = [], []
        for nodes, kind, closed in zip(self.curve_nodes, self.curve_kinds, self.curve_closed):
            if kind == "wake":
                continue
            (loops if closed else chains).append(list(nodes))
        while chains:
            loop = chains.pop(0)
            while loop[-1] != loop[0]:
                for k, chain in enumerate(chains):
                    if chain[0] == loop[-1] or chain[-1] == loop[-1]:
                        link = chains.pop(k)
                        loop += (link if link[0] == loop[-1] else link[::-1])[1:]
                        break
                else:
                    raise ValueError("open curves that do not chain into a closed loop")
            loops.append(loop[:-1])
        return [np.array(loop, dtype=np.int64) for loop in loops]

    def fluid_area(self) -> float:
        """Area of the fluid: loops at even nesting depth add, at odd depth subtract."""
        total = []
        polygons = [self.points[loop] for loop in self.loops]
        for k, polygon in enumerate(polygons):
            area = abs(_shoelace(polygon))
            depth = sum(_inside(polygon[0], other)
                        for j, other in enumerate(polygons) if j != k)
            total.append(area if depth % 2 == 0 else -area)
        return math.fsum(total)


def _shoelace(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * math.fsum(np.concatenate([x * np.roll(y, -1), -np.roll(x, -1) * y]))


def _inside(point: np.ndarray, polygon: np.ndarray) -> bool:
    """Even-odd point-in-polygon test (``point`` not on the polygon)."""
    xa, ya = polygon[:, 0], polygon[:, 1]
    xb, yb = np.roll(xa, -1), np.roll(ya, -1)
    straddle = (ya > point[1]) != (yb > point[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        crossing = xa + (point[1] - ya) * (xb - xa) / (yb - ya)
    return bool(np.count_nonzero(straddle & (point[0] < crossing)) % 2)


# ------------------------------------------------------------------- conformity checks
def check_mesh(points: np.ndarray, triangles: np.ndarray, boundary: Boundary) -> dict:
    """Independent checks of one mesh against its input; counts of offending items.

    Returns a dict of check name -> count (0: fine), ``area_relative_error`` and
    ``conforming`` (every count 0 and the area within :data:`AREA_TOLERANCE`).
    """
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    n = len(points)
    counts: dict[str, int] = {}
    counts["index_out_of_range"] = int(np.count_nonzero((triangles < 0) | (triangles >= n)))
    if counts["index_out_of_range"] or not len(triangles):
        counts["no_triangles"] = int(not len(triangles))
        return {**counts, "area_relative_error": math.inf, "conforming": False}
    corners = points[triangles]
    d1, d2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    areas = 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    counts["non_positive_area"] = int(np.count_nonzero(~(areas > 0)))
    counts["duplicate_points"] = n - len(np.unique(points, axis=0))
    counts["unused_points"] = n - len(np.unique(triangles))

    # Input nodes in the mesh, by exact coordinates.
    where: dict[tuple[float, float], int] = {}
    for i, p in enumerate(map(tuple, points.tolist())):
        where.setdefault(p, i)                   # the first of duplicates
    node_map = np.array([where.get(tuple(p), -1) for p in boundary.points.tolist()],
                        dtype=np.int64)
    counts["missing_input_nodes"] = int(np.count_nonzero(node_map < 0))

    directed = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    counts["repeated_directed_edges"] = len(directed) - len(np.unique(directed, axis=0))
    low, high = directed.min(axis=1), directed.max(axis=1)
    keys, uses = np.unique(low * n + high, return_counts=True)
    counts["edges_in_over_two_triangles"] = int(np.count_nonzero(uses > 2))

    segments = node_map[boundary.segments]
    known = (segments >= 0).all(axis=1)
    segment_keys = segments.min(axis=1) * n + segments.max(axis=1)
    position = np.clip(np.searchsorted(keys, segment_keys), 0, len(keys) - 1)
    present = known & (keys[position] == segment_keys)
    segment_uses = np.where(present, uses[position], 0)
    counts["missing_segments"] = int(np.count_nonzero(~present))
    counts["boundary_segments_not_in_one_triangle"] = int(np.count_nonzero(
        present & boundary.loop_segment & (segment_uses != 1)))
    counts["wake_segments_not_in_two_triangles"] = int(np.count_nonzero(
        present & ~boundary.loop_segment & (segment_uses != 2)))
    loop_keys = segment_keys[present & boundary.loop_segment]
    counts["stray_boundary_edges"] = int(np.count_nonzero(~np.isin(keys[uses == 1],
                                                                   loop_keys)))

    expected = boundary.fluid_area()
    error = abs(math.fsum(areas.tolist()) - expected) / abs(expected)
    counts["area_mismatch"] = int(not error <= AREA_TOLERANCE)
    return {**counts, "area_relative_error": error,
            "conforming": not any(counts.values())}


# ------------------------------------------------------------------ where the worst is
def corner_angles(boundary: Boundary) -> np.ndarray:
    """The angle between the two faces at every loop node (180: straight; NaN off loops)."""
    angles = np.full(len(boundary.points), np.nan)
    for loop in boundary.loops:
        here = boundary.points[loop]
        before = np.roll(here, 1, axis=0) - here
        after = np.roll(here, -1, axis=0) - here
        cosine = (before * after).sum(axis=1) / (np.hypot(*before.T) * np.hypot(*after.T))
        angles[loop] = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    return angles


def _segment_distance(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    edge, offset = end - start, point - start
    t = np.clip((offset * edge).sum(axis=1) / (edge * edge).sum(axis=1), 0.0, 1.0)
    return float(np.hypot(*(offset - t[:, None] * edge).T).min())


def describe_location(cell: np.ndarray, points: np.ndarray, boundary: Boundary) -> dict:
    """What lies at a cell (the worst one), in terms of the input curves.

    Measured from the cell's centroid, with ``reach`` twice the cell's longest edge: the
    nearest input node (its curve, index there, the angle between its two faces and its
    distance in units of their mean length), the nearest curve that shares no node with
    that one (``other``, far fields aside, and its distance), the curves within reach, and
    a ``label`` of what applies: ``gap A/B`` (two curves within reach that share no node),
    ``thin C``
    (a part of the nearest node's curve more than :data:`THIN_NODES` nodes away along it is
    within reach too: a sharp trailing edge, a cusp), ``corner N deg at C #k`` (the
    sharpest corner under 150 degrees among the nodes within reach), ``wake``,
    ``boundary`` (a curve within reach), else ``interior``.
    """
    corners = points[cell]
    centre = corners.mean(axis=0)
    reach = 2.0 * float(np.hypot(*(corners - np.roll(corners, 1, axis=0)).T).max())
    angles = corner_angles(boundary)
    distance = np.hypot(*(boundary.points - centre).T)
    node = int(np.argmin(distance))
    names = boundary.curve_names
    owners = [(c, int(np.flatnonzero(nodes == node)[0]))
              for c, nodes in enumerate(boundary.curve_nodes) if node in nodes]
    curve, position = owners[0]
    first, second = boundary.segments[:, 0], boundary.segments[:, 1]
    starts, ends = boundary.points[first], boundary.points[second]
    face = float(np.hypot(*(starts - ends)[(first == node) | (second == node)].T).mean())
    gaps = [_segment_distance(centre, starts[boundary.segment_curve == k],
                              ends[boundary.segment_curve == k]) for k in range(len(names))]
    node_sets = [set(nodes.tolist()) for nodes in boundary.curve_nodes]
    near = [k for k, kind in enumerate(boundary.curve_kinds)
            if kind != "wake" and gaps[k] <= reach]
    labels = [f"gap {names[a]}/{names[b]}" for i, a in enumerate(near) for b in near[i + 1:]
              if not node_sets[a] & node_sets[b]][:1]
    if boundary.curve_closed[curve] and boundary.curve_kinds[curve] != "wake":
        mine = np.flatnonzero(boundary.segment_curve == curve)
        along = np.arange(len(mine))
        count = len(mine)
        apart = np.minimum(np.abs(along - position), count - np.abs(along - position))
        apart = np.minimum(apart, np.minimum(np.abs(along + 1 - position),
                                             count - np.abs(along + 1 - position)))
        far = mine[apart > THIN_NODES]
        if len(far) and _segment_distance(centre, starts[far], ends[far]) <= reach:
            labels.append(f"thin {names[curve]}")
    close = np.flatnonzero((distance <= reach) & (angles < 150.0))
    if len(close):
        sharpest = int(close[np.argmin(angles[close])])
        at = next((names[c], int(np.flatnonzero(nodes == sharpest)[0]))
                  for c, nodes in enumerate(boundary.curve_nodes) if sharpest in nodes)
        labels.append(f"corner {angles[sharpest]:.0f} deg at {at[0]} #{at[1]}")
    if any(boundary.curve_kinds[k] == "wake" and gaps[k] <= reach for k in range(len(names))):
        labels.append("wake")
    if not labels:
        labels.append("boundary" if near else "interior")
    others = [k for k, kind in enumerate(boundary.curve_kinds)
              if kind not in ("wake", "farfield") and not node_sets[k] & node_sets[curve]]
    other = min(others, key=lambda k: gaps[k]) if others else None
    return {"x": float(centre[0]), "y": float(centre[1]), "curve": names[curve],
            "node": position,
            "corner": None if np.isnan(angles[node]) else float(angles[node]),
            "distance_in_faces": float(distance[node] / face),
            "other": None if other is None else names[other],
            "other_distance": None if other is None else gaps[other],
            "near": [names[k] for k in near], "label": ", ".join(labels)}


# --------------------------------------------------------------------------- one run
def _measure(answer: dict, boundary: Boundary, locate: bool) -> dict:
    """Figures and checks of one engine's answer (statuses other than ``ok`` pass through)."""
    if answer["status"] != "ok":
        return {key: answer[key] for key in ("status", "error", "traceback") if key in answer}
    max_angle, min_angle = answer["max_angle"], answer["min_angle"]
    result = {
        "status": "ok", "error": None,
        "triangles": int(len(answer["triangles"])), "points": int(len(answer["points"])),
        "max_angle": float(max_angle.max()), "min_angle": float(min_angle.min()),
        "share_over_120": float(np.mean(max_angle > 120.0)),
        "share_over_135": float(np.mean(max_angle > 135.0)),
        "cells_over_120": int(np.count_nonzero(max_angle > 120.0)),
        "seconds": float(answer["seconds"]),
        "warnings": answer.get("warnings", []),
    }
    checks = check_mesh(answer["points"], answer["triangles"], boundary)
    result["conforming"] = checks.pop("conforming")
    result["area_relative_error"] = checks.pop("area_relative_error")
    result["checks"] = {k: v for k, v in checks.items() if v}
    if locate:
        worst = int(np.argmax(max_angle))
        result["worst"] = describe_location(answer["triangles"][worst], answer["points"],
                                            boundary)
    return result


def run_case(worker: Worker, name: str, setting: str, doc: dict, args) -> dict:
    """FroD (and Triangle for ``iso``) on one document; the run's record."""
    boundary = Boundary(doc)
    task = {"document": doc, "seed": args.seed, "max_triangles": args.max_triangles}
    record = {"case": name, "setting": setting, "layers": doc.get("layers"),
              "boundary_nodes": int(len(boundary.points))}
    record.update(_measure(worker.run({**task, "engine": "frod"}, args.timeout), boundary,
                           locate=True))
    if setting == "iso":
        record["triangle"] = _measure(worker.run({**task, "engine": "triangle"},
                                                 args.timeout), boundary, locate=False)
    return record


def selected_runs(only: list[str], settings: list[str]) -> list[tuple[str, str, dict]]:
    """(case, setting, document) of every run asked for, in sweep order."""
    runs = []
    for name, doc in sweep_cases():
        if only and not any(part in name for part in only):
            continue
        for setting in settings:
            ratio = SETTINGS[setting]
            if ratio is None:
                runs.append((name, setting, doc))
            elif has_walls(doc):
                runs.append((name, setting, with_layers(doc, max_aspect_ratio=ratio)))
    return runs


# ---------------------------------------------------------------------------- printing
def _number(value, spec: str, missing: str = "-") -> str:
    return missing if value is None else format(value, spec)


HEADER = (f"{'case':<38}{'set':<7}{'triangles':>10}{'max':>8}{'min':>7}{'>120%':>7}"
          f"{'>135%':>7}{'s':>7}  {'Tri tri':>8}{'Tri max':>8}  worst cell / status")


def row(record: dict) -> str:
    """One line of the table."""
    start = f"{record['case']:<38}{record['setting']:<7}"
    if record["status"] != "ok":
        return start + f"{'':>53}  {record['status'].upper()}: {record['error']}"[:300]
    tri = record.get("triangle") or {}
    tri_ok = tri.get("status") == "ok"
    worst = record["worst"]
    note = f"{worst['label']} at ({worst['x']:.4g}, {worst['y']:.4g})"
    if not record["conforming"]:
        note = "NON-CONFORMING " + ",".join(record["checks"]) + "; " + note
    if tri and not tri_ok:
        note += f"; Triangle {tri['status']}"
    elif tri_ok and not tri["conforming"]:
        note += "; Triangle NON-CONFORMING " + ",".join(tri["checks"])
    return (start + f"{record['triangles']:>10,}{record['max_angle']:>8.2f}"
            f"{record['min_angle']:>7.2f}{100 * record['share_over_120']:>7.2f}"
            f"{100 * record['share_over_135']:>7.2f}{record['seconds']:>7.2f}  "
            f"{_number(tri.get('triangles') if tri_ok else None, ',d'):>8}"
            f"{_number(tri.get('max_angle') if tri_ok else None, '.2f'):>8}  {note}")


def reproduce(record: dict, root: str | None = None) -> str:
    """The command that repeats one run (``root``: the ``--root`` used, if not this one)."""
    where = "" if root is None or Path(root).resolve() == ROOT else f" --root {root}"
    return (f"nice -n 19 {sys.executable} {Path(__file__).resolve()} --only {record['case']} "
            f"--settings {record['setting']}{where}")


def summary(records: list[dict], root: str | None = None) -> list[str]:
    """The summary's lines (``root``: the checkout meshed with, for the commands)."""
    lines = []
    ok = [r for r in records if r["status"] == "ok"]
    lines.append(f"runs: {len(records)} FroD ({len(ok)} meshed), "
                 f"{sum(1 for r in records if r.get('triangle'))} Triangle")
    pairs = [r for r in ok if r.get("triangle", {}).get("status") == "ok"]
    if pairs:
        frod = np.mean([r["max_angle"] for r in pairs])
        tri = np.mean([r["triangle"]["max_angle"] for r in pairs])
        lines.append(f"mean largest angle, iso ({len(pairs)} cases): FroD {frod:.2f}, "
                     f"Triangle {tri:.2f} deg")
    for setting in SETTINGS:
        these = [r for r in ok if r["setting"] == setting]
        if these and setting != "iso":
            lines.append(f"mean largest angle, {setting} ({len(these)} cases): FroD "
                         f"{np.mean([r['max_angle'] for r in these]):.2f} deg")
    head = f"{'runs with largest angle over':<32}" + "".join(f"{t:>8.0f}" for t in THRESHOLDS)
    lines.append(head)
    for setting in SETTINGS:
        these = [r for r in ok if r["setting"] == setting]
        if these:
            lines.append(f"{'  FroD ' + setting + f' ({len(these)})':<32}" + "".join(
                f"{sum(r['max_angle'] > t for r in these):>8}" for t in THRESHOLDS))
    tri_runs = [r["triangle"] for r in records if r.get("triangle", {}).get("status") == "ok"]
    if tri_runs:
        lines.append(f"{f'  Triangle iso ({len(tri_runs)})':<32}" + "".join(
            f"{sum(r['max_angle'] > t for r in tri_runs):>8}" for t in THRESHOLDS))
    lines.append(f"\nworst {WORST_RUNS} FroD runs:")
    for r in sorted(ok, key=lambda r: -r["max_angle"])[:WORST_RUNS]:
        w = r["worst"]
        corner = "" if w["corner"] is None else f", corner {w['corner']:.1f} deg"
        other = "" if w["other"] is None else \
            f"; {w['other']} {w['other_distance']:.3g} away"
        lines.append(f"  {r['max_angle']:7.2f}  {r['case']:<38}{r['setting']:<7} "
                     f"({w['x']:.5g}, {w['y']:.5g}) {w['label']}; nearest {w['curve']} "
                     f"#{w['node']}{corner}, {w['distance_in_faces']:.2f} faces away{other}")
    problems = [r for r in records if r["status"] != "ok" or not r["conforming"]]
    tri_problems = [r for r in records if r.get("triangle")
                    and (r["triangle"]["status"] != "ok" or not r["triangle"]["conforming"])]
    lines.append(f"\nFroD failures and non-conforming meshes: {len(problems) or 'none'}")
    for r in problems:
        what = (f"{r['status']}: {r['error']}" if r["status"] != "ok" else
                "non-conforming: " + ", ".join(f"{k} {v}" for k, v in r["checks"].items())
                + f" (area error {r['area_relative_error']:.2e})")
        lines.append(f"  {r['case']} {r['setting']}: {what}\n"
                     f"    reproduce: {reproduce(r, root)}")
    if tri_problems:
        lines.append(f"Triangle failures and non-conforming meshes: {len(tri_problems)}")
        for r in tri_problems:
            t = r["triangle"]
            what = t["error"] if t["status"] != "ok" else ", ".join(t["checks"])
            lines.append(f"  {r['case']}: {t['status']} {what}")
    return lines


# ----------------------------------------------------------------------------- compare
def compare(old_path: str, new_path: str) -> int:
    """Print how each run's largest angle changed between two ``--out`` files."""
    old, new = (json.loads(Path(p).read_text()) for p in (old_path, new_path))
    before = {(r["case"], r["setting"]): r for r in old["runs"]}
    after = {(r["case"], r["setting"]): r for r in new["runs"]}
    for label, data in (("old", old), ("new", new)):
        meta = data.get("meta", {})
        print(f"{label}: {meta.get('root', '?')} {meta.get('commit', '?')} "
              f"({meta.get('date', '?')})")
    common = [k for k in before if k in after]
    changes, status_changes = [], []
    for key in common:
        a, b = before[key], after[key]
        if a["status"] == b["status"] == "ok":
            changes.append((b["max_angle"] - a["max_angle"], key, a, b))
        elif a["status"] != b["status"]:
            status_changes.append((key, a, b))
    better = [c for c in changes if c[0] < -COMPARE_EPSILON]
    worse = [c for c in changes if c[0] > COMPARE_EPSILON]
    print(f"\n{len(common)} runs in both ({len(before) - len(common)} only in old, "
          f"{len(after) - len(common)} only in new); largest angle better in {len(better)}, "
          f"worse in {len(worse)}, unchanged (within {COMPARE_EPSILON}) in "
          f"{len(changes) - len(better) - len(worse)}")
    if changes:
        for label, pick in (("old", 2), ("new", 3)):
            angles = [c[pick]["max_angle"] for c in changes]
            print(f"  {label}: mean largest angle {np.mean(angles):.2f}, over "
                  + ", ".join(f"{t:.0f}: {sum(a > t for a in angles)}" for t in THRESHOLDS))
    if better or worse:
        print(f"\n{'change':>8}{'old':>9}{'new':>9}  {'case':<38}{'set':<7}"
              f"{'old tri':>9}{'new tri':>9}  new worst cell")
    for delta, (case, setting), a, b in sorted(better + worse, key=lambda c: c[0]):
        w = b["worst"]
        print(f"{delta:>+8.2f}{a['max_angle']:>9.2f}{b['max_angle']:>9.2f}  {case:<38}"
              f"{setting:<7}{a['triangles']:>9,}{b['triangles']:>9,}  {w['label']} at "
              f"({w['x']:.4g}, {w['y']:.4g})")
    conformity = [(k, before[k], after[k]) for k in common
                  if before[k]["status"] == after[k]["status"] == "ok"
                  and before[k]["conforming"] != after[k]["conforming"]]
    for (case, setting), a, b in status_changes:
        print(f"status {case} {setting}: {a['status']} -> {b['status']} "
              f"{b.get('error') or ''}")
    for (case, setting), a, b in conformity:
        print(f"conforming {case} {setting}: {a.get('conforming')} -> {b.get('conforming')} "
              f"{', '.join(b.get('checks') or {})}")
    return 0


# -------------------------------------------------------------------------------- main
def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                             timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def _load_average() -> str:
    try:
        return " / ".join(f"{value:.2f}" for value in os.getloadavg())
    except OSError:
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", metavar="FILE.json", help="save every run's figures")
    parser.add_argument("--only", default="", metavar="SUBSTRING[,...]",
                        help="only the cases whose name contains one of these")
    parser.add_argument("--settings", default=",".join(SETTINGS),
                        help=f"comma-separated, of {', '.join(SETTINGS)}")
    parser.add_argument("--timeout", type=float, default=TIMEOUT,
                        help="seconds per meshing run")
    parser.add_argument("--max-triangles", type=int, default=MAX_TRIANGLES,
                        help="FroD's budget per run")
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--root", default=os.environ.get("FROD_ROOT", str(ROOT)),
                        help="checkout whose mesher_core meshes (default: $FROD_ROOT or this "
                             "one)")
    parser.add_argument("--write-geometries", metavar="DIR",
                        help="also write each run's document as DIR/CASE-SETTING.json")
    parser.add_argument("--compare", nargs=2, metavar=("OLD.json", "NEW.json"),
                        help="compare two --out files instead of meshing")
    parser.add_argument("--list", action="store_true", help="list the runs and stop")
    args = parser.parse_args(argv)
    if args.compare:
        return compare(*args.compare)

    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    unknown = [s for s in settings if s not in SETTINGS]
    if unknown:
        parser.error(f"unknown settings {', '.join(unknown)}; expected {', '.join(SETTINGS)}")
    only = [part for part in args.only.split(",") if part]
    runs = selected_runs(only, settings)
    if args.list or not runs:
        for name, setting, doc in runs:
            print(f"{name:<38}{setting:<7}{Boundary(doc).points.shape[0]:>6} boundary nodes")
        print(f"{len(runs)} runs")
        return 0 if runs else 1
    if args.write_geometries:
        folder = Path(args.write_geometries)
        folder.mkdir(parents=True, exist_ok=True)
        for name, setting, doc in runs:
            (folder / f"{name}-{setting}.json").write_text(json.dumps(doc))

    root = Path(args.root).resolve()
    worker = Worker(root)
    try:
        worker.start()
    except RuntimeError as exc:
        worker.stop()
        print(f"error: {exc}", file=sys.stderr)
        return 2
    started = time.perf_counter()
    commit = _git(root, "rev-parse", "--short", "HEAD")
    dirty = _git(root, "status", "--porcelain", "--untracked-files=no")
    meta = {"root": str(root), "module": worker.module,
            "commit": None if commit is None else commit + ("+dirty" if dirty else ""),
            "date": time.strftime("%Y-%m-%d %H:%M:%S"), "python": platform.python_version(),
            "settings": settings, "only": only, "timeout": args.timeout,
            "triangle_options": TRIANGLE_OPTIONS, "seed": args.seed,
            "load_average_start": _load_average()}
    print(f"FroD quality sweep: {len(runs)} runs, mesher_core from {worker.module} "
          f"({meta['commit']}); timeout {args.timeout:g} s; load average {_load_average()}")
    print(HEADER)
    records = []
    try:
        for name, setting, doc in runs:
            records.append(run_case(worker, name, setting, doc, args))
            print(row(records[-1]), flush=True)
    finally:
        worker.close()
    meta["seconds"] = time.perf_counter() - started
    meta["load_average_end"] = _load_average()
    print()
    print("\n".join(summary(records, str(root))))
    print(f"\nsweep time {meta['seconds']:.1f} s (meshing "
          f"{sum(r.get('seconds', 0.0) for r in records):.1f} s FroD, "
          f"{sum(r.get('triangle', {}).get('seconds', 0.0) for r in records):.1f} s "
          f"Triangle); load average now {meta['load_average_end']}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"meta": meta, "runs": records}, indent=1) + "\n")
        print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
