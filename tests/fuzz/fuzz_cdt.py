"""Atheris target: the constrained Delaunay kernel (``mesher_core.kernel._cdt_cy``) directly.

Run (``make fuzz-atheris`` does, on the clang build with edge counters, ASan and UBSan)::

    .venv/bin/python tests/fuzz/fuzz_cdt.py -max_total_time=60 WORK_CORPUS tests/fuzz/corpus/cdt

Each input is a program of points on a coarse grid and operations (segments, classification,
insertions, removals, moves, protected triangles) decoded by :mod:`cdt_program`, which also
checks the result exactly. Any exception but an accepted ``TriangulationError``, a failed
check, a crash, a sanitizer report, a hang or runaway memory is a finding; libFuzzer writes
the input as an artifact: keep it under ``tests/fuzz/regressions/cdt-*`` and the test suite
replays it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))

with atheris.instrument_imports(include=["mesher_core", "cdt_program"]):
    from cdt_program import run_cdt_program  # noqa: E402


def main() -> None:
    atheris.Setup(sys.argv, run_cdt_program)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
