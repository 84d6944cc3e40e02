"""Benchmark of FroD's stretched (Navier-Stokes) layers against Triangle (not a test).

Measures, in one run and on the same machine state:

1. *Shared stretched geometries* (``naca0012-wake-ns``, ``three-element-ns``,
   ``channel-bump-ns``): FroD (``generate(geometry)``) against Triangle
   (``generate(geometry, engine="triangle", triangle_options="pq30a<AREA>")``), the area
   tuned to a similar triangle count as ``bench/isotropic.py`` does it. Best of ``--repeat``
   wall times, triangles per second and their ratio, peak memory of each engine in a fresh
   subprocess, and the layer figures of ``quality(mesh)["layers"]`` (number of layers,
   first-layer median aspect ratio, mean growth ratio, max angle over the layer cells and
   the share of them at most :data:`LAYER_ANGLE_LIMIT`) beside the layer law FroD used
   (``mesh.info["layers"]``: K, q, first height) and the overall max angle of both meshes.
2. *The large case*: a cosine-clustered NACA0012 with a wake line from its trailing edge,
   ``layers: {thickness: 0.05, max_aspect_ratio: 1000}``, in a circular far field of
   radius 20, grown until FroD makes at least 10^6 triangles; the same figures, the
   throughput ratio against its target, and where FroD's time goes: the stages reported
   through ``progress`` in the timed runs, and the finer split that ``generate`` records in
   ``mesh.info["stage_seconds"]`` from one extra run in a fresh process.

Timings exclude reading and validating the geometry. Triangle makes no stretched cells, so
its layer columns are empty; its quality figures are those of the whole mesh.

Usage: ``python bench/stretched.py [--quick] [--repeat 3] [--seed 12345]``. ``--quick`` is
a smoke run: a large case of 10^5 triangles, targets not judged.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parent
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))     # the sibling benchmark, also when imported from elsewhere

import isotropic  # noqa: E402  (puts the project root on the path, too)
from isotropic import (  # noqa: E402
    FARFIELD_RADIUS, SHARED, SURFACE_PER_FARFIELD, Run, StageClock, Tuning, best_of,
    boundary_sizes, load_average, max_rss_mb, mesh_triangle, naca0012_surface, reseed, run_probe,
    tune_triangle, verdict,
)

import mesher_core  # noqa: E402

NS_CASES = ("naca0012-wake-ns", "three-element-ns", "channel-bump-ns")

#: FroD throughput / Triangle pq30's on the large stretched case (issue notes).
TARGET_RATIO = 0.5
#: The isotropic benchmark's memory target, shown for reference (not an issue target here).
REFERENCE_MB_PER_MILLION = isotropic.TARGET_MB_PER_MILLION
#: Layer cells are counted as keeping their near-right angles up to this max angle.
LAYER_ANGLE_LIMIT = 100.0

LARGE_TRIANGLES = 1_000_000
QUICK_LARGE_TRIANGLES = 100_000
#: Surface points of the first large-case attempt. The count grows about as the square of
#: the surface points: the columns follow the surface, and K = ln Sigma / ln q grows as the
#: longest face H shrinks (q - 1 ~ H / delta).
LARGE_SURFACE_POINTS = 1_900
LARGE_LAYERS = {"thickness": 0.05, "max_aspect_ratio": 1000}
#: The wake's faces start at the trailing-edge face and grow by this ratio...
WAKE_GROWTH = 1.1
#: ... up to the far field's spacing, until the wake is this long (chords).
WAKE_LENGTH = 0.5 * FARFIELD_RADIUS


# ------------------------------------------------------------------ the large-case family
def naca_wake_in_circle(surface_points: int) -> dict:
    """NACA0012 with a wake and stretched layers in a circular far field (``frod.geometry/1``).

    The wake is a straight line downstream from the trailing edge (its first point is the
    aerofoil's first node, exactly), whose faces grow geometrically from the trailing-edge
    face so the wall's spacing continues along it.
    """
    surface = naca0012_surface(surface_points)
    farfield_points = max(surface_points // SURFACE_PER_FARFIELD, 16)
    angle = np.linspace(0.0, 2.0 * np.pi, farfield_points, endpoint=False)
    farfield = np.column_stack([0.5 + FARFIELD_RADIUS * np.cos(angle),
                                FARFIELD_RADIUS * np.sin(angle)])
    trailing_edge = surface[0]
    face = float(np.linalg.norm(surface[1] - surface[0]))
    widest = 2.0 * np.pi * FARFIELD_RADIUS / farfield_points
    x = [float(trailing_edge[0])]
    while x[-1] < trailing_edge[0] + WAKE_LENGTH:
        x.append(x[-1] + face)
        face = min(face * WAKE_GROWTH, widest)
    wake = [trailing_edge.tolist()] + [[value, float(trailing_edge[1])] for value in x[1:]]
    return {
        "format": "frod.geometry/1",
        "curves": [
            {"name": "farfield", "kind": "farfield", "closed": True,
             "points": farfield.tolist()},
            {"name": "aerofoil", "kind": "wall", "closed": True, "points": surface.tolist()},
            {"name": "wake", "kind": "wake", "closed": False, "points": wake},
        ],
        "layers": dict(LARGE_LAYERS),
        "tolerance": 0.6,
    }


# ------------------------------------------------------------------------------ timing
class LayerStageClock(StageClock):
    """:class:`isotropic.StageClock` that also splits off the ``wedges`` stage.

    FroD reports ``wedges`` once the stretched layers are built, between ``background``
    and the first ``isotropic`` row. Each row's duration and added nodes are kept too
    (``row_log``), to tell a per-row fixed cost from work that scales with the row.
    """

    def __init__(self) -> None:
        super().__init__()
        self.row_log: list[tuple[float, int]] = []
        self._last: tuple[float, int] | None = None

    def __call__(self, progress: mesher_core.Progress) -> None:
        super().__call__(progress)
        now = self.marks[progress.stage]
        if progress.stage == "isotropic" and self._last is not None:
            self.row_log.append((now - self._last[0], progress.nodes - self._last[1]))
        if progress.stage in ("background", "wedges", "isotropic"):
            self._last = (now, progress.nodes)

    def stages(self) -> dict[str, float]:
        base = super().stages()
        background = self.marks.get("background", self.started)
        wedges = self.marks.get("wedges", background) - background
        return {"background": base["background"], "wedges": wedges,
                "rows": base["rows"] - wedges, "output": base["output"],
                "of which closing": base["of which closing"]}


@dataclass
class FrodRun(Run):
    """A FroD run with the per-row log of its :class:`LayerStageClock`."""

    row_log: list[tuple[float, int]] = field(default_factory=list)


def mesh_frod(geometry: mesher_core.Geometry, seed: int) -> FrodRun:
    reseed(seed)
    clock = LayerStageClock()
    mesh = mesher_core.generate(geometry, progress=clock)
    seconds = time.perf_counter() - clock.started
    return FrodRun(seconds, mesh, clock.stages(), clock.row_log)


def staged_frod(geometry: mesher_core.Geometry) -> tuple[dict[str, float], float,
                                                          mesher_core.Mesh]:
    """One ``generate`` run split into FroD's stages, from ``mesh.info["stage_seconds"]``
    (``mesher_core/_frod.py`` times each stage itself: background, initial triangulation,
    wedges, frontal rows, closing rows, seam reopened, output).

    Returns the seconds of each stage, the process's peak RSS (MB) at the end (meaningful
    in a fresh process, see :func:`run_staged_probe`) and the mesh.
    """
    mesh = mesher_core.generate(geometry)
    return dict(mesh.info["stage_seconds"]), max_rss_mb(), mesh


def staged_probe(geometry_path: str) -> None:
    """Body of the subprocess: :func:`staged_frod` on a geometry file, printed as JSON."""
    seconds, peak, mesh = staged_frod(mesher_core.load_geometry(geometry_path))
    print(json.dumps({"seconds": seconds, "peak_mb": peak, "triangles": mesh.n_triangles,
                      "layer_cells": int(np.count_nonzero(mesh.cell_data["layer"] >= 0))}))


def run_staged_probe(geometry_path: str) -> dict:
    """:func:`staged_frod` in a fresh subprocess (started through isotropic's relay)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(isotropic.ROOT), os.environ.get("PYTHONPATH")])))
    out = subprocess.run(isotropic.RELAY + [sys.executable, __file__, "--staged-probe",
                                            geometry_path],
                         capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise RuntimeError(f"staged FroD probe failed:\n{out.stderr}")
    return json.loads(out.stdout)


# ------------------------------------------------------------------------------ figures
@dataclass
class Figures:
    """What one mesh shows: its quality report and the layer summary (FroD only)."""

    report: dict
    layers: dict | None
    worst: str


def describe_cell(mesh: mesher_core.Mesh, index: int) -> str:
    """Centroid of a cell, and whether it lies in a stretched layer or is protected."""
    x, y = mesh.points[mesh.triangles[index]].mean(axis=0)
    text = f"({x:.4g}, {y:.4g})"
    layer = mesh.cell_data.get("layer")
    if layer is not None and layer[index] >= 0:
        text += f" in layer {int(layer[index])}"
    protected = mesh.cell_data.get("protected")
    if protected is not None and protected[index]:
        text += ", protected"
    return text


def figures(mesh: mesher_core.Mesh, tolerance: float) -> Figures:
    """The quality report of ``mesh`` and, when it has layers, their compact summary."""
    report = mesher_core.quality(mesh, tolerance)
    max_angle = mesher_core.cell_quality(mesh)["max_angle"]
    worst_text = describe_cell(mesh, int(np.argmax(max_angle)))
    layers = report["layers"]
    if layers is None:
        return Figures(report, None, worst_text)
    per_layer = layers["per_layer"]
    growth = [entry["growth_ratio"] for entry in per_layer if entry["growth_ratio"] is not None]
    in_layer = np.asarray(mesh.cell_data["layer"]) >= 0
    summary = {
        "layers": len(per_layer),
        "cells": layers["cells"],
        "first_aspect": per_layer[0]["aspect_ratio_median"] if per_layer else None,
        "mean_growth": float(np.mean(growth)) if growth else None,
        "max_angle": layers["max_angle"],
        "share_within": (float(np.mean(max_angle[in_layer] <= LAYER_ANGLE_LIMIT))
                         if in_layer.any() else None),
    }
    return Figures(report, summary, worst_text)


def fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def probe_memory(path: str, options: str, imports_only: float) -> dict[str, dict]:
    """Peak RSS of each engine meshing ``path`` in a fresh subprocess (isotropic's probe)."""
    out = {}
    for engine, probe in (("FroD", run_probe("frod", path)),
                          ("Triangle", run_probe("triangle", path, options))):
        extra = probe["peak_mb"] - imports_only
        out[engine] = {"peak": probe["peak_mb"], "extra": extra,
                       "per_million": extra / (probe["triangles"] / 1e6),
                       "triangles": int(probe["triangles"])}
    return out


def print_case(name: str, geometry: mesher_core.Geometry, frod: Run, tri: Run, tuning: Tuning,
               memory: dict[str, dict]) -> float:
    """The side-by-side block of one case; returns the throughput ratio."""
    tolerance, sigma = geometry.tolerance, geometry.layers.max_aspect_ratio
    nf, nt = frod.mesh.n_triangles, tri.mesh.n_triangles
    ratio = (nf / frod.seconds) / (nt / tri.seconds)
    f, t = figures(frod.mesh, tolerance), figures(tri.mesh, tolerance)
    law = frod.mesh.info["layers"]
    print(f"\n== {name} (a = {tolerance}) ==")
    # the baseline engine completes the switches to YY: no Steiner point on any curve
    print(f"Triangle options: {tuning.options}YY ({tuning.note})")
    print(f"FroD layer law ({law['law']}): K = {law['K']}, q = {law['q']:.4f}, first height "
          f"{law['first_height']:.3e} (H = {law['longest_wall_face']:.3e}); built "
          f"{law['rows']} wedge rows, {law['nodes']:,} nodes; strings: {law['strings']}")
    rows = [
        ("triangles", f"{nf:,}", f"{nt:,}", ""),
        ("seconds (best)", f"{frod.seconds:.4f}", f"{tri.seconds:.4f}", ""),
        ("triangles / s", f"{nf / frod.seconds:,.0f}", f"{nt / tri.seconds:,.0f}", ""),
        ("ratio FroD / Triangle", f"{ratio:.3f}", "", f">= {TARGET_RATIO} (large case)"),
        ("peak RSS MB", f"{memory['FroD']['peak']:.1f}", f"{memory['Triangle']['peak']:.1f}", ""),
        ("  over imports MB", f"{memory['FroD']['extra']:.1f}",
         f"{memory['Triangle']['extra']:.1f}", ""),
        ("max angle (all cells)", fmt(f.report["angles"]["max"], ".2f"),
         fmt(t.report["angles"]["max"], ".2f"), ""),
        ("max angle p99", fmt(f.report["angles"]["max_angle_p99"], ".2f"),
         fmt(t.report["angles"]["max_angle_p99"], ".2f"), ""),
        ("aspect ratio median", fmt(f.report["aspect_ratio"]["median"], ".2f"),
         fmt(t.report["aspect_ratio"]["median"], ".2f"), ""),
        ("aspect ratio max", fmt(f.report["aspect_ratio"]["max"], ".1f"),
         fmt(t.report["aspect_ratio"]["max"], ".1f"), ""),
    ]
    lay = f.layers or {}
    rows += [
        ("layers present", fmt(lay.get("layers"), "d"), "-", f"K = {law['K']}"),
        ("layer cells", fmt(lay.get("cells"), ","), "-", ""),
        ("first-layer median AR", fmt(lay.get("first_aspect"), ".1f"), "-",
         f"<= Sigma = {sigma:g} (= at faces of length H)"),
        ("mean growth ratio", fmt(lay.get("mean_growth"), ".4f"), "-", f"q = {law['q']:.4f}"),
        ("layer max angle", fmt(lay.get("max_angle"), ".2f"), "-", "~90 + skew"),
        (f"layer max angle <= {LAYER_ANGLE_LIMIT:g}",
         "-" if lay.get("share_within") is None else f"{100 * lay['share_within']:.2f} %", "-",
         ""),
    ]
    print(f"{'':<26}{'FroD':>14}{'Triangle':>14}   reference")
    for label, a, b, ref in rows:
        print(f"{label:<26}{a:>14}{b:>14}   {ref}".rstrip())
    print(f"cell of largest max angle: FroD at {f.worst}, Triangle at {t.worst}")
    return ratio


def print_stages(run: Run) -> None:
    total = sum(value for key, value in run.stages.items() if key != "of which closing")
    parts = ", ".join(f"{name} {seconds:.3f} s ({seconds / total:.0%})"
                      for name, seconds in run.stages.items())
    print(f"FroD stages (fastest timed run, from progress): {parts}")


#: Rows adding fewer nodes than this are nearly empty: their time is the per-row fixed cost.
FEW_NODES = 50


def print_row_costs(run: FrodRun) -> None:
    if not run.row_log:
        return
    seconds = np.array([entry[0] for entry in run.row_log])
    added = np.array([entry[1] for entry in run.row_log])
    few = seconds[added < FEW_NODES]
    text = (f"; the {len(few)} rows adding < {FEW_NODES} nodes: median {1e3 * np.median(few):.2f} "
            f"ms (a fixed cost per row), together {few.sum():.3f} s" if len(few) else "")
    print(f"FroD frontal rows: {len(seconds)} rows, first {1e3 * seconds[0]:.1f} ms "
          f"({added[0]:,} nodes), median {1e3 * np.median(seconds):.2f} ms, "
          f"{1e6 * seconds.sum() / max(added.sum(), 1):.2f} us per node{text}")


def print_staged(probe: dict, reference: Run, imports_only: float) -> None:
    seconds = probe["seconds"]
    total = sum(seconds.values())
    same = (probe["triangles"] == reference.mesh.n_triangles and probe["layer_cells"]
            == int(np.count_nonzero(np.asarray(reference.mesh.cell_data["layer"]) >= 0)))
    print(f"FroD stages (mesh.info['stage_seconds'] of one extra run in a fresh subprocess, "
          f"{total:.3f} s against {reference.seconds:.3f} s for the fastest generate(); "
          + ("same triangle and layer-cell counts" if same else "NOT the same mesh") + f"; "
          f"peak RSS {probe['peak_mb']:.1f} MB, {probe['peak_mb'] - imports_only:.1f} over "
          "imports):")
    print(f"  {'stage':<24}{'seconds':>9}{'share':>8}")
    for name, value in seconds.items():
        print(f"  {name:<24}{value:>9.3f}{value / total:>8.1%}")


# --------------------------------------------------------------------------------- main
def compare(geometry: mesher_core.Geometry, path: str, repeat: int, seed: int,
            imports_only: float, first: Run | None = None):
    frod = best_of(lambda: mesh_frod(geometry, seed), repeat, first)
    tuning = tune_triangle(geometry, frod.mesh.n_triangles, float(frod.mesh.areas().sum()), seed)
    tri = best_of(lambda: mesh_triangle(geometry, tuning.options, seed), repeat)
    memory = probe_memory(path, tuning.options, imports_only)
    return frod, tri, tuning, memory


def grow_large_case(target: int, seed: int) -> tuple[dict, mesher_core.Geometry, Run, int]:
    """The smallest family member (from the first guess up) with at least ``target`` triangles."""
    surface = max(int(LARGE_SURFACE_POINTS * math.sqrt(target / LARGE_TRIANGLES)), 40)
    while True:
        document = naca_wake_in_circle(surface)
        geometry = mesher_core.load_geometry(document)
        run = mesh_frod(geometry, seed)
        if run.mesh.n_triangles >= target:
            return document, geometry, run, surface
        surface = int(surface * math.sqrt(target / run.mesh.n_triangles) * 1.02) + 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: large case of 1e5 triangles, targets not judged")
    parser.add_argument("--repeat", type=int, default=3, help="runs per case; the best counts")
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--staged-probe", metavar="GEOMETRY", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.staged_probe:
        staged_probe(args.staged_probe)
        return 0
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")

    import triangle  # noqa: F401  (fail early when the baseline is missing)

    started = time.perf_counter()
    print(f"FroD stretched-layer benchmark{' (--quick: targets not judged)' if args.quick else ''}"
          f"; seed {args.seed}, {os.cpu_count()} CPUs, Python {sys.version.split()[0]}, "
          f"load average {load_average()} (1/5/15 min; the machine is shared)")
    imports_only = run_probe("none")["peak_mb"]
    print(f"Peak RSS is measured in fresh subprocesses; importing alone takes "
          f"{imports_only:.1f} MB")

    print(f"\n1. Shared stretched geometries, best of {args.repeat} runs")
    for name in NS_CASES:
        path = SHARED / "geometries" / f"{name}.json"
        geometry = mesher_core.load_geometry(path)
        frod, tri, tuning, memory = compare(geometry, str(path), args.repeat, args.seed,
                                            imports_only)
        print_case(name, geometry, frod, tri, tuning, memory)
        print_stages(frod)
        print_row_costs(frod)

    target = QUICK_LARGE_TRIANGLES if args.quick else LARGE_TRIANGLES
    document, geometry, first, surface = grow_large_case(target, args.seed)
    print(f"\n2. Large case: NACA0012 with a wake, layers {LARGE_LAYERS}, in a circle of radius "
          f"{FARFIELD_RADIUS:g}; {boundary_sizes(document)} boundary nodes; best of "
          f"{args.repeat} runs")
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "large.json")
        with open(path, "w") as stream:
            json.dump(document, stream)
        frod, tri, tuning, memory = compare(geometry, path, args.repeat, args.seed,
                                            imports_only, first)
        ratio = print_case("large case", geometry, frod, tri, tuning, memory)
        info = frod.mesh.info
        print(f"FroD counters: {info['rows']} frontal rows ({info['closing_rows']} closing), "
              f"{info['nodes_inserted']:,} isotropic nodes, {info['layers']['nodes']:,} wedge "
              f"nodes, {info['merged']:,} merged, {info['discarded']:,} discarded, "
              f"{info['splits']:,} splits")
        print_stages(frod)
        print_row_costs(frod)
        staged = run_staged_probe(path)
    print_staged(staged, frod, imports_only)

    print("\nTargets" + (" (quick run: the large case is below 1e6 triangles, verdicts "
                         "indicative)" if args.quick else ""))
    print(f"  throughput ratio FroD / Triangle pq30, large case >= {TARGET_RATIO}: "
          f"{ratio:.3f} -> {verdict(ratio >= TARGET_RATIO)}")
    per_million = memory["FroD"]["per_million"]
    print(f"  FroD peak memory, large case: {memory['FroD']['peak']:.1f} MB, "
          f"{per_million:.1f} MB per million triangles over imports (Triangle "
          f"{memory['Triangle']['per_million']:.1f}; isotropic target <= "
          f"{REFERENCE_MB_PER_MILLION:.0f}, for reference: "
          f"{verdict(per_million <= REFERENCE_MB_PER_MILLION)})")
    print(f"\ntotal benchmark time {time.perf_counter() - started:.1f} s, "
          f"load average now {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
