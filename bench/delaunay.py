"""Benchmark of the Delaunay kernel against Triangle (not a test).

Measures, in one run and on the same machine state:

* throughput (points per second, best of ``--repeat`` runs) of the Delaunay triangulation of
  uniform random points with :class:`mesher_core.kernel._cdt_cy.Triangulation` and with
  Triangle's default divide-and-conquer (``triangle.triangulate({'vertices': P}, '')``: no
  switches means no PSLG, no quality or area constraint, no Steiner points, just the Delaunay
  triangulation of the vertices; the wrapper adds only ``Q`` quiet and ``z`` zero-based);
* the ``frontal`` order, points inserted by increasing distance from the origin without the
  Hilbert sort, as the mesher inserts nodes row by row, and the ``rows`` order, the same points
  ring by ring and by angle within a ring, so that consecutive points are neighbours;
* peak memory (resident set high-water mark) of fresh subprocesses that only build the
  triangulation of 1e6 points, against a subprocess that only imports numpy; C ``malloc`` is
  invisible to tracemalloc, the resident set size is not.

Usage: ``python bench/delaunay.py [--repeat 3] [--seed 12345] [--sizes 100000 1000000]``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))      # run from a checkout without installing

TARGET_RATIO = 0.5          # our throughput / Triangle's
TARGET_PEAK_MB = 300.0      # peak RSS for 1e6 points
MEMORY_POINTS = 1_000_000


def uniform_points(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 2))


def frontal_points(n: int, seed: int) -> np.ndarray:
    """Uniform points around the origin sorted by increasing distance from it."""
    pts = uniform_points(n, seed) - 0.5
    return pts[np.argsort(np.hypot(pts[:, 0], pts[:, 1]), kind="stable")]


def row_points(n: int, seed: int) -> np.ndarray:
    """The same points in rings one mean spacing wide, each ring swept by angle.

    Closer to how the mesher really inserts: consecutive nodes of a row are neighbours.
    """
    pts = uniform_points(n, seed) - 0.5
    ring = np.floor(np.hypot(pts[:, 0], pts[:, 1]) * np.sqrt(n)).astype(np.int64)
    return pts[np.lexsort((np.arctan2(pts[:, 1], pts[:, 0]), ring))]


def build_ours(points: np.ndarray, spatial_sort: bool = True) -> int:
    from mesher_core.kernel._cdt_cy import Triangulation

    tr = Triangulation()
    tr.insert_points(points, spatial_sort=spatial_sort)
    return len(tr.triangle_ids())


def build_triangle(points: np.ndarray) -> int:
    import triangle

    return len(triangle.triangulate({"vertices": points}, "")["triangles"])


def best_times(builds: list[Callable[[], int]], repeat: int) -> list[tuple[float, int]]:
    """Fastest wall time of each build over ``repeat`` rounds, and its triangle count.

    The builds alternate within a round, so that load from other processes on a shared machine
    hits all of them alike.
    """
    best = [float("inf")] * len(builds)
    counts = [-1] * len(builds)
    for _ in range(repeat):
        for k, build in enumerate(builds):
            start = time.perf_counter()
            counts[k] = build()
            best[k] = min(best[k], time.perf_counter() - start)
    return list(zip(best, counts))


def peak_rss_mb() -> tuple[float, float]:
    """(VmHWM, ru_maxrss) of this process in MB.

    On Linux ``ru_maxrss`` survives ``execve``: a subprocess starts with the high-water mark of
    the parent it was forked from, so after a few large builds in the parent every probe would
    read the parent's peak. ``VmHWM`` in /proc/self/status belongs to the new process image only;
    it is the figure reported, with ``ru_maxrss`` beside it for comparison.
    """
    max_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # KiB on Linux
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0, max_rss
    except OSError:
        pass
    return max_rss, max_rss


def memory_probe(what: str, n: int, seed: int) -> None:
    """Body of the subprocess: report peak RSS before and after building, as JSON."""
    report = {"baseline_mb": peak_rss_mb()[0]}
    if what != "numpy":
        points = uniform_points(n, seed)
        # import the kernel before measuring the pre-build baseline
        importlib.import_module("mesher_core.kernel._cdt_cy" if what == "ours" else "triangle")
        report["before_mb"] = peak_rss_mb()[0]
        count = build_ours(points) if what == "ours" else build_triangle(points)
        report["peak_mb"], report["ru_maxrss_mb"] = peak_rss_mb()
        report["triangles"] = count
    print(json.dumps(report))


def run_probe(what: str, n: int, seed: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    out = subprocess.run([sys.executable, __file__, "--memory-probe", what, str(n), str(seed)],
                         check=True, capture_output=True, text=True, env=env)
    return json.loads(out.stdout)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per case; the best counts")
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--frontal-size", type=int, default=100_000)
    parser.add_argument("--memory-probe", nargs=3, metavar=("WHAT", "N", "SEED"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_probe:
        what, n, seed = args.memory_probe
        memory_probe(what, int(n), int(seed))
        return 0

    importlib.import_module("triangle")     # fail early when the baseline is missing
    # Warm up: importing mesher_core and first allocations must not count in the first run.
    warm = uniform_points(1000, args.seed)
    build_ours(warm)
    build_triangle(warm)

    # Probes first, while this process is small (see peak_rss_mb for why it matters).
    baseline = run_probe("numpy", 0, args.seed)["baseline_mb"]
    probes = {what: run_probe(what, MEMORY_POINTS, args.seed) for what in ("ours", "triangle")}

    rows = []
    cases = [(f"uniform {n:.0e}", uniform_points(n, args.seed), True) for n in args.sizes]
    cases.append((f"frontal {args.frontal_size:.0e}",
                  frontal_points(args.frontal_size, args.seed), False))
    cases.append((f"rows {args.frontal_size:.0e}",
                  row_points(args.frontal_size, args.seed), False))
    for name, pts, spatial_sort in cases:
        (ours, n_ours), (theirs, n_theirs) = best_times(
            [lambda: build_ours(pts, spatial_sort), lambda: build_triangle(pts)], args.repeat)
        rows.append((name, len(pts), ours, theirs, n_ours, n_theirs))

    print(f"Delaunay of uniform random points (seed {args.seed}), best of {args.repeat} runs")
    header = (f"{'case':<15}{'ours s':>9}{'ours pts/s':>13}{'Triangle s':>12}"
              f"{'Triangle pts/s':>16}{'ratio':>8}  triangles ours / Triangle")
    print(header)
    print("-" * len(header))
    ratios = []
    for name, n, ours, theirs, n_ours, n_theirs in rows:
        ratio = (n / ours) / (n / theirs)
        if name.startswith("uniform"):
            ratios.append(ratio)
        print(f"{name:<15}{ours:>9.3f}{n / ours:>13,.0f}{theirs:>12.3f}{n / theirs:>16,.0f}"
              f"{ratio:>8.2f}  {n_ours} / {n_theirs}")
    print("frontal: ours without Hilbert sort, by increasing distance from the origin; rows: the"
          " same\npoints ring by ring, each ring by angle (consecutive points adjacent, like the"
          " mesher's rows);\nTriangle sorts its input itself in every case")

    print()
    print(f"Peak RSS (VmHWM) building {MEMORY_POINTS:.0e} points, each in a fresh subprocess "
          f"(interpreter + numpy alone: {baseline:.1f} MB)")
    print(f"{'kernel':<10}{'peak MB':>9}{'over numpy MB':>15}{'over pre-build MB':>19}"
          f"{'ru_maxrss MB':>14}")
    for what, probe in probes.items():
        print(f"{what:<10}{probe['peak_mb']:>9.1f}{probe['peak_mb'] - baseline:>15.1f}"
              f"{probe['peak_mb'] - probe['before_mb']:>19.1f}{probe['ru_maxrss_mb']:>14.1f}")
    print("(pre-build: after importing the kernel and generating the 16 MB of input points)")

    print()
    worst = min(ratios) if ratios else float("nan")
    print(f"target ratio >= {TARGET_RATIO}: worst uniform ratio {worst:.2f} "
          f"-> {'met' if worst >= TARGET_RATIO else 'NOT met'}")
    peak = probes["ours"]["peak_mb"]
    print(f"target peak <= {TARGET_PEAK_MB:.0f} MB for 1e6 points: {peak:.1f} MB "
          f"-> {'met' if peak <= TARGET_PEAK_MB else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
