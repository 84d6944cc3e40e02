"""Benchmark of the isotropic FroD mesher against Triangle (not a test).

Measures, in one run and on the same machine state:

1. *Euler geometries* (the shared ``naca0012-euler``, ``three-element-euler`` and
   ``square-hole``): FroD (``generate(geometry)``) against Triangle
   (``generate(geometry, engine="triangle", triangle_options="pq30a<AREA>")``), the maximum
   area tuned so that Triangle makes about as many triangles as FroD (within
   :data:`COUNT_TOLERANCE`); plain ``pq30`` when it already makes at least that many. Best
   of ``--repeat`` wall times, triangles per second, their ratio and the quality figures of
   :func:`mesher_core.quality` side by side.
2. *The large case*: a NACA0012 with a finely discretised surface inside a circular far
   field of radius 20, grown until FroD makes at least 10^6 triangles; throughput against
   Triangle tuned the same way, the time of each FroD stage, and the peak memory of each
   engine in a fresh subprocess (``ru_maxrss`` of a child that loads and meshes minus that
   of a child that only imports).
3. *Time against size*: the same family at sizes from 10^4 to 10^6 FroD triangles and the
   least-squares slope of log time against log triangles.

Timings exclude reading and validating the geometry (loaded once, then meshed). Triangle
is timed through the engine wrapper, which also finds hole points and copies the result
into a :class:`~mesher_core.Mesh`; the time inside ``triangle.triangulate`` alone is shown
beside it ("bare"). Everything here is deterministic; ``--seed`` reseeds NumPy's and
Python's global generators before every meshing run in case an engine draws from them.

Usage: ``python bench/isotropic.py [--quick] [--repeat 3] [--seed 12345] [--profile]``.
``--quick`` is a smoke run: no 10^6 case, smaller sizes, targets not judged.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import json
import math
import os
import pstats
import random
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))      # run from a checkout without installing

import mesher_core  # noqa: E402  (after the path fix above)

SHARED = Path(os.environ.get("FROD_SHARED", ROOT.parent / "shared"))
EULER_CASES = ("naca0012-euler", "three-element-euler", "square-hole")

# Targets of the isotropic mesher (issue notes).
TARGET_RATIO = 0.3            # FroD throughput / Triangle q30's, large case
TARGET_SLOPE = 1.15           # log time / log triangles
TARGET_MB_PER_MILLION = 400.0
TARGET_SHARE_OVER_90 = 0.05   # at a = 0.6
TARGET_P99_MAX_ANGLE = 100.0
TARGET_SHARE_AREA_RATIO = 0.02

#: Triangle's count must land within this share of FroD's.
COUNT_TOLERANCE = 0.10
#: ... and the tuning aims at this, so a little noise in the count law does not cost runs.
COUNT_AIM = 0.04
MAX_TUNING_RUNS = 12

LARGE_TRIANGLES = 1_000_000
QUICK_LARGE_TRIANGLES = 100_000
SIZES = (10_000, 30_000, 100_000, 300_000)             # plus the large case itself
QUICK_SIZES = (3_000, 10_000, 30_000)
#: Surface points of the first large-case attempt; triangles grow as its square.
LARGE_SURFACE_POINTS = 3_700
#: Surface points per far-field point in the family (the shared NACA case has ~3).
SURFACE_PER_FARFIELD = 10
FARFIELD_RADIUS = 20.0


# ------------------------------------------------------------------ the large-case family
def naca0012_surface(n_points: int) -> np.ndarray:
    """Closed NACA0012 (sharp trailing edge), chord 1, counter-clockwise from the trailing edge.

    Nodes are cosine-clustered in x towards both edges, as aerofoil surfaces usually are.
    """
    half = max(n_points // 2, 3)
    x = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, half + 1)))
    # The closed-trailing-edge variant of the thickness law (last coefficient -0.1036).
    t = 0.6 * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3
               - 0.1036 * x**4)
    upper = np.column_stack([x[::-1], t[::-1]])[:-1]   # trailing edge to leading edge
    lower = np.column_stack([x, -t])[:-1]               # leading edge back, trailing edge once
    return np.vstack([upper, lower])


def naca_in_circle(surface_points: int) -> dict:
    """The large-case geometry: NACA0012 in a circular far field, as a ``frod.geometry/1`` dict."""
    farfield_points = max(surface_points // SURFACE_PER_FARFIELD, 16)
    angle = np.linspace(0.0, 2.0 * np.pi, farfield_points, endpoint=False)
    farfield = np.column_stack([0.5 + FARFIELD_RADIUS * np.cos(angle),
                                FARFIELD_RADIUS * np.sin(angle)])
    return {
        "format": "frod.geometry/1",
        "curves": [
            {"name": "farfield", "kind": "farfield", "closed": True,
             "points": farfield.tolist()},
            {"name": "aerofoil", "kind": "wall", "closed": True,
             "points": naca0012_surface(surface_points).tolist()},
        ],
        "tolerance": 0.6,
    }


def boundary_sizes(document: dict) -> str:
    return " + ".join(f"{len(c['points'])} {c['name']}" for c in document["curves"])


# ------------------------------------------------------------------------------ timing
@dataclass
class Run:
    """One meshing run: wall seconds, the mesh, and per-stage seconds (FroD only)."""

    seconds: float
    mesh: mesher_core.Mesh
    stages: dict[str, float] = field(default_factory=dict)


class StageClock:
    """A progress callback that turns FroD's reports into stage durations.

    FroD reports ``background`` once the background mesh and the initial triangulation
    exist, ``isotropic`` after every frontal row, and ``generate`` reports ``done`` once the
    final :class:`~mesher_core.Mesh` is built; what lies between the last row and ``done``
    is the output stage (triangle list, boundary edges, copies into the mesh). Rows after
    the first row that added no node (the fronts have met; FroD then runs closing rows
    over the whole mesh) are also summed apart, as ``of which closing``.
    """

    def __init__(self) -> None:
        self.started = time.perf_counter()
        self.marks: dict[str, float] = {}
        self.fronts_met: float | None = None
        self.nodes = -1

    def __call__(self, progress: mesher_core.Progress) -> None:
        now = time.perf_counter()
        self.marks[progress.stage] = now
        if progress.stage == "isotropic":
            if progress.nodes == self.nodes and self.fronts_met is None:
                self.fronts_met = now
            self.nodes = progress.nodes

    def stages(self) -> dict[str, float]:
        background = self.marks.get("background", self.started)
        rows = self.marks.get("isotropic", background)
        done = self.marks.get("done", rows)
        met = rows if self.fronts_met is None else self.fronts_met
        return {"background": background - self.started, "rows": rows - background,
                "output": done - rows, "of which closing": rows - met}


@contextlib.contextmanager
def bare_triangle_clock() -> Iterator[list[float]]:
    """Time spent inside ``triangle.triangulate`` while the block runs (one entry per call)."""
    import triangle

    original = triangle.triangulate
    spent: list[float] = []

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            spent.append(time.perf_counter() - start)

    triangle.triangulate = timed
    try:
        yield spent
    finally:
        triangle.triangulate = original


def reseed(seed: int) -> None:
    np.random.seed(seed)
    random.seed(seed)


def mesh_frod(geometry: mesher_core.Geometry, seed: int) -> Run:
    reseed(seed)
    clock = StageClock()
    mesh = mesher_core.generate(geometry, progress=clock)
    seconds = time.perf_counter() - clock.started
    return Run(seconds, mesh, clock.stages())


def mesh_triangle(geometry: mesher_core.Geometry, options: str, seed: int) -> Run:
    reseed(seed)
    with bare_triangle_clock() as spent:
        start = time.perf_counter()
        mesh = mesher_core.generate(geometry, engine="triangle", triangle_options=options)
        seconds = time.perf_counter() - start
    return Run(seconds, mesh, {"bare": sum(spent)})


def best_of(runs: Callable[[], Run], repeat: int, first: Run | None = None) -> Run:
    """The fastest of ``repeat`` runs (``first``, already done, counts as one of them)."""
    done = [first] if first is not None else []
    while len(done) < repeat:
        done.append(runs())
    return min(done, key=lambda run: run.seconds)


# ----------------------------------------------------------------- Triangle area tuning
@dataclass
class Tuning:
    options: str
    triangles: int
    runs: int
    note: str


def area_switch(area: float) -> str:
    """Triangle's ``a`` switch: its parser reads digits and a point only, no exponent."""
    digits = max(0, 7 - math.floor(math.log10(area)))
    return "a" + f"{area:.{digits}f}".rstrip("0").rstrip(".")


