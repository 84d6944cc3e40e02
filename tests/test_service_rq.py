"""The RQ backend end to end: a server and two real RQ worker processes (``python -m service
worker``) that share nothing but Redis (127.0.0.1:6379, keys under a namespace of this run).

The same life-cycle guarantees as the embedded backend: progress, cancellation within a second,
time limit, a killed job process fails with its reason, a lost worker's job runs again.
"""

from __future__ import annotations

import json
import os
import signal
import time
import uuid

import httpx
import pytest

from service_conftest_helpers import (TEST_HOOK, ServiceProcess, WorkerProcess, mesher_missing,
                                      parent_pid, pid_alive, read_events, shared_geometries,
                                      square_geometry, submit, wait_finished, wait_for,
                                      wait_pid_file)

redis = pytest.importorskip("redis")
pytest.importorskip("rq")

REDIS_URL = "redis://127.0.0.1:6379/0"
TIMEOUT_S = 2.5


def _redis_missing() -> str | None:
    try:
        redis.Redis.from_url(REDIS_URL, socket_connect_timeout=1).ping()
    except redis.RedisError as exc:
        return f"no Redis at {REDIS_URL}: {exc}"
    return None


pytestmark = [
    pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing())),
    pytest.mark.skipif(bool(_redis_missing()), reason=str(_redis_missing())),
]


@pytest.fixture(scope="module")
def namespace():
    name = f"frodtest-{uuid.uuid4().hex[:12]}"
    yield name
    connection = redis.Redis.from_url(REDIS_URL)
    keys = list(connection.scan_iter(match=f"*{name}*", count=1000))
    if keys:
        connection.delete(*keys)


@pytest.fixture(scope="module")
def pid_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("rq-pids")


@pytest.fixture(scope="module")
def env(namespace, pid_dir):
    return {"FROD_BACKEND": "rq", "FROD_REDIS_URL": REDIS_URL,
            "FROD_REDIS_NAMESPACE": namespace, "FROD_TEST_HOOK": TEST_HOOK,
            "FROD_TEST_PID_DIR": str(pid_dir), "FROD_JOB_TIMEOUT_S": str(TIMEOUT_S)}


@pytest.fixture(scope="module")
def workers(tmp_path_factory, env, namespace):
    folder = tmp_path_factory.mktemp("rq-workers")
    started = [WorkerProcess(folder / f"worker{i}.log", **env).start() for i in range(2)]
    connection = redis.Redis.from_url(REDIS_URL)
    deadline = time.monotonic() + 20
    while connection.scard(f"rq:workers:{namespace}") < 2:
        assert time.monotonic() < deadline, "workers did not register"
        time.sleep(0.05)
    yield started
    for worker in started:
        worker.stop()


@pytest.fixture(scope="module")
def server(tmp_path_factory, env, workers):
    service = ServiceProcess(tmp_path_factory.mktemp("rq") / "cache", **env).start()
    yield service
    service.stop()


@pytest.fixture()
def client(server):
    with httpx.Client(base_url=server.url, timeout=30) as http:
        yield http


def test_results_travel_through_redis_only(client, server, namespace):
    geometry = shared_geometries()["naca0012-euler"]
    job = submit(client, geometry).json()
    events = list(read_events(client, job["links"]["events"]))
    assert events[-1][1]["status"] == "succeeded", events[-1]
    done = client.get(job["links"]["self"]).json()
    mesh = client.get(done["links"]["mesh"]["json"])
    assert mesh.status_code == 200
    document = json.loads(mesh.content)
    assert len(document["triangles"]) == done["result"]["triangles"]
    assert client.get(done["links"]["report"]).json()["mesher_s"] > 0
    # The server kept no job files of its own, only its download cache (file and checksum)
    # and the quality report it measured from the mesh on request.
    stored = {p.name for p in server.data_dir.rglob("*") if p.is_file()}
    assert stored <= {"mesh.json", "mesh.json.sha256", "report.json", "report.json.sha256"}
    connection = redis.Redis.from_url(REDIS_URL)
    result_keys = list(connection.scan_iter(match=f"{namespace}:result:{job['id']}:*"))
    assert len(result_keys) == 1  # the mesh: formats and report are made from it
    assert client.delete(job["links"]["self"]).status_code == 204
    assert not list(connection.scan_iter(match=f"{namespace}:*{job['id']}*"))


def test_metrics_count_the_workers_as_job_slots(client):
    assert "frod_job_slots 2" in client.get("/metrics").text
    assert client.get("/readyz").json()["checks"] == {"redis": "ok", "janitor": "ok"}


