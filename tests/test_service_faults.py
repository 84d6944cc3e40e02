"""Faults injected into a running service, for both backends: processes killed with SIGKILL,
Redis restarted under the RQ backend, the data folder filled up, stored results damaged.

Whatever happens, every job must end ``succeeded`` (run again) or ``failed`` with a reason; none
may be lost or stay queued or running, and no damaged or partial result may ever be served.

Faults covered by the other service tests and not repeated here: SIGKILL of an embedded job
process and of an RQ job process (``test_service_jobs``, ``test_service_rq``), SIGKILL of an RQ
worker together with its work horse (``test_service_rq``), SIGKILL and SIGTERM of the embedded
server mid-job (``test_service_restart``), a damaged stored mesh or MSH file of the embedded
backend (``test_service_e2e``).

The RQ tests run their own ``redis-server`` (append-only file fsynced at every write, so a
restart loses nothing) on a free loopback port. The full-disk tests mount small tmpfs file
systems, so they need root; they are skipped elsewhere.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Iterator

import httpx
import pytest

from service_conftest_helpers import (TEST_HOOK, ServiceProcess, WorkerProcess, free_port,
                                      mesher_missing, parent_pid, pid_alive, square_geometry,
                                      submit, wait_finished, wait_for, wait_pid_file)

pytestmark = pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing()))

TERMINAL = ("succeeded", "failed", "canceled")


# ------------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------------
@contextlib.contextmanager
def tmpfs(folder: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` mounted on ``folder`` for the duration (skips the test if it cannot)."""
    folder.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a size-capped tmpfs needs root")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs",
                              str(folder)], capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield folder
    finally:
        for _ in range(50):
            if subprocess.run(["umount", str(folder)], capture_output=True).returncode == 0:
                break
            time.sleep(0.1)
        else:
            subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def fill_up(folder: Path) -> Path:
    """Write a file into ``folder`` until its file system is full; returns the file."""
    filler = folder / "filler.bin"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        for size in (1 << 20, 1 << 12, 1):  # big blocks, then what is left in small ones
            block = b"\0" * size
            try:
                while os.write(fd, block):
                    pass
            except OSError as exc:
                assert exc.errno == errno.ENOSPC, exc
    finally:
        os.close(fd)
    assert shutil.disk_usage(folder).free < 4096
    return filler


def leftovers(folder: Path) -> list[Path]:
    """Temporary files of interrupted atomic writes (there must never be any)."""
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp")]


def assert_problem(response: httpx.Response, status: int, slug: str) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["type"] == f"/problems/{slug}" and body["detail"], body
    return body


def assert_ends_well(job: dict) -> None:
    """A job that went through a fault: succeeded, or failed and says why."""
    assert job["status"] in ("succeeded", "failed"), job
    if job["status"] == "failed":
        assert job["error"]["type"].startswith("/problems/") and job["error"]["detail"], job


