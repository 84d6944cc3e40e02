"""Spare job processes: started ahead of their job, warmed up while nothing is queued, and a
job handed to a warming spare still runs as a job of its own, at once."""

from __future__ import annotations

import json
import multiprocessing
import time

import numpy as np
import pytest

import mesher_core
from service.queue._embedded import EmbeddedJobQueue
from service.queue._process import JobProcess
from service.queue._results import unpack_mesh
from service.queue._store import JobStore
from service.settings import Settings
from service.queue._runner import warm_up_idle
from service_conftest_helpers import supervise_job_process

SQUARE = {"format": "frod.geometry/1",
          "curves": [{"name": "outer", "kind": "boundary", "closed": True,
                      "points": [[0, 0], [0.5, 0], [1, 0], [1, 1], [0, 1]]}]}


@pytest.mark.parametrize("pause_s", [0.0, 0.01, 1.5], ids=["at-once", "mid-warm-up", "after"])
def test_a_job_given_to_a_warming_spare_runs_and_succeeds(tmp_path, pause_s):
    spare = JobProcess.spare(multiprocessing.get_context("fork"))
    spare.warm()
    spare.warm()  # a second request is not sent again
    time.sleep(pause_s)
    job_dir = tmp_path / "job"
    job_dir.mkdir()
    spare.assign(job_dir, engine="frod", max_triangles=None, test_hook=None, timeout_s=60,
                 ready_formats=("msh41",), geometry=json.dumps(SQUARE).encode())
    outcome = supervise_job_process(spare)
    assert outcome.status == "succeeded", outcome
    assert outcome.summary["triangles"] > 0 and outcome.summary["tolerance"] == 0.6
    assert (job_dir / "mesh.npz").stat().st_size == outcome.files["mesh"]["bytes"]
    assert (job_dir / "formats" / "mesh.msh41").read_bytes().startswith(b"$MeshFormat")


def test_a_spare_given_the_validated_geometry_meshes_it_without_the_document(tmp_path):
    # The server validated the document at submission; the job gets that Geometry and neither
    # reads nor checks the document again. No geometry.json and no JSON: it must use it.
    geometry = mesher_core.load_geometry(SQUARE)
    spare = JobProcess.spare(multiprocessing.get_context("fork"))
    job_dir = tmp_path / "job"
    spare.assign(job_dir, engine="frod", max_triangles=None, test_hook=None, timeout_s=60,
                 ready_formats=("msh41",), geometry=None, validated=geometry)
    outcome = supervise_job_process(spare)
    assert outcome.status == "succeeded", outcome
    assert not (job_dir / "geometry.json").exists()
    expected = mesher_core.generate(geometry)
    assert outcome.summary["triangles"] == expected.n_triangles
    assert (job_dir / "formats" / "mesh.msh41").read_bytes().startswith(b"$MeshFormat")


def test_the_embedded_queue_hands_the_validated_geometry_to_the_job_that_starts_it(tmp_path):
    settings = Settings(data_dir=tmp_path / "data")
    queue = EmbeddedJobQueue(settings)
    queue.store = JobStore(tmp_path / "jobs.sqlite3")  # a store without a supervisor
    geometry = mesher_core.load_geometry(SQUARE)
    job = queue.submit(SQUARE, "frod", principal="anonymous", validated=geometry).job
    unchecked = queue.submit(SQUARE, "frod", principal="anonymous").job
    assert queue._validated.pop(job.id) is geometry
    assert queue._validated.pop(job.id) is None  # handed over once
    assert queue._validated.pop(unchecked.id) is None  # the job validates it itself
    queue.store.close()


def test_warm_up_stops_between_rows_once_a_job_arrives():
    looks = []

    def job_arrived() -> bool:
        looks.append(time.perf_counter())
        return len(looks) > 2

    assert warm_up_idle(job_arrived) is False
    assert len(looks) == 3
    # Cut short after the third look: a whole warm-up looks many more times (once a row).
    whole = []

    def no_job_yet() -> bool:
        whole.append(time.perf_counter())
        return False

    assert warm_up_idle(no_job_yet) is True
    assert len(whole) > 10


