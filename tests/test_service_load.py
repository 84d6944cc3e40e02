"""A short run of ``bench/load.py``: 200 jobs in all (100 per backend) from 25 concurrent
clients on loopback, with a per-key limit that turns some submissions away with 429 on purpose.

Nothing may be lost: every accepted job ends, succeeds and downloads, the server holds no job
that no client knows of, and no answer other than the deliberate 429s is an error. Run the full
load (2 000 jobs, 50 clients) with ``.venv/bin/python bench/load.py``.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys

import pytest

from service_conftest_helpers import ROOT, mesher_missing, shared_geometries

pytestmark = pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing()))

JOBS_PER_BACKEND = 100
CLIENTS = 25
KEYS = [f"load-test-key-{i}" for i in range(3)]
PER_KEY_LIMIT = 4  # 3 keys x 4 < 25 clients: some submissions must wait their turn


def _load_bench():
    spec = importlib.util.spec_from_file_location("frod_bench_load", ROOT / "bench" / "load.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while building
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("backend", ["embedded", "rq"])
def test_a_load_of_jobs_loses_none(backend, tmp_path):
    if backend == "rq":
        pytest.importorskip("rq")
        if shutil.which("redis-server") is None:
            pytest.skip("redis-server is not installed")
    bench = _load_bench()
    body = json.dumps(shared_geometries()["square-hole"]).encode()
    stack = bench.ServiceStack(tmp_path / backend, backend, keys=KEYS,
                               per_key_limit=PER_KEY_LIMIT, slots=2).start()
    try:
        report = bench.run_load(stack.url, backend=backend, jobs=JOBS_PER_BACKEND,
                                clients=CLIENTS, keys=KEYS, body=body, time_limit_s=120,
                                grace_s=30)
    finally:
        stack.stop()
    print(report.line())
    assert report.lost == [], report.line()
    assert report.not_started == 0, report.line()
    assert report.error_count == 0, report.line()
    assert len(report.accepted) == JOBS_PER_BACKEND and report.unknown_to_clients == 0
    assert report.succeeded == JOBS_PER_BACKEND
    assert len(report.latencies) == JOBS_PER_BACKEND, "every mesh was downloaded"
    assert report.deliberate_429 > 0, "the per-key limit was never reached"
