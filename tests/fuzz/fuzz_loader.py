"""Atheris target: ``mesher_core.load_geometry`` on fuzzer-made input.

Run (``make fuzz-atheris`` does)::

    .venv/bin/python tests/fuzz/fuzz_loader.py -max_total_time=60 WORK_CORPUS tests/fuzz/corpus/loader

The property: loading returns a :class:`~mesher_core.Geometry` or raises
:class:`~mesher_core.GeometryError`; any other exception, a crash of the compiled crossing sweep, a
hang (libFuzzer's ``-timeout``) or runaway memory (``-rss_limit_mb``) is a finding, and libFuzzer
writes its input as an artifact. Keep it under ``tests/fuzz/regressions/loader-*`` and the test
suite replays it. A loaded geometry must also survive ``to_dict`` and reload to the same loops.
Python code of ``mesher_core`` is coverage-instrumented by atheris; ``make fuzz-atheris`` also
runs a clang build of the Cython kernels with libFuzzer's edge counters, AddressSanitizer and
UBSan (``-fsanitize=address,undefined,fuzzer-no-link``, imported through ``PYTHONPATH`` with
atheris's ``asan_with_fuzzer.so`` preloaded), so the crossing sweep's branches guide the fuzzer
and a memory error or undefined behaviour in it is a finding too.
"""

from __future__ import annotations

import sys
from fractions import Fraction
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
from inputs import loader_source  # noqa: E402

with atheris.instrument_imports(include=["mesher_core"]):
    import mesher_core  # noqa: E402


def check_one_input(data: bytes) -> None:
    source = loader_source(data)
    try:
        geometry = mesher_core.load_geometry(source)
    except mesher_core.GeometryError as error:
        if not str(error):
            raise AssertionError("GeometryError without a message") from error
        return
    _check_area(geometry)
    again = mesher_core.load_geometry(geometry.to_dict())
    if [loop.depth for loop in again.loops()] != [loop.depth for loop in geometry.loops()]:
        raise AssertionError("to_dict does not reload to the same loops")


def _check_area(geometry: mesher_core.Geometry) -> None:
    """``fluid_area()`` is the double nearest the exact area (fractions) and positive."""
    points = geometry.boundary_graph().points
    exact = Fraction(0)
    for loop in geometry.loops():
        ring = [tuple(Fraction(float(v)) for v in points[i]) for i in loop.nodes]
        twice = sum((a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:] + ring[:1])),
                    Fraction(0))
        exact += abs(twice) / 2 if loop.depth % 2 == 0 else -abs(twice) / 2
    area = geometry.fluid_area()
    if not exact > 0 or area != float(exact):
        raise AssertionError(f"fluid area {area!r}, exactly {float(exact)!r}")


def main() -> None:
    atheris.Setup(sys.argv, check_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