def tune_triangle(geometry: mesher_core.Geometry, target: int, fluid_area: float,
                  seed: int) -> Tuning:
    """Maximum-area switch that makes Triangle's ``pq30`` count land near ``target``.

    Bisection on log(area), keeping a bracket; each step is a secant step in log-log space
    (the count goes roughly as 1/area once the area bound dominates), falling back to the
    bracket's geometric mean when the secant leaves the bracket.
    """
    def count(options: str) -> int:
        reseed(seed)
        return mesher_core.generate(geometry, engine="triangle",
                                    triangle_options=options).n_triangles

    plain = count("pq30")
    if plain >= (1.0 - COUNT_TOLERANCE) * target:
        return Tuning("pq30", plain, 1, "plain pq30 already makes at least as many")
    # Triangle's area-bounded triangles average ~0.65 of the bound; the graded part
    # (plain count) remains roughly on top.
    area = fluid_area / (0.65 * max(target - plain, 1))
    too_fine: tuple[float, int] | None = None     # (log area, log count) with count > target
    too_coarse: tuple[float, int] | None = None
    runs = 1
    best = ("pq30", plain)
    while runs < MAX_TUNING_RUNS:
        options = "pq30" + area_switch(area)
        made = count(options)
        runs += 1
        if abs(made / target - 1.0) < abs(best[1] / target - 1.0):
            best = (options, made)
        if abs(made / target - 1.0) <= COUNT_AIM:
            break
        point = (math.log(area), math.log(made))
        if made > target:
            too_fine = point
        else:
            too_coarse = point
        if too_fine and too_coarse:
            (a0, c0), (a1, c1) = too_fine, too_coarse
            step = a0 + (math.log(target) - c0) * (a1 - a0) / (c1 - c0) if c1 != c0 else None
            inside = step is not None and min(a0, a1) < step < max(a0, a1)
            area = math.exp(step if inside else 0.5 * (a0 + a1))
        else:
            area *= made / target              # count ~ 1 / area
    options, made = best
    within = abs(made / target - 1.0) <= COUNT_TOLERANCE
    note = f"area tuned in {runs} Triangle runs" + ("" if within else ", NOT within 10 %")
    return Tuning(options, made, runs, note)