def test_idempotent_replay_with_rq(client):
    geometry = square_geometry("idem")
    first = submit(client, geometry, **{"Idempotency-Key": "rq-key"})
    again = submit(client, geometry, **{"Idempotency-Key": "rq-key"})
    assert again.status_code == 200 and again.json()["id"] == first.json()["id"]
    assert submit(client, square_geometry("other"),
                  **{"Idempotency-Key": "rq-key"}).status_code == 422


@pytest.mark.parametrize("behaviour", ["slow", "stubborn"])
def test_cancel_stops_an_rq_job_within_a_second(client, pid_dir, behaviour):
    name = f"rqcancel{behaviour}"
    job = submit(client, square_geometry(name, f"{behaviour}_100", "pid")).json()
    pid = wait_pid_file(pid_dir, name)
    wait_for(client, job["id"], lambda j: j["progress"].get("rows", 0) >= 2)
    started = time.monotonic()
    response = client.delete(job["links"]["self"])
    assert response.status_code == 200 and response.json()["status"] == "canceled"
    while pid_alive(pid) and time.monotonic() - started < 3:
        time.sleep(0.02)
    assert not pid_alive(pid)
    assert time.monotonic() - started < 1.0


def test_rq_time_limit_kills_the_job(client, pid_dir):
    job = submit(client, square_geometry("rqovertime", "stubborn_100", "pid")).json()
    pid = wait_pid_file(pid_dir, "rqovertime")
    done = wait_finished(client, job["id"], timeout=TIMEOUT_S + 5)
    assert done["status"] == "failed" and done["error"]["type"] == "/problems/job-timeout"
    time.sleep(0.2)
    assert not pid_alive(pid)


def test_rq_job_process_killed_by_sigkill_fails_with_the_reason(client, pid_dir):
    job = submit(client, square_geometry("rqvictim", "slow_100", "pid")).json()
    pid = wait_pid_file(pid_dir, "rqvictim")
    os.kill(pid, signal.SIGKILL)
    done = wait_finished(client, job["id"], timeout=5)
    assert done["status"] == "failed" and done["error"]["type"] == "/problems/job-crashed"
    assert "SIGKILL" in done["error"]["detail"]


def test_a_lost_worker_job_runs_again_on_another(client, pid_dir, workers):
    job = submit(client, square_geometry("rqorphan", "slow_10", "pid")).json()
    pid = wait_pid_file(pid_dir, "rqorphan")
    horse = os.getpgid(pid)  # the work horse leads the job's process group
    worker = parent_pid(horse)
    assert worker in {w.pid for w in workers}
    (pid_dir / "rqorphan").unlink()
    # The whole machine of that worker "dies": worker, horse and job process at once.
    os.kill(worker, signal.SIGKILL)
    os.killpg(horse, signal.SIGKILL)
    rerun = wait_finished(client, job["id"], timeout=20)
    assert rerun["status"] == "succeeded", rerun
    assert rerun["attempts"] == 2
    assert (pid_dir / "rqorphan").exists(), "the job ran again"
    survivor = next(w for w in workers if w.pid != worker)
    assert survivor.process.poll() is None


def test_a_job_that_ends_wakes_every_server_waiting_for_it_through_redis(tmp_path):
    # Every script that ends a job publishes its id; each server's listener wakes its own
    # waiters at once instead of at their next poll. A job cancelled while queued (no worker
    # here) ends in the cancel script, which does not tell the local waiters itself.
    from service.queue._rq import RQJobQueue
    from service.settings import Settings

    name = f"frodtest-ends-{uuid.uuid4().hex[:12]}"
    queue = RQJobQueue(Settings(backend="rq", redis_url=REDIS_URL, redis_namespace=name,
                                data_dir=tmp_path))
    queue.start()
    woken: list[tuple[str, dict]] = []
    queue._notify = lambda job_id, **details: woken.append((job_id, details))
    try:
        connection = redis.Redis.from_url(REDIS_URL)
        deadline = time.monotonic() + 5
        while connection.pubsub_numsub(f"{name}:ended")[0][1] < 1:   # the listener is there
            assert time.monotonic() < deadline, "the listener did not subscribe"
            time.sleep(0.01)
        job = queue.submit(square_geometry(), "frod", principal="anonymous").job
        assert queue.cancel(job.id, "anonymous").status == "canceled"
        deadline = time.monotonic() + 5
        while (job.id, {"ended": True}) not in woken and time.monotonic() < deadline:
            time.sleep(0.01)
        assert (job.id, {"ended": True}) in woken
    finally:
        queue.stop()
        connection = redis.Redis.from_url(REDIS_URL)
        keys = list(connection.scan_iter(match=f"*{name}*", count=1000))
        if keys:
            connection.delete(*keys)
    assert not queue._listener.is_alive()
