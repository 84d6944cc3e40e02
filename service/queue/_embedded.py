"""The embedded backend: SQLite job store, and one supervised OS process per running job.

A supervisor thread in the server claims queued jobs (at most ``max_concurrent_jobs`` running
across every process sharing the data folder), starts a process for each, relays its progress
into the store, and ends it: normally, on cancellation (asked through a pipe, killed if it does
not stop within :attr:`_Supervisor.cancel_grace_s`), on timeout (killed), or when it dies (the job
fails with the reason). Jobs whose supervisor died are recovered by the next one to look.

Each running job has a process of its own, and with the fork server the process is started
ahead: one spare per slot, forked from the warmed-up fork server, waits until a claimed job is
handed to it (with its geometry). A process whose job succeeded becomes that slot's spare
again, up to ``job_process_max_jobs`` jobs (it is warm: the next job pays no fork and no first
page faults); one whose job failed, was cancelled or timed out leaves, and a new spare takes
its place. A job's outcome is recorded as soon as its process reports it; a process that
leaves is reaped (killed after :attr:`_Supervisor.exit_grace_s` if it lingers) without holding
the slot.
"""

from __future__ import annotations

import collections
import contextlib
import errno
import logging
import multiprocessing
import os
import platform
import secrets
import shutil
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import mesher_core

from ..problems import problem_body
from ..settings import Settings
from ._base import (IdempotencyConflict, JobNotFinished, JobPage, JobQueue, JobRecord, QueueStats,
                    StorageFull, SubmitOutcome, document_json, fingerprint_request,
                    is_storage_full, new_job_id, no_room_reason, write_atomically)
from ._process import JobProcess, wait_any
from ._runner import warm_up
from ._store import JobStore

__all__ = ["EmbeddedJobQueue"]

_log = logging.getLogger("service.queue")

#: Owner tokens of the supervisors alive in this process (to tell a dead one with our pid).
_LIVE_TOKENS: set[str] = set()
_HOST = socket.gethostname()


def _owner_is_dead(owner: str | None) -> bool:
    """Whether the supervisor named ``owner`` (``host:pid:token``) is known to be gone."""
    if not owner:
        return True
    host, _, rest = owner.partition(":")
    pid_text, _, token = rest.partition(":")
    if host != _HOST or not pid_text.isdigit():
        return False  # cannot tell from here: its lease will say
    pid = int(pid_text)
    if pid == os.getpid():
        return token not in _LIVE_TOKENS
    try:
        os.kill(pid, 0)
    except OSError as exc:
        return exc.errno == errno.ESRCH
    return False


#: glibc malloc settings of the fork server, so of every job process: heap memory on
#: transparent huge pages where the kernel allows them (madvise), which cuts the page faults of
#: a fresh job process by a third (4,600 -> 2,900 for naca0012-euler, ~2.5 ms of CPU a job).
JOB_GLIBC_TUNABLES = "glibc.malloc.hugetlb=1"


@contextlib.contextmanager
def _job_malloc_tunables():
    """``GLIBC_TUNABLES`` set to :data:`JOB_GLIBC_TUNABLES` while the fork server starts
    (unless the environment sets it already, or the C library is not glibc 2.35+)."""
    name, version = platform.libc_ver()
    try:
        recent = name == "glibc" and tuple(int(p) for p in version.split(".")[:2]) >= (2, 35)
    except ValueError:
        recent = False
    if not recent or "GLIBC_TUNABLES" in os.environ:
        yield
        return
    os.environ["GLIBC_TUNABLES"] = JOB_GLIBC_TUNABLES
    try:
        yield
    finally:
        os.environ.pop("GLIBC_TUNABLES", None)


