"""Unit tests of the embedded backend's SQLite job store and of the canonical result form."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from mesher_core import Mesh

from service.queue._base import (DURATION_BUCKETS, document_json, fingerprint_request,
                                 write_atomically)
from service.queue._results import pack_mesh, unpack_mesh
from service.queue._store import JobStore


@pytest.fixture()
def store(tmp_path):
    return JobStore(tmp_path / "jobs.sqlite3")


def _add(store: JobStore, job_id: str, *, principal: str = "p", key: str | None = None,
         fingerprint: str = "f"):
    return store.insert(job_id=job_id, principal=principal, engine="frod",
                        fingerprint=fingerprint, idempotency_key=key)


def test_claims_are_oldest_first_and_bounded_across_supervisors(store):
    for index in range(5):
        _add(store, f"job{index}")
    first = store.claim("owner-a", capacity=2, global_limit=3, lease_s=5)
    assert [c[0] for c in first] == ["job0", "job1"]
    # Another supervisor (another server process) may only take what is left of the limit.
    second = store.claim("owner-b", capacity=5, global_limit=3, lease_s=5)
    assert [c[0] for c in second] == ["job2"]
    assert store.claim("owner-b", capacity=5, global_limit=3, lease_s=5) == []
    assert store.get("job0").status == "running" and store.get("job0").attempts == 1


def test_concurrent_claims_never_run_a_job_twice(tmp_path):
    path = tmp_path / "jobs.sqlite3"
    setup = JobStore(path)
    for index in range(40):
        _add(setup, f"job{index:02d}")
    claimed: list[str] = []
    lock = threading.Lock()

    def supervisor(owner: str) -> None:
        mine = JobStore(path)
        while True:
            got = mine.claim(owner, capacity=1, global_limit=100, lease_s=5)
            if not got:
                return
            with lock:
                claimed.extend(c[0] for c in got)

    threads = [threading.Thread(target=supervisor, args=(f"o{i}",)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(claimed) == [f"job{i:02d}" for i in range(40)]


def test_only_the_running_attempt_may_finish_a_job(store):
    _add(store, "job")
    (_, _, attempt), = store.claim("owner", capacity=1, global_limit=1, lease_s=5)
    assert not store.finish("job", "succeeded", owner="other", attempt=attempt)
    assert not store.finish("job", "succeeded", owner="owner", attempt=attempt + 1)
    assert store.finish("job", "failed", owner="owner", attempt=attempt,
                        error={"type": "/problems/x", "title": "X", "status": 500,
                               "detail": "d"})
    job = store.get("job")
    assert job.status == "failed" and job.error["detail"] == "d" and job.finished
    assert job.progress["stage"] == "failed"


def test_interrupted_jobs_run_again_once_then_fail(store):
    _add(store, "job")
    store.claim("dead-owner", capacity=1, global_limit=1, lease_s=5)
    alive = store.recover_interrupted(lambda owner: False)
    assert alive == ([], [])
    assert store.recover_interrupted(lambda owner: owner == "dead-owner") == (["job"], [])
    job = store.get("job")
    assert job.status == "queued" and job.started is None and job.attempts == 1
    store.claim("dead-again", capacity=1, global_limit=1, lease_s=5)
    assert store.recover_interrupted(lambda owner: True) == ([], ["job"])
    job = store.get("job")
    assert job.status == "failed" and job.error["type"] == "/problems/job-interrupted"
    assert job.attempts == 2


def test_expired_leases_are_recovered_and_cancellations_kept(store):
    _add(store, "job")
    store.claim("owner", capacity=1, global_limit=1, lease_s=-1)  # lease already over
    store.request_cancel("job", "p")
    assert store.get("job").cancel_requested
    assert store.recover_interrupted(lambda owner: False) == ([], [])
    assert store.get("job").status == "canceled"


def test_graceful_stop_requeues_without_using_the_rerun(store):
    _add(store, "job")
    store.claim("owner", capacity=1, global_limit=1, lease_s=5)
    assert store.requeue_owned("owner") == ["job"]
    job = store.get("job")
    assert job.status == "queued" and job.attempts == 0
    store.claim("owner2", capacity=1, global_limit=1, lease_s=5)
    assert store.recover_interrupted(lambda owner: True) == (["job"], [])


def test_cancel_of_a_queued_job_is_final_and_counted(store):
    _add(store, "job")
    job = store.request_cancel("job", "p")
    assert job.status == "canceled" and job.started is None
    assert store.request_cancel("job", "somebody-else") is None
    stats = store.stats(1)
    assert stats.finished_total["canceled"] == 1
    assert stats.duration_count == 0, "a job that never ran has no run time"


def test_idempotency_keys_are_unique_per_principal(store):
    assert _add(store, "a", key="k", fingerprint="one") is not None
    assert _add(store, "b", key="k", fingerprint="two") is None
    assert _add(store, "c", key="k", principal="other") is not None
    job, fingerprint = store.find_idempotent("p", "k")
    assert job.id == "a" and fingerprint == "one"
    assert store.find_idempotent("p", "unknown") is None


def test_pages_walk_every_job_once_newest_first(store):
    for index in range(7):
        _add(store, f"job{index}")
    _add(store, "theirs", principal="q")
    seen, cursor = [], None
    while True:
        page = store.list_jobs("p", limit=3, cursor=cursor, status=None)
        seen += [j.id for j in page.items]
        cursor = page.next_cursor
        if cursor is None:
            break
    assert seen == [f"job{i}" for i in reversed(range(7))]
    for bad in ("!!", "c2VxOng", "bm9wZTox"):  # not base64, "seq:x", "nope:1"
        with pytest.raises(ValueError):
            store.list_jobs("p", limit=3, cursor=bad, status=None)


def test_duration_histogram_is_cumulative(store, monkeypatch):
    import service.queue._store as store_module

    clock = [1000.0]
    monkeypatch.setattr(store_module.time, "time", lambda: clock[0])
    for index, duration in enumerate([0.05, 0.3, 7.0]):
        _add(store, f"job{index}")
        (_, _, attempt), = store.claim("o", capacity=1, global_limit=1, lease_s=5)
        clock[0] += duration
        store.finish(f"job{index}", "succeeded", owner="o", attempt=attempt)
    stats = store.stats(2)
    buckets = dict(stats.duration_buckets)
    assert buckets[0.1] == 1 and buckets[0.5] == 2 and buckets[10.0] == 3
    assert [count for _, count in stats.duration_buckets] == \
        sorted(count for _, count in stats.duration_buckets)
    assert stats.duration_count == 3 and stats.duration_sum == pytest.approx(7.35)
    assert tuple(le for le, _ in stats.duration_buckets) == DURATION_BUCKETS
    assert stats.by_status["succeeded"] == 3 and stats.running_slots == 2


def test_deleting_removes_only_finished_jobs(store):
    _add(store, "queued")
    store.delete("queued")
    assert store.get("queued") is not None
    store.request_cancel("queued", "p")
    store.delete("queued")
    assert store.get("queued") is None


def test_canonical_mesh_form_round_trips_everything():
    mesh = Mesh(points=np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float),
                triangles=np.array([[0, 1, 2], [0, 2, 3]]),
                boundary_edges={"wall": np.array([[0, 1], [1, 2]]),
                                "outlet": np.array([[2, 3], [3, 0]])},
                curve_kinds={"wall": "wall", "outlet": "boundary"},
                cell_data={"layer": np.array([0, -1], np.int32)},
                info={"engine": "frod", "rows": np.int64(3), "odd": object()})
    back = unpack_mesh(pack_mesh(mesh))
    np.testing.assert_array_equal(back.points, mesh.points)
    np.testing.assert_array_equal(back.triangles, mesh.triangles)
    assert list(back.boundary_edges) == ["wall", "outlet"], "curve order is kept"
    for name in mesh.boundary_edges:
        np.testing.assert_array_equal(back.boundary_edges[name], mesh.boundary_edges[name])
    assert dict(back.curve_kinds) == dict(mesh.curve_kinds)
    assert back.cell_data["layer"].dtype == np.int32
    np.testing.assert_array_equal(back.cell_data["layer"], [0, -1])
    assert back.info["engine"] == "frod" and back.info["rows"] == 3
    assert isinstance(back.info["odd"], str)


def test_fingerprints_ignore_formatting_but_not_content():
    document = {"format": "frod.geometry/1", "curves": [{"name": "a", "points": [[0, 1]]}]}
    reordered = {"curves": [{"points": [[0, 1]], "name": "a"}], "format": "frod.geometry/1"}
    assert fingerprint_request(document, "frod") == fingerprint_request(reordered, "frod")
    assert fingerprint_request(document, "frod") != fingerprint_request(document, "triangle")
    changed = {**document, "tolerance": 0.7}
    assert fingerprint_request(document, "frod") != fingerprint_request(changed, "frod")
    # Integers past 64 bits (orjson refuses them) are fingerprinted and stored all the same.
    huge = {**document, "curves": [{"name": "a", "points": [[10**30, 1]]}]}
    assert fingerprint_request(huge, "frod") != fingerprint_request(document, "frod")
    assert json.loads(document_json(huge)) == huge
    assert json.loads(document_json(reordered, sort_keys=True)) == document


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "result.bin"
    checksum = write_atomically(target, b"first")
    assert target.read_bytes() == b"first" and len(checksum) == 64

    import service.queue._base as base

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(base.os, "replace", failing_replace)
    with pytest.raises(OSError):
        write_atomically(target, b"second")
    assert target.read_bytes() == b"first"
    assert [p.name for p in tmp_path.iterdir()] == ["result.bin"], "temp file cleaned up"
