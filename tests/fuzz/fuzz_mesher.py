"""Atheris target: the whole FroD mesher (initial CDT, background, wedges, frontal rows) through
``mesher_core``'s public API, on geometries decoded from fuzzer bytes.

Run (``make fuzz-atheris`` does)::

    .venv/bin/python tests/fuzz/fuzz_mesher.py -max_total_time=60 -timeout=20 \\
        -rss_limit_mb=2048 WORK_CORPUS tests/fuzz/corpus/mesher

The property: a document the loader accepts meshes into a conforming mesh (the checks of
``tests/test_fuzz_mesher.py``) or raises ``MeshLimitExceeded`` past a budget of 20 000
triangles; any other exception (``TriangulationError`` included: it means the kernel failed on
valid input), a crash, a hang or runaway memory is a finding. Before re-raising, the decoded
document is written to ``tests/fuzz/regressions/mesher-<sha1>.json`` so that the test suite
replays it as a plain geometry. ``make fuzz-atheris`` runs it on the clang build of the Cython
kernels (edge counters, AddressSanitizer, UBSan; see ``fuzz_loader.py``), so the CDT kernel's,
the spacing walk's and the frontal rows' branches guide the fuzzer as well.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import atheris

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
from inputs import mesher_document  # noqa: E402

with atheris.instrument_imports(include=["mesher_core"]):
    import mesher_core  # noqa: E402

import numpy as np  # noqa: E402
from test_fuzz_mesher import Outcome, assert_conforming  # noqa: E402

BUDGET = 20_000
REGRESSIONS = HERE / "regressions"


def _keep(document: dict) -> Path:
    text = json.dumps(document, indent=1)
    path = REGRESSIONS / f"mesher-{hashlib.sha1(text.encode()).hexdigest()[:12]}.json"
    REGRESSIONS.mkdir(exist_ok=True)
    path.write_text(text + "\n")
    return path


def check_one_input(data: bytes) -> None:
    document = mesher_document(data)
    try:
        geometry = mesher_core.load_geometry(document)
    except mesher_core.GeometryError:
        return
    try:
        mesh = mesher_core.generate(geometry, max_triangles=BUDGET)
        outcome = Outcome("mesh", 0.0, points=np.asarray(mesh.points),
                          triangles=np.asarray(mesh.triangles),
                          boundary_edges={k: np.asarray(v) for k, v in mesh.boundary_edges.items()})
        assert_conforming(outcome, geometry)
    except mesher_core.MeshLimitExceeded:
        return
    except BaseException:
        print(f"kept as {_keep(document)}", file=sys.stderr)
        raise


def main() -> None:
    atheris.Setup(sys.argv, check_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