class _RecentItems:
    """A thread-safe mapping that keeps only the ``limit`` most recently put items."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self._items: collections.OrderedDict[str, Any] = collections.OrderedDict()
        self._lock = threading.Lock()

    def put(self, key: str, value: Any) -> None:
        with self._lock:
            self._items[key] = value
            while len(self._items) > self.limit:
                self._items.popitem(last=False)

    def pop(self, key: str) -> Any:
        """The item put under ``key`` (now removed), or None."""
        with self._lock:
            return self._items.pop(key, None)


@dataclass
class _RunningJob:
    job_id: str
    attempt: int
    process: JobProcess
    progress_written_at: float = 0.0
    pending_progress: dict | None = None


class _Supervisor:
    """Runs claimed jobs in processes; one thread, one instance per queue."""

    tick_s = 0.1
    lease_s = 5.0
    lease_renew_s = 1.0
    cancel_grace_s = 0.3
    progress_interval_s = 0.2
    claim_interval_s = 1.0
    full_disk_retry_s = 0.5
    #: The default download is written by the job process (in parallel, off the server's GIL).
    ready_formats = ("msh41",)
    #: How long a job process that has reported its outcome may take to exit before it is
    #: killed (it is not waited for: the job is recorded at once and the slot reused).
    exit_grace_s = 1.0
    #: Pause before starting spares again after one could not be started.
    spare_retry_s = 5.0
    #: Whether a spare warms itself up while no job is queued (see JobProcess.warm). It costs
    #: the CPU of one small mesh per job, spent only when the machine has nothing waiting,
    #: and takes a fresh process's first-run costs (page faults, heap growth) off the next
    #: job: naca0012-euler ran 40 ms from claim to result instead of 66 (measured).
    warm_idle_spares = True
    #: Least time between two looks at the queue for idle spares to warm.
    warm_check_s = 0.05

    def __init__(self, queue: "EmbeddedJobQueue") -> None:
        self.queue = queue
        self.settings = queue.settings
        self.store = queue.store
        self.token = secrets.token_hex(6)
        self.owner = f"{_HOST}:{os.getpid()}:{self.token}"
        self.running: dict[str, _RunningJob] = {}
        self._context = multiprocessing.get_context(self.settings.job_start_method)
        if self.settings.job_start_method == "forkserver":
            # Job processes fork from a server that has the mesher imported and warmed up.
            self._context.set_forkserver_preload(["service.queue._preload"])
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._thread = threading.Thread(target=self._run, name="frod-supervisor", daemon=True)
        self._last_lease = 0.0
        self._last_recovery = 0.0
        self._last_claim = 0.0
        self._woken = True
        self.warmed_up = False
        # Job processes started ahead, one per slot, each waiting for its job (fork server
        # only: a spawned spare would pay an interpreter start per server, job or not).
        self.use_spares = self.settings.job_start_method == "forkserver"
        self.spares: list[JobProcess] = []
        self._spare_retry_at = 0.0
        self._warm_checked_at = 0.0
        # Job processes that reported their outcome and are leaving: (process, kill after).
        self.exiting: list[tuple[JobProcess, float]] = []

    # Thread control ---------------------------------------------------------------------------
    def start(self) -> None:
        _LIVE_TOKENS.add(self.token)
        self._recover()
        self._thread.start()

    def thread_alive(self) -> bool:
        return self._thread.is_alive()

    def wake(self) -> None:
        try:
            os.write(self._wake_w, b"\0")
        except BlockingIOError:
            pass  # a wake-up is pending already

    def stop(self) -> None:
        self._stop.set()
        self.wake()
        self._thread.join(timeout=10)
        leftovers = [job.process for job in self.running.values()] + self.spares + \
            [process for process, _ in self.exiting]
        for process in leftovers:
            process.kill()
        for process in leftovers:
            process.process.join(timeout=2)
            process.close()
        self.spares.clear()
        self.exiting.clear()
        requeued = self.store.requeue_owned(self.owner)
        if requeued:
            _log.info("returned %d running job(s) to the queue on shutdown", len(requeued))
        self.running.clear()
        _LIVE_TOKENS.discard(self.token)
        os.close(self._wake_r)
        os.close(self._wake_w)

    def _run(self) -> None:
        if self.settings.job_start_method == "forkserver":
            # Start the fork server now (it imports the mesher once), not on the first job.
            try:
                with _job_malloc_tunables():
                    warm = self._context.Process(target=warm_up, name="frod-warm-up",
                                                 daemon=True)
                    warm.start()
                warm.join(timeout=60)
            except Exception:  # noqa: BLE001 - jobs will start it again and report
                _log.exception("could not start the job fork server")
            self._refill_spares()
        self.warmed_up = True
        disk_full = False
        while not self._stop.is_set():
            try:
                self._tick()
                if disk_full:
                    disk_full = False
                    _log.warning("the job store can be written again")
            except Exception as exc:  # noqa: BLE001 - the supervisor must outlive any bad tick
                if is_storage_full(exc):
                    # Outcomes wait in memory (ended jobs are concluded again each round)
                    # until the store can take them: nothing is lost, and nothing is logged
                    # ten times a second.
                    if not disk_full:
                        _log.error("the data folder is full: job outcomes wait until the job "
                                   "store can record them (%s)", exc)
                    disk_full = True
                    time.sleep(self.full_disk_retry_s)
                else:
                    _log.exception("supervisor tick failed")
                    time.sleep(self.tick_s)
            wait_any([job.process for job in self.running.values()], [self._wake_r],
                     self.tick_s)
            try:
                while os.read(self._wake_r, 4096):
                    self._woken = True
            except BlockingIOError:
                pass
        self.store.close()

    # One round of supervision -----------------------------------------------------------------
    def _tick(self) -> None:
        now = time.monotonic()
        finished = False
        cancels = set()
        if self.running:
            cancels = {job_id for job_id, attempt, cancel in self.store.owned_running(self.owner)
                       if cancel and job_id in self.running
                       and self.running[job_id].attempt == attempt}
        for job in list(self.running.values()):
            progress = job.process.poll()
            if progress is not None:
                job.pending_progress = progress
            job.process.enforce(cancel_requested=job.job_id in cancels, now=now)
            if job.process.done:
                self._conclude(job)
                finished = True
            elif job.pending_progress is not None and \
                    now - job.progress_written_at >= self.progress_interval_s:
                self.store.update_progress(job.job_id, self.owner, job.attempt,
                                           job.pending_progress)
                self.queue._notify(job.job_id, ended=False, record=self.store.get(job.job_id))
                job.pending_progress = None
                job.progress_written_at = now
        if now - self._last_lease >= self.lease_renew_s:
            self._last_lease = now
            if self.running:
                self.store.renew_leases(self.owner, self.lease_s)
        if now - self._last_recovery >= self.lease_renew_s:
            self._recover()
        # Look for queued jobs when told of one (a submission here), when a slot freed up, or
        # now and then for submissions to other server processes sharing the store.
        if len(self.running) < self.settings.max_concurrent_jobs and (
                self._woken or finished or now - self._last_claim >= self.claim_interval_s):
            self._woken = False
            self._last_claim = now
            self._start_claimed()
        self._reap(now)
        self._refill_spares()

    def _reap(self, now: float) -> None:
        """Join job processes that have left; kill those that outstay :attr:`exit_grace_s`."""
        leaving = []
        for process, kill_after in self.exiting:
            if process.reap(kill=now > kill_after):
                process.close()
            else:
                leaving.append((process, kill_after))
        self.exiting = leaving

    def _refill_spares(self) -> None:
        """Keep one spare per slot (dead ones are replaced), counting the running jobs'
        processes that will come back for another job as spares already."""
        if not self.use_spares or self._stop.is_set() or \
                time.monotonic() < self._spare_retry_at:
            return
        alive = []
        for spare in self.spares:
            if spare.is_alive():
                alive.append(spare)
            else:
                spare.reap()
                spare.close()
        self.spares = alive
        coming_back = sum(1 for job in self.running.values() if job.process.may_return)
        while len(self.spares) + coming_back < self.settings.max_concurrent_jobs:
            try:
                self.spares.append(JobProcess.spare(
                    self._context, max_jobs=self.settings.job_process_max_jobs))
            except Exception:  # noqa: BLE001 - jobs then start their own processes
                _log.exception("could not start a spare job process; trying again in %g s",
                               self.spare_retry_s)
                self._spare_retry_at = time.monotonic() + self.spare_retry_s
                break
        self._warm_idle_spares()

    def _warm_idle_spares(self) -> None:
        """Let the spares that have not warmed up do so, if no job is waiting for a slot."""
        cold = [spare for spare in self.spares if not spare.warming]
        now = time.monotonic()
        if not (cold and self.warm_idle_spares) or now - self._warm_checked_at < \
                self.warm_check_s:
            return
        self._warm_checked_at = now
        if not self.store.has_queued():
            for spare in cold:
                spare.warm()

    #: Geometries up to this size travel to a spare in its job message (a pipe holds them
    #: without blocking); larger ones, and jobs in new processes, read ``geometry.json``.
    inline_geometry_bytes = 32 * 1024

    def _new_job_process(self, job_id: str, engine: str) -> JobProcess:
        """The process of a claimed job: a spare if one is ready, else a new one."""
        options = dict(engine=engine, max_triangles=self.settings.max_triangles,
                       test_hook=self.settings.test_hook, timeout_s=self.settings.job_timeout_s,
                       cancel_grace_s=self.cancel_grace_s, ready_formats=self.ready_formats,
                       memory_mb=self.settings.job_memory_mb)
        folder = self.queue.job_dir(job_id)
        geometry = self.store.geometry(job_id)  # None: submitted with geometry.json only
        inline = geometry is not None and len(geometry) <= self.inline_geometry_bytes
        validated = self.queue._validated.pop(job_id)
        # geometry.json is made again from the store whenever the job starts: it needs no
        # fsync. A spare handed a large geometry reads it at once, so it is written first.
        if geometry is not None and not inline:
            write_atomically(folder / "geometry.json", geometry, durable=False)
        while self.spares:
            spare = self.spares.pop(0)
            try:
                spare.assign(folder, geometry=geometry if inline else None,
                             validated=validated if inline else None, **options)
                return spare
            except RuntimeError:
                spare.kill()
                spare.reap(kill=True)
                spare.close()
        if inline:
            write_atomically(folder / "geometry.json", geometry, durable=False)
        return JobProcess(self._context, folder, **options)

    def _recover(self) -> None:
        self._last_recovery = time.monotonic()
        requeued, failed = self.store.recover_interrupted(_owner_is_dead)
        for job_id in requeued:
            _log.warning("job %s was interrupted; it runs again", job_id)
        for job_id in failed:
            _log.warning("job %s was interrupted twice; it failed", job_id)

    def _conclude(self, job: _RunningJob) -> None:
        process = job.process
        outcome = process.outcome(wait=False)
        if process.reusable:
            if self.use_spares and not self._stop.is_set() and \
                    len(self.spares) < self.settings.max_concurrent_jobs:
                # Warm, and a job of its own at a time: first in line for the next job.
                process.recycle()
                self.spares.insert(0, process)
            else:
                process.retire()
        if process not in self.spares and not process.reap() and \
                all(process is not p for p, _ in self.exiting):
            self.exiting.append((process, time.monotonic() + self.exit_grace_s))
        result = None
        if outcome.status == "succeeded":
            result = {"summary": outcome.summary, "files": self._remember_digests(job.job_id,
                                                                                  outcome.files)}
        self.store.finish(job.job_id, outcome.status, owner=self.owner, attempt=job.attempt,
                          error=outcome.error, result=result, progress=outcome.progress)
        # The job as stored now goes with the news: waiters need not read it again.
        self.queue._notify(job.job_id, ended=True, record=self.store.get(job.job_id))
        del self.running[job.job_id]

    def _remember_digests(self, job_id: str, files: dict[str, Any] | None
                          ) -> dict[str, Any] | None:
        """The job's file records without the stat signatures its process read, which this
        server's digest cache takes instead: they describe the files as this process's
        lifetime saw them, so they are not stored (a server started later hashes the files)."""
        if not files:
            return files
        kept = {}
        for name, record in files.items():
            record = dict(record)
            signature = record.pop("signature", None)
            if signature is not None:
                self.queue._digests.remember(self.queue.job_dir(job_id) / record["file"],
                                             signature, record["sha256"])
            kept[name] = record
        return kept

    def _start_claimed(self) -> None:
        capacity = self.settings.max_concurrent_jobs - len(self.running)
        claimed = self.store.claim(self.owner, capacity=capacity,
                                   global_limit=self.settings.max_concurrent_jobs,
                                   lease_s=self.lease_s)
        for job_id, engine, attempt in claimed:
            try:
                process = self._new_job_process(job_id, engine)
            except Exception as exc:  # noqa: BLE001 - a job that cannot start fails, not us
                _log.exception("could not start job %s", job_id)
                self.store.finish(job_id, "failed", owner=self.owner, attempt=attempt,
                                  error=problem_body(500, "job-start-failed",
                                                     f"The job process could not start "
                                                     f"({type(exc).__name__}).",
                                                     title="Job could not start"))
                self.queue._notify(job_id, ended=True)
                continue
            self.running[job_id] = _RunningJob(job_id=job_id, attempt=attempt, process=process)
            self.queue._notify(job_id, ended=False, record=self.store.get(job_id))


class EmbeddedJobQueue(JobQueue):
    """Jobs in ``data_dir`` (SQLite + one folder per job), run by this server's supervisor."""

    # This process's supervisor notifies waiters directly; polling only has to catch jobs run
    # by the supervisors of other server processes sharing the folder: one shared look for
    # every waiter (see JobQueue._poll_waiters), not one each.
    poll_interval_s = 0.25
    shared_poll_interval_s = 0.25

    def __init__(self, settings: Settings) -> None:
        super().__init__(settings)
        self.data_dir = Path(settings.data_dir)
        self.store: JobStore | None = None  # type: ignore[assignment]
        self.supervisor: _Supervisor | None = None
        # Geometries validated at submission, until their job starts here (a job started by
        # another server process, or after a restart, validates its document itself).
        self._validated = _RecentItems(limit=256)

    def job_dir(self, job_id: str) -> Path:
        """Folder of one job's files."""
        return self.data_dir / "jobs" / job_id

    def _cache_dir(self, job_id: str) -> Path:
        return self.job_dir(job_id) / "formats"

    def start(self) -> None:
        (self.data_dir / "jobs").mkdir(parents=True, exist_ok=True)
        self.store = JobStore(self.data_dir / "jobs.sqlite3")
        self.supervisor = _Supervisor(self)
        self.supervisor.start()
        self._poller_stop = threading.Event()
        self._poller = threading.Thread(target=self._poll_waiters, args=(self._poller_stop,),
                                        name="frod-waiters-poll", daemon=True)
        self._poller.start()

    def _job_versions(self, job_ids: list[str]) -> dict[str, tuple[int, bool]]:
        return self.store.versions(job_ids)

    def stop(self) -> None:
        poller = getattr(self, "_poller", None)
        if poller is not None:
            self._poller_stop.set()
            poller.join(timeout=5)
            self._poller = None
        if self.supervisor is not None:
            self.supervisor.stop()
            self.supervisor = None
        if self.store is not None:
            self.store.close()

    def submit(self, document: Mapping[str, Any], engine: str, *, principal: str,
               idempotency_key: str | None = None,
               validated: mesher_core.Geometry | None = None) -> SubmitOutcome:
        fingerprint = fingerprint_request(document, engine)
        if idempotency_key is not None:
            existing = self._idempotent_match(principal, idempotency_key, fingerprint)
            if existing is not None:
                return SubmitOutcome(existing, created=False)
        job_id = new_job_id()
        folder = self.job_dir(job_id)
        geometry = document_json(document)
        try:
            # The geometry goes into the job store with the job: one commit (one fsync) makes
            # the submission durable. The job process gets it from the supervisor.
            job = self.store.insert(job_id=job_id, principal=principal, engine=engine,
                                    fingerprint=fingerprint, idempotency_key=idempotency_key,
                                    max_active=self.settings.max_active_jobs_per_key,
                                    geometry=geometry)
        except BaseException as exc:
            # Nothing of a refused submission stays behind (its folder would never be freed).
            shutil.rmtree(folder, ignore_errors=True)
            if is_storage_full(exc):
                raise StorageFull(no_room_reason(exc)) from exc
            raise
        if job is None:
            # Another request with the same key won the race.
            shutil.rmtree(folder, ignore_errors=True)
            existing = self._idempotent_match(principal, idempotency_key, fingerprint)
            if existing is None:
                raise RuntimeError("idempotency key vanished while resolving a conflict")
            return SubmitOutcome(existing, created=False)
        if validated is not None and len(geometry) <= _Supervisor.inline_geometry_bytes:
            self._validated.put(job_id, validated)
        if self.supervisor is not None:
            self.supervisor.wake()
        return SubmitOutcome(job, created=True)

    def _idempotent_match(self, principal: str, key: str, fingerprint: str) -> JobRecord | None:
        found = self.store.find_idempotent(principal, key)
        if found is None:
            return None
        job, stored = found
        if stored != fingerprint:
            raise IdempotencyConflict(job.id)
        return job

    def get(self, job_id: str, principal: str) -> JobRecord | None:
        return self.store.get(job_id, principal)

    def list_jobs(self, principal: str, *, limit: int, cursor: str | None = None,
                  status: str | None = None) -> JobPage:
        return self.store.list_jobs(principal, limit=limit, cursor=cursor, status=status)

    def cancel(self, job_id: str, principal: str) -> JobRecord | None:
        job = self.store.request_cancel(job_id, principal)
        if job is not None:
            self._notify(job_id)
            if self.supervisor is not None:
                self.supervisor.wake()
        return job

    def delete(self, job_id: str, principal: str) -> bool:
        job = self.store.get(job_id, principal)
        if job is None:
            return False
        if not job.terminal:
            raise JobNotFinished(job.status)
        self.store.delete(job_id)
        shutil.rmtree(self.job_dir(job_id), ignore_errors=True)
        return True

    def _read_result(self, job: JobRecord, name: str) -> bytes:
        return (self.job_dir(job.id) / job.result["files"][name]["file"]).read_bytes()

    def stats(self) -> QueueStats:
        return self.store.stats(self.settings.max_concurrent_jobs)

    def check_ready(self) -> dict[str, str]:
        checks = {}
        try:
            self.store.ping()
            checks["database"] = "ok"
        except Exception as exc:  # noqa: BLE001 - readiness reports, it does not raise
            checks["database"] = f"unavailable: {type(exc).__name__}"
        probe = self.data_dir / "jobs" / ".ready-probe"
        try:
            write_atomically(probe, b"ok")
            probe.unlink()
            checks["data_dir"] = "ok"
        except OSError as exc:
            checks["data_dir"] = f"not writable: {exc.strerror}"
        supervisor = self.supervisor
        if supervisor is None or not supervisor.thread_alive():
            checks["supervisor"] = "not running"
        else:
            checks["supervisor"] = "ok" if supervisor.warmed_up else "starting"
        return checks
