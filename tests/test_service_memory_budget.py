"""A job that needs more memory than its budget fails cleanly with a reason, in its own process."""

from __future__ import annotations

import multiprocessing
import resource

import numpy as np

from service.queue._process import JobProcess
from service.queue._runner import limit_memory, mesher_problem
from service_conftest_helpers import supervise_job_process


def _disc(radius: float, n: int) -> dict:
    angle = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    points = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    return {"format": "frod.geometry/1",
            "curves": [{"name": "wall", "kind": "wall", "points": points.tolist()}]}


def _probe(megabytes, queue):
    limit_memory(megabytes)
    queue.put(resource.getrlimit(resource.RLIMIT_AS)[0])
    try:
        bytearray(4 * megabytes * 1024 * 1024)
        queue.put("allocated")
    except MemoryError:
        queue.put("MemoryError")


def test_limit_memory_caps_the_address_space_of_the_process():
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_probe, args=(2048, queue))
    child.start()
    child.join(60)
    assert child.exitcode == 0
    assert queue.get(timeout=5) == 2048 * 1024 * 1024
    assert queue.get(timeout=5) == "MemoryError"


def test_memory_error_is_a_clear_problem():
    problem = mesher_problem(MemoryError())
    assert problem["status"] == 422 and problem["type"].endswith("memory-limit-exceeded")
    assert "FROD_JOB_MEMORY_MB" in problem["detail"]


def test_a_job_over_its_memory_budget_fails_with_the_reason(tmp_path):
    import json

    job_dir = tmp_path / "job"
    job_dir.mkdir()
    # About 5.9e6 triangles: the mesher needs about 1.2 GB for them, far more than 600 MiB of
    # address space holds (a job process starts at ~180 MiB). A fresh process (spawn), as the
    # service's job processes are: a fork of this test process would inherit its address
    # space, already large after the other tests.
    (job_dir / "geometry.json").write_text(json.dumps(_disc(1.0, 5000)))
    process = JobProcess(multiprocessing.get_context("spawn"), job_dir, engine="frod",
                         max_triangles=None, test_hook=None, timeout_s=120, memory_mb=600)
    outcome = supervise_job_process(process, timeout=120)
    assert outcome.status == "failed", outcome
    assert outcome.error["type"].endswith("memory-limit-exceeded"), outcome