def test_the_fork_server_preload_leaves_a_job_nothing_to_import(tmp_path):
    """A job forked from a process that imported ``service.queue._preload`` imports no module
    while it meshes, packs and writes every download format: each import (NumPy's masked
    arrays behind ``numpy.unique`` cost 16 ms) would be paid again by every job."""
    import subprocess
    import sys

    script = """
import io, json, sys
import service.queue._preload
import mesher_core
from service.queue._results import pack_mesh
from service.queue._runner import run_mesh_job
document = {"format": "frod.geometry/1", "curves": [
    {"name": "box", "kind": "farfield", "points": [[-3, -3], [3, -3], [3, 3], [-3, 3]]},
    {"name": "body", "kind": "wall", "points": [[0, 0], [1, 0.1], [0, 0.2]]}]}
before = set(sys.modules)
mesh, _ = run_mesh_job(document, "frod", None, None)
pack_mesh(mesh)
for fmt in mesher_core.FORMATS:
    mesher_core.write_mesh(mesh, io.BytesIO(), fmt)
import gc
print(json.dumps({"triangles": mesh.n_triangles, "new": sorted(set(sys.modules) - before),
                  "frozen": gc.get_freeze_count()}))
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["triangles"] > 20
    assert report["new"] == []
    # The mesher's and NumPy's objects are frozen: a job's collections leave their pages shared.
    assert report["frozen"] > 10_000


def _outcome_when_done(process: JobProcess, timeout: float = 60.0):
    """Relay the process until its job has an outcome, leaving a reusable process running."""
    deadline = time.monotonic() + timeout
    while not process.done and time.monotonic() < deadline:
        process.poll()
        process.enforce(cancel_requested=False)
        time.sleep(0.01)
    return process.outcome(wait=False)


def test_a_reused_job_process_ignores_a_late_cancellation_of_its_previous_job(tmp_path):
    from service_conftest_helpers import TEST_HOOK, square_geometry

    spare = JobProcess.spare(multiprocessing.get_context("fork"), max_jobs=3)
    first_dir, second_dir, third_dir = (tmp_path / name for name in ("one", "two", "three"))
    options = dict(engine="frod", max_triangles=None, test_hook=TEST_HOOK, timeout_s=60)
    spare.assign(first_dir, geometry=json.dumps(SQUARE).encode(), **options)
    assert _outcome_when_done(spare).status == "succeeded"
    assert spare.reusable and spare.process.is_alive()
    spare.recycle()
    # The request to cancel the first job arrives once it has ended; the second job, which
    # polls for cancellation all along, must not take it for its own.
    spare._control.send(("cancel", str(first_dir)))
    spare.assign(second_dir, geometry=json.dumps(square_geometry("two", "slow_4")).encode(),
                 **options)
    assert _outcome_when_done(spare).status == "succeeded"
    spare.recycle()
    # Its own cancellation does stop it, and a process whose job did not succeed leaves.
    spare.assign(third_dir, geometry=json.dumps(square_geometry("three", "slow_30")).encode(),
                 **options)
    while spare.latest_progress.get("stage") != "scripted":
        spare.poll()
        time.sleep(0.01)
    deadline = time.monotonic() + 20
    while not spare.done and time.monotonic() < deadline:
        spare.poll()
        spare.enforce(cancel_requested=True)
        time.sleep(0.01)
    outcome = spare.outcome()
    assert outcome.status == "canceled" and not spare.reusable
    assert not spare.process.is_alive()


def test_a_job_process_leaves_after_its_last_allowed_job(tmp_path):
    spare = JobProcess.spare(multiprocessing.get_context("fork"), max_jobs=2)
    meshes = []
    for k in range(2):
        assert spare.may_return
        spare.assign(tmp_path / f"job{k}", engine="frod", max_triangles=None, test_hook=None,
                     timeout_s=60, geometry=json.dumps(SQUARE).encode())
        outcome = _outcome_when_done(spare)
        assert outcome.status == "succeeded"
        meshes.append(unpack_mesh((tmp_path / f"job{k}" / "mesh.npz").read_bytes()))
        assert spare.reusable == (k == 0)
        if spare.reusable:
            spare.recycle()
    # what the first job left in the process changes nothing in the second one's mesh
    np.testing.assert_array_equal(meshes[0].points, meshes[1].points)
    np.testing.assert_array_equal(meshes[0].triangles, meshes[1].triangles)
    assert not spare.may_return
    spare.process.join(timeout=10)
    assert spare.process.exitcode == 0
    spare.close()


def test_a_retired_job_process_exits_by_itself(tmp_path):
    spare = JobProcess.spare(multiprocessing.get_context("fork"), max_jobs=5)
    spare.assign(tmp_path / "job", engine="frod", max_triangles=None, test_hook=None,
                 timeout_s=60, geometry=json.dumps(SQUARE).encode())
    assert _outcome_when_done(spare).status == "succeeded" and spare.reusable
    spare.retire()
    spare.process.join(timeout=10)
    assert spare.process.exitcode == 0


def test_a_finished_jobs_own_msh41_is_served_unhashed_until_it_changes(tmp_path, monkeypatch):
    """The job process hands its MSH 4.1 file's digest and stat signature to the server: the
    first download is not hashed again, and the signature is not stored with the job; a change
    in place, of the same size, before that first download is still noticed and never served."""
    from service.queue import _base

    queue = EmbeddedJobQueue(Settings(data_dir=tmp_path / "data", max_concurrent_jobs=1))
    queue.start()
    try:
        job = queue.submit(SQUARE, "frod", principal="anonymous").job
        deadline = time.monotonic() + 60
        while job.status not in _base.TERMINAL_STATUSES and time.monotonic() < deadline:
            time.sleep(0.02)
            job = queue.get(job.id, "anonymous")
        assert job.status == "succeeded"
        assert "signature" not in job.result["files"]["format:msh41"]
        hashed = []
        real_sha256_of = _base._sha256_of
        monkeypatch.setattr(_base, "_sha256_of",
                            lambda path: hashed.append(path) or real_sha256_of(path))
        served = queue.mesh_file(job, "msh41")
        good = served.read_bytes()
        assert hashed == [] and good.startswith(b"$MeshFormat")
        assert queue.mesh_file(job, "msh41") == served and hashed == []
        time.sleep(0.05)  # past the file system's timestamp granularity
        served.write_bytes(good.replace(b"$Nodes", b"$N0des", 1))
        again = queue.mesh_file(job, "msh41")
        assert hashed, "a file changed in place must be hashed again"
        assert again.read_bytes() == good
    finally:
        queue.stop()
