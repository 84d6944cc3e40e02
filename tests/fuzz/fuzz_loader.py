"""Atheris target: ``mesher_core.load_geometry`` on fuzzer-made input.

Run (``make fuzz-atheris`` does)::

    .venv/bin/python tests/fuzz/fuzz_loader.py -max_total_time=60 WORK_CORPUS tests/fuzz/corpus/loader

The property: loading returns a :class:`~mesher_core.Geometry` or raises
:class:`~mesher_core.GeometryError`; any other exception, a crash of the compiled crossing sweep, a
hang (libFuzzer's ``-timeout``) or runaway memory (``-rss_limit_mb``) is a finding, and libFuzzer
writes its input as an artifact. Keep it under ``tests/fuzz/regressions/loader-*`` and the test
suite replays it. A loaded geometry must also survive ``to_dict`` and reload to the same loops.
Python code of ``mesher_core`` is coverage-instrumented; the Cython kernels run uninstrumented
(that would need a clang build with ``-fsanitize=fuzzer-no-link``).
"""

from __future__ import annotations

import sys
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
    area = geometry.fluid_area()
    # Known: the shoelace sum loses the area when coordinates span more than ~1e15 (pinned by
    # test_fluid_area_of_a_loop_with_a_far_vertex); only smaller ranges are held to it.
    spread = max(abs(float(v)) for c in geometry.curves for v in c.points.ravel())
    if not area > 0 and spread < 1e12:
        raise AssertionError(f"a loaded geometry with fluid area {area!r}")
    again = mesher_core.load_geometry(geometry.to_dict())
    if [loop.depth for loop in again.loops()] != [loop.depth for loop in geometry.loops()]:
        raise AssertionError("to_dict does not reload to the same loops")


def main() -> None:
    atheris.Setup(sys.argv, check_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