def wait_ready(client: httpx.Client, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if client.get("/readyz").status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise AssertionError("the service did not become ready again")


def no_job_stuck(client: httpx.Client) -> None:
    """Every job the service holds has ended."""
    statuses = {j["id"]: j["status"] for j in
                client.get("/v1/mesh-jobs", params={"limit": 100}).json()["items"]}
    stuck = {i: s for i, s in statuses.items() if s not in TERMINAL}
    assert not stuck, f"jobs that never ended: {stuck}"


# ------------------------------------------------------------------------------------------------
# Embedded backend: full disk, damaged download cache
# ------------------------------------------------------------------------------------------------
def test_embedded_full_disk_fails_the_job_with_the_reason_and_serves_nothing_partial(tmp_path):
    pids = tmp_path / "pids"
    pids.mkdir()
    with tmpfs(tmp_path / "data", "3m") as data:
        server = ServiceProcess(data, FROD_TEST_HOOK=TEST_HOOK, FROD_TEST_PID_DIR=str(pids),
                                FROD_MAX_CONCURRENT_JOBS="1").start()
        try:
            with httpx.Client(base_url=server.url, timeout=60) as client:
                before = submit(client, square_geometry("before"), Prefer="wait=30").json()
                assert before["status"] == "succeeded"
                victim = submit(client, square_geometry("victim", "slow_15", "pid")).json()
                pid = wait_pid_file(pids, "victim")
                filler = fill_up(data)
                deadline = time.monotonic() + 30
                while pid_alive(pid) and time.monotonic() < deadline:
                    time.sleep(0.1)
                assert not pid_alive(pid), "the job process did not end"
                # While the disk is full: readiness says why, submissions and conversions are
                # refused with 507, the job has no result, and nothing partial is left behind.
                # (Its outcome waits in the supervisor if the job store cannot record it yet.)
                ready = client.get("/readyz")
                assert ready.status_code == 503
                assert "No space left" in ready.json()["checks"]["data_dir"]
                refused = submit(client, square_geometry("refused"))
                assert_problem(refused, 507, "storage-full")
                assert refused.headers["retry-after"]
                assert_problem(client.get(before["links"]["mesh"]["vtu"]), 507, "storage-full")
                assert client.get(victim["links"]["self"]).json()["status"] in ("running",
                                                                                 "failed")
                assert client.get(victim["links"]["mesh"]["msh41"]).status_code == 409
                assert not leftovers(data), leftovers(data)

                filler.unlink()
                wait_ready(client)
                done = wait_finished(client, victim["id"], timeout=30)
                assert done["status"] == "failed", done
                assert done["error"]["type"] == "/problems/storage-full"
                assert "No space left on device" in done["error"]["detail"]
                assert done["attempts"] == 1, "the job ran twice"
                assert str(data) not in json.dumps(done), "a file name leaked"
                assert_problem(client.get(done["links"]["mesh"]["msh41"]), 409,
                               "job-has-no-result")
                assert not leftovers(data), leftovers(data)
                vtu = client.get(before["links"]["mesh"]["vtu"])
                assert vtu.status_code == 200 and b"<VTKFile" in vtu.content
                after = submit(client, square_geometry("after"), Prefer="wait=30").json()
                assert after["status"] == "succeeded"
                no_job_stuck(client)
        finally:
            server.stop()


def test_embedded_damaged_download_cache_is_rebuilt_never_served(tmp_path):
    server = ServiceProcess(tmp_path / "data").start()
    try:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            job = submit(client, square_geometry(), Prefer="wait=30").json()
            first = client.get(job["links"]["mesh"]["vtk"])
            assert first.status_code == 200
            cached = server.data_dir / "jobs" / job["id"] / "formats" / "mesh.vtk"
            cached.write_bytes(cached.read_bytes().replace(b"POINTS", b"PO1NTS", 1))
            again = client.get(job["links"]["mesh"]["vtk"])
            assert again.status_code == 200 and again.content == first.content
            cached.unlink()
            assert client.get(job["links"]["mesh"]["vtk"]).content == first.content
            # The MSH 4.1 file the job wrote: once verified, its digest is remembered with the
            # file's stat signature; a change in place, of the same size, is still noticed.
            msh = client.get(job["links"]["mesh"]["msh41"])
            assert client.get(job["links"]["mesh"]["msh41"]).content == msh.content
            written = cached.with_name("mesh.msh41")
            time.sleep(0.05)  # past the file system's timestamp granularity
            written.write_bytes(written.read_bytes().replace(b"$Nodes", b"$N0des", 1))
            assert client.get(job["links"]["mesh"]["msh41"]).content == msh.content
            # The quality report is measured once, kept the same way, and rebuilt if damaged.
            report = client.get(job["links"]["report"])
            assert report.status_code == 200 and report.json()["counts"]["triangles"] > 0
            kept = cached.with_name("report.json")
            kept.write_bytes(kept.read_bytes().replace(b"1", b"2", 1))
            assert client.get(job["links"]["report"]).json() == report.json()
    finally:
        server.stop()


# ------------------------------------------------------------------------------------------------
# RQ backend: a private Redis, two workers and a server
# ------------------------------------------------------------------------------------------------
class RedisServer:
    """``redis-server`` on a free loopback port, persisting to an append-only file in ``folder``."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.port = free_port()
        self.process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> "RedisServer":
        import redis

        binary = shutil.which("redis-server")
        if binary is None:
            pytest.skip("redis-server is not installed")
        log = open(self.folder / "redis.log", "ab")
        self.process = subprocess.Popen(
            [binary, "--port", str(self.port), "--bind", "127.0.0.1", "--save", "",
             "--appendonly", "yes", "--appendfsync", "always", "--dir", str(self.folder)],
            stdout=log, stderr=subprocess.STDOUT)
        log.close()
        deadline = time.monotonic() + 20
        while True:
            try:
                redis.Redis.from_url(self.url, socket_connect_timeout=0.5).ping()
                return self
            except redis.RedisError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def kill(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)


class RQStack:
    """Redis, a server and workers of the RQ backend; :meth:`heal` undoes what a test broke."""

    workers_wanted = 2

    def __init__(self, folder: Path, cache: Path, worker_tmp: Path) -> None:
        self.folder = folder
        self.redis = RedisServer(folder).start()
        self.pid_dir = folder / "pids"
        self.pid_dir.mkdir()
        self.env = {"FROD_BACKEND": "rq", "FROD_REDIS_URL": self.redis.url,
                    "FROD_REDIS_NAMESPACE": "faults", "FROD_TEST_HOOK": TEST_HOOK,
                    "FROD_TEST_PID_DIR": str(self.pid_dir)}
        self.worker_tmp = worker_tmp
        self.workers: list[WorkerProcess] = []
        self.server = ServiceProcess(cache, **self.env)
        self._started = 0

    def start_worker(self) -> WorkerProcess:
        self._started += 1
        worker = WorkerProcess(self.folder / f"worker{self._started}.log",
                               TMPDIR=str(self.worker_tmp), **self.env).start()
        self.workers.append(worker)
        return worker

    def live_workers(self) -> list[WorkerProcess]:
        return [w for w in self.workers if w.process.poll() is None]

    def heal(self) -> None:
        if self.redis.process.poll() is not None:
            self.redis.start()
        while len(self.live_workers()) < self.workers_wanted:
            self.start_worker()
        if self.server.process is None or self.server.process.poll() is not None:
            self.server.start()

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.server.url, timeout=60)

    def close(self) -> None:
        self.server.stop()
        for worker in self.workers:
            worker.stop()
        self.redis.kill()


@pytest.fixture(scope="module")
def rq_stack(tmp_path_factory):
    pytest.importorskip("redis")
    pytest.importorskip("rq")
    folder = tmp_path_factory.mktemp("rq-faults")
    # The server's download cache and the workers' job folders share one small file system,
    # which the full-disk test fills up (plain folders if mounting is not possible).
    with contextlib.ExitStack() as cleanup:
        disk = folder / "disk"
        try:
            cleanup.enter_context(tmpfs(disk, "8m"))
            mounted = True
        except pytest.skip.Exception:
            mounted = False
        (disk / "cache").mkdir(parents=True)
        (disk / "tmp").mkdir()
        stack = RQStack(folder, disk / "cache", disk / "tmp")
        stack.disk = disk if mounted else None
        cleanup.callback(stack.close)
        stack.heal()
        yield stack


@pytest.fixture()
def rq(rq_stack):
    rq_stack.heal()
    with rq_stack.client() as client:
        wait_ready(client)
    return rq_stack


def _running_job(stack: RQStack, client: httpx.Client, name: str, tenths: int = 30):
    """Submit a slow job; once it runs: the job, its process, its work horse and its worker."""
    job = submit(client, square_geometry(name, f"slow_{tenths}", "pid")).json()
    pid = wait_pid_file(stack.pid_dir, name)
    (stack.pid_dir / name).unlink()
    horse = os.getpgid(pid)  # the work horse leads the job's process group
    return job, pid, horse, parent_pid(horse)


def test_rq_sigkill_of_the_work_horse_runs_the_job_again(rq):
    with rq.client() as client:
        job, pid, horse, worker = _running_job(rq, client, "horsekill")
        os.kill(horse, signal.SIGKILL)
        done = wait_finished(client, job["id"], timeout=40)
        assert done["status"] == "succeeded" and done["attempts"] == 2, done
        assert (rq.pid_dir / "horsekill").exists(), "the job did not run again"
        deadline = time.monotonic() + 5
        while pid_alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not pid_alive(pid), "the job process outlived its work horse"
        assert worker in {w.pid for w in rq.live_workers()}, "the worker died with its horse"
        no_job_stuck(client)


def test_rq_sigkill_of_the_worker_alone_lets_its_horse_finish_the_job(rq):
    with rq.client() as client:
        job, pid, horse, worker = _running_job(rq, client, "workerkill")
        os.kill(worker, signal.SIGKILL)
        done = wait_finished(client, job["id"], timeout=40)
        assert done["status"] == "succeeded" and done["attempts"] == 1, done
        assert client.get(done["links"]["mesh"]["json"]).status_code == 200
        no_job_stuck(client)


def test_rq_sigkill_of_the_api_mid_job_loses_nothing(rq):
    with rq.client() as client:
        job, *_ = _running_job(rq, client, "apikill")
        queued = [submit(client, square_geometry(f"behind{i}")).json() for i in range(3)]
    rq.server.stop(signal.SIGKILL)
    time.sleep(0.5)
    rq.server.start()
    with rq.client() as client:
        for one in (job, *queued):
            done = wait_finished(client, one["id"], timeout=40)
            assert done["status"] == "succeeded" and done["attempts"] == 1, done
        no_job_stuck(client)


def test_rq_redis_restart_mid_job(rq):
    with rq.client() as client:
        job, pid, horse, worker = _running_job(rq, client, "redisrestart")
        rq.redis.kill()
        # While Redis is away the API says so, with problems, and stays alive.
        ready = client.get("/readyz")
        assert ready.status_code == 503 and ready.json()["checks"]["redis"] != "ok"
        refused = submit(client, square_geometry("during"))
        assert_problem(refused, 503, "queue-unavailable")
        assert refused.headers["retry-after"]
        assert_problem(client.get(job["links"]["self"]), 503, "queue-unavailable")
        time.sleep(1.0)
        rq.redis.start()
        wait_ready(client)
        done = wait_finished(client, job["id"], timeout=60)
        assert_ends_well(done)
        assert done["status"] == "succeeded", done  # interrupted once: it ran again
        # Workers survive the outage (a busy one used to quit, leaving the queue unserved).
        deadline = time.monotonic() + 10
        while len(rq.live_workers()) < rq.workers_wanted and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(rq.live_workers()) == rq.workers_wanted, "a worker died with Redis"
        after = [submit(client, square_geometry(f"after{i}")).json() for i in range(3)]
        for one in after:
            assert wait_finished(client, one["id"], timeout=40)["status"] == "succeeded"
        no_job_stuck(client)


def test_rq_a_job_stored_but_never_queued_is_queued_again(rq):
    import redis

    from service.queue._base import new_job_id
    from service.queue._rq import _SUBMIT

    # The server died between storing the job and queueing it: a record with no RQ job.
    connection = redis.Redis.from_url(rq.redis.url)
    job_id = new_job_id()
    geometry = json.dumps(square_geometry("orphaned")).encode()
    connection.eval(_SUBMIT, 0, "faults:", job_id, "anonymous", "triangle", "fingerprint", "",
                    time.time() - 60, geometry, 0)
    with rq.client() as client:
        assert client.get(f"/v1/mesh-jobs/{job_id}").json()["status"] == "queued"
        done = wait_finished(client, job_id, timeout=40)
        assert done["status"] == "succeeded", done


def test_rq_damaged_results_are_refused_or_rebuilt_never_served(rq):
    import redis

    connection = redis.Redis.from_url(rq.redis.url)
    with rq.client() as client:
        job = submit(client, square_geometry("damaged"), Prefer="wait=30").json()
        assert job["status"] == "succeeded"
        vtk = client.get(job["links"]["mesh"]["vtk"])
        assert vtk.status_code == 200
        # A damaged copy in the download cache is written again from the stored mesh.
        cached = rq.server.data_dir / "rq-cache" / job["id"] / "mesh.vtk"
        cached.write_bytes(cached.read_bytes()[: len(vtk.content) // 2])
        assert client.get(job["links"]["mesh"]["vtk"]).content == vtk.content
        # A damaged stored result is refused, and so is the report measured from it.
        mesh_key = f"faults:result:{job['id']}:1:mesh"
        stored = bytearray(connection.get(mesh_key))
        stored[len(stored) // 2] ^= 0x01
        connection.set(mesh_key, bytes(stored))
        assert_problem(client.get(job["links"]["mesh"]["vtu"]), 500, "result-corrupted")
        assert_problem(client.get(job["links"]["report"]), 500, "result-corrupted")
        connection.delete(mesh_key)
        assert_problem(client.get(job["links"]["mesh"]["su2"]), 500, "result-corrupted")
        assert not (rq.server.data_dir / "rq-cache" / job["id"] / "mesh.vtu").exists()


def test_rq_full_disk_fails_the_job_with_the_reason_and_serves_nothing_partial(rq):
    if rq.disk is None:
        pytest.skip("mounting a size-capped tmpfs needs root")
    with rq.client() as client:
        before = submit(client, square_geometry("diskbefore"), Prefer="wait=30").json()
        assert before["status"] == "succeeded"
        victim = submit(client, square_geometry("diskvictim", "slow_15")).json()
        wait_for(client, victim["id"], lambda j: j["status"] == "running")
        filler = fill_up(rq.disk)
        try:
            done = wait_finished(client, victim["id"], timeout=30)
            assert done["status"] == "failed", done
            assert done["error"]["type"] == "/problems/storage-full"
            assert "No space left on device" in done["error"]["detail"]
            assert_problem(client.get(before["links"]["mesh"]["vtu"]), 507, "storage-full")
            assert not leftovers(rq.disk), leftovers(rq.disk)
            refused = wait_finished(client, submit(client, square_geometry("full")).json()["id"])
            assert refused["status"] == "failed"
            assert refused["error"]["type"] == "/problems/storage-full"
        finally:
            filler.unlink()
        vtu = client.get(before["links"]["mesh"]["vtu"])
        assert vtu.status_code == 200 and b"<VTKFile" in vtu.content
        after = submit(client, square_geometry("diskafter"), Prefer="wait=30").json()
        assert after["status"] == "succeeded"
        no_job_stuck(client)