# ------------------------------------------------------------------------------ memory
def max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # KiB on Linux


def memory_probe(engine: str, geometry_path: str, options: str) -> None:
    """Body of the subprocess: mesh (unless ``engine`` is ``none``) and print peak RSS as JSON."""
    import triangle  # noqa: F401  (both children import the same modules)

    report: dict[str, float] = {}
    if engine != "none":
        geometry = mesher_core.load_geometry(geometry_path)
        if engine == "frod":
            mesh = mesher_core.generate(geometry)
        else:
            mesh = mesher_core.generate(geometry, engine="triangle", triangle_options=options)
        report["triangles"] = mesh.n_triangles
    report["peak_mb"] = max_rss_mb()
    print(json.dumps(report))


#: Starts the probe from a small intermediate interpreter. Linux carries the high-water
#: mark of the exec-ing process's memory over into ``ru_maxrss`` of the new program, so a
#: probe started directly by this (by then large) process would report at least this
#: process's peak; the relay's own footprint (~10 MB) is below what the probes import.
RELAY = [sys.executable, "-S", "-c",
         "import subprocess, sys; sys.exit(subprocess.call(sys.argv[1:]))"]


def run_probe(engine: str, geometry_path: str = "-", options: str = "-") -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    out = subprocess.run(RELAY + [sys.executable, __file__, "--memory-probe", engine,
                                  geometry_path, options],
                         capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise RuntimeError(f"memory probe of {engine} failed:\n{out.stderr}")
    return json.loads(out.stdout)


# ----------------------------------------------------------------------------- printing
def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def percent(value: float | None) -> str:
    return "-" if value is None else f"{100.0 * value:.2f} %"


def degrees(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


QUALITY_ROWS = (
    ("max angle > 90 deg", lambda q: percent(q["angles"]["share_max_angle_over_90"])),
    ("max angle > 120 deg", lambda q: percent(q["angles"]["share_max_angle_over_120"])),
    ("max angle p99", lambda q: degrees(q["angles"]["max_angle_p99"])),
    ("max angle", lambda q: degrees(q["angles"]["max"])),
    ("min angle", lambda q: degrees(q["angles"]["min"])),
    ("area ratio > 2", lambda q: percent(q["area_ratio"]["share_over_2"])),
)


def quality_targets(report: dict) -> tuple[bool, str]:
    angles, ratios = report["angles"], report["area_ratio"]
    checks = [
        angles["share_max_angle_over_90"] <= TARGET_SHARE_OVER_90,
        angles["max_angle_p99"] <= TARGET_P99_MAX_ANGLE,
        ratios["share_over_2"] <= TARGET_SHARE_AREA_RATIO,
    ]
    text = (f"targets (a = 0.6): > 90 deg <= {TARGET_SHARE_OVER_90:.0%} "
            f"[{verdict(checks[0])}], p99 <= {TARGET_P99_MAX_ANGLE:.0f} [{verdict(checks[1])}], "
            f"area ratio > 2 <= {TARGET_SHARE_AREA_RATIO:.0%} [{verdict(checks[2])}]")
    return all(checks), text


def print_comparison(name: str, frod: Run, tri: Run, tuning: Tuning, tolerance: float,
                     judge: bool = True) -> tuple[float, bool]:
    """The side-by-side block of one case; returns the throughput ratio and quality verdict."""
    nf, nt = frod.mesh.n_triangles, tri.mesh.n_triangles
    ratio = (nf / frod.seconds) / (nt / tri.seconds)
    bare_ratio = (nf / frod.seconds) / (nt / tri.stages["bare"])
    q_frod = mesher_core.quality(frod.mesh, tolerance)
    q_tri = mesher_core.quality(tri.mesh, tolerance)
    print(f"\n== {name} (a = {tolerance}) ==")
    # the baseline engine completes the switches to YY: no Steiner point on any curve
    print(f"Triangle options: {tuning.options}YY ({tuning.note})")
    print(f"{'':<22}{'FroD':>14}{'Triangle':>14}{'bare Triangle':>15}")
    print(f"{'triangles':<22}{nf:>14,}{nt:>14,}{nt:>15,}")
    print(f"{'seconds':<22}{frod.seconds:>14.4f}{tri.seconds:>14.4f}{tri.stages['bare']:>15.4f}")
    print(f"{'triangles / s':<22}{nf / frod.seconds:>14,.0f}{nt / tri.seconds:>14,.0f}"
          f"{nt / tri.stages['bare']:>15,.0f}")
    print(f"{'ratio FroD / Triangle':<22}{ratio:>14.3f}{'':>14}{bare_ratio:>15.3f}")
    for label, value in QUALITY_ROWS:
        print(f"{label:<22}{value(q_frod):>14}{value(q_tri):>14}")
    certificate = q_frod["certificate"]
    print(f"FroD certificate: gamma = {certificate['bounds']['gamma']:.2f} deg over "
          f"{certificate['cells']:,} cells away from boundaries, "
          f"{certificate['violations']['gamma']} above it")
    ok, text = quality_targets(q_frod)
    print(("FroD " + text) if judge else "(quality targets judged at a = 0.6 only)")
    return ratio, ok


def print_stages(run: Run) -> None:
    total = run.stages["background"] + run.stages["rows"] + run.stages["output"]
    parts = ", ".join(f"{name} {seconds:.3f} s ({seconds / total:.0%})"
                      for name, seconds in run.stages.items())
    print(f"FroD stages (fastest run): {parts}")


def load_average() -> str:
    try:
        return " / ".join(f"{value:.2f}" for value in os.getloadavg())
    except OSError:
        return "unknown"


def print_profile(geometry: mesher_core.Geometry, seed: int, lines: int = 18) -> None:
    reseed(seed)
    profiler = cProfile.Profile()
    profiler.enable()
    mesher_core.generate(geometry)
    profiler.disable()
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(lines)
    print("\ncProfile of one FroD run of the large case (Python level, by own time; the compiled"
          "\nFrontalRows.row is invisible to cProfile, so its time is frod_mesh's own time):")
    print("\n".join(line for line in text.getvalue().splitlines() if line.strip()))


# --------------------------------------------------------------------------------- main
def euler_section(repeat: int, seed: int) -> bool:
    print(f"1. Shared Euler geometries, best of {repeat} runs")
    all_ok = True
    for name in EULER_CASES:
        geometry = mesher_core.load_geometry(SHARED / "geometries" / f"{name}.json")
        frod = best_of(lambda: mesh_frod(geometry, seed), repeat)
        tuning = tune_triangle(geometry, frod.mesh.n_triangles,
                               float(frod.mesh.areas().sum()), seed)
        tri = best_of(lambda: mesh_triangle(geometry, tuning.options, seed), repeat)
        judged = abs(geometry.tolerance - 0.6) < 1e-12
        _, ok = print_comparison(name, frod, tri, tuning, geometry.tolerance, judged)
        all_ok &= ok or not judged
    return all_ok


def grow_large_case(target: int, seed: int) -> tuple[dict, mesher_core.Geometry, Run, int]:
    """The smallest family member (from the first guess up) with at least ``target`` triangles."""
    surface = max(int(LARGE_SURFACE_POINTS * math.sqrt(target / LARGE_TRIANGLES)), 40)
    while True:
        document = naca_in_circle(surface)
        geometry = mesher_core.load_geometry(document)
        run = mesh_frod(geometry, seed)
        made = run.mesh.n_triangles
        if made >= target:
            return document, geometry, run, surface
        surface = int(surface * math.sqrt(target / made) * 1.02) + 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: no 1e6 case, smaller sizes, targets not judged")
    parser.add_argument("--repeat", type=int, default=3, help="runs per case; the best counts")
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--profile", action="store_true",
                        help="also cProfile one FroD run of the large case")
    parser.add_argument("--memory-probe", nargs=3, metavar=("ENGINE", "GEOMETRY", "OPTIONS"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_probe:
        memory_probe(*args.memory_probe)
        return 0

    import triangle  # noqa: F401  (fail early when the baseline is missing)

    started = time.perf_counter()
    large_target = QUICK_LARGE_TRIANGLES if args.quick else LARGE_TRIANGLES
    sizes = QUICK_SIZES if args.quick else SIZES
    print(f"FroD isotropic benchmark{' (--quick: targets not judged)' if args.quick else ''}; "
          f"seed {args.seed}, {os.cpu_count()} CPUs, Python {sys.version.split()[0]}, "
          f"load average {load_average()} (1/5/15 min; the machine is shared)")
    quality_ok = euler_section(args.repeat, args.seed)

    # 2. The large case.
    document, geometry, first, surface = grow_large_case(large_target, args.seed)
    print(f"\n2. Large case: NACA0012 in a circle of radius {FARFIELD_RADIUS:g}, "
          f"{boundary_sizes(document)} boundary nodes, best of {args.repeat} runs")
    frod = best_of(lambda: mesh_frod(geometry, args.seed), args.repeat, first)
    tuning = tune_triangle(geometry, frod.mesh.n_triangles, float(frod.mesh.areas().sum()),
                           args.seed)
    tri = best_of(lambda: mesh_triangle(geometry, tuning.options, args.seed), args.repeat)
    ratio, large_quality_ok = print_comparison("large case", frod, tri, tuning,
                                               geometry.tolerance)
    print_stages(frod)

    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "large.json")
        with open(path, "w") as stream:
            json.dump(document, stream)
        imports_only = run_probe("none")["peak_mb"]
        probes = {"FroD": run_probe("frod", path), "Triangle": run_probe("triangle", path,
                                                                         tuning.options)}
    print(f"Peak RSS in fresh subprocesses (imports alone: {imports_only:.1f} MB):")
    per_million = {}
    for engine, probe in probes.items():
        extra = probe["peak_mb"] - imports_only
        per_million[engine] = extra / (probe["triangles"] / 1e6)
        print(f"  {engine:<9} peak {probe['peak_mb']:8.1f} MB, over imports {extra:8.1f} MB, "
              f"{per_million[engine]:7.1f} MB per million triangles "
              f"({probe['triangles']:,} triangles)")

    # 3. Time against size: the same family, scaled; the large case is the last point.
    print(f"\n3. Time against size (same family, best of {args.repeat} runs)")
    print(f"{'surface nodes':>14}{'triangles':>12}{'seconds':>10}{'triangles/s':>14}"
          f"{'background':>12}{'rows':>9}{'closing':>9}{'output':>8}")
    points = []
    for size in sizes:
        member = naca_in_circle(max(int(surface * math.sqrt(size / frod.mesh.n_triangles)), 40))
        member_geometry = mesher_core.load_geometry(member)
        run = best_of(lambda: mesh_frod(member_geometry, args.seed), args.repeat)
        points.append((len(member["curves"][1]["points"]), run))
    points.append((surface, frod))
    for nodes, run in points:
        n = run.mesh.n_triangles
        stage = run.stages
        print(f"{nodes:>14,}{n:>12,}{run.seconds:>10.4f}{n / run.seconds:>14,.0f}"
              f"{stage['background']:>12.4f}{stage['rows']:>9.4f}{stage['of which closing']:>9.4f}"
              f"{stage['output']:>8.4f}")
    counts = np.log([run.mesh.n_triangles for _, run in points])
    seconds = np.log([run.seconds for _, run in points])
    slope = float(np.polyfit(counts, seconds, 1)[0])
    print(f"log-log slope (least squares over {len(points)} sizes): {slope:.3f}")
    for label, key in (("rows stage", "rows"), ("frontal rows before the fronts met", None)):
        part = [run.stages["rows"] - (run.stages["of which closing"] if key is None else 0.0)
                for _, run in points]
        if min(part) > 0:
            print(f"  slope of the {label} alone: "
                  f"{float(np.polyfit(counts, np.log(part), 1)[0]):.3f}")

    print("\nTargets" + (" (quick run: sizes below the targets' 1e6, verdicts indicative)"
                         if args.quick else ""))
    print(f"  throughput ratio FroD / Triangle q30, large case >= {TARGET_RATIO}: "
          f"{ratio:.3f} -> {verdict(ratio >= TARGET_RATIO)}")
    print(f"  time vs size slope <= {TARGET_SLOPE}: {slope:.3f} -> {verdict(slope <= TARGET_SLOPE)}")
    print(f"  FroD peak memory <= {TARGET_MB_PER_MILLION:.0f} MB per million triangles: "
          f"{per_million['FroD']:.1f} -> {verdict(per_million['FroD'] <= TARGET_MB_PER_MILLION)}")
    print(f"  quality at a = 0.6 (> 90 deg <= 5 %, p99 <= 100, area ratio > 2 <= 2 %): "
          f"Euler geometries {verdict(quality_ok)}, large case {verdict(large_quality_ok)}")
    print(f"\ntotal benchmark time {time.perf_counter() - started:.1f} s, "
          f"load average now {load_average()}")

    if args.profile:
        print_profile(geometry, args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
