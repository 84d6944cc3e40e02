"""The job queue interface shared by the embedded and the RQ backends."""

from __future__ import annotations

import abc
import asyncio
import base64
import binascii
import contextlib
import errno
import hashlib
import json
import os
import secrets
import sqlite3
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, AsyncIterator, Callable, Literal, Mapping, Sequence

import anyio
import mesher_core
import orjson

from ..settings import Settings
from ._results import mesh_report, unpack_mesh

__all__ = [
    "document_json",
    "DURATION_BUCKETS",
    "JOB_STATUSES",
    "TERMINAL_STATUSES",
    "IdempotencyConflict",
    "JobNotFinished",
    "JobPage",
    "JobQueue",
    "JobRecord",
    "QueueStats",
    "QueueUnavailable",
    "ResultCorrupted",
    "StorageFull",
    "SubmitOutcome",
    "TooManyActiveJobs",
    "decode_cursor",
    "encode_cursor",
    "file_signature",
    "fingerprint_request",
    "is_storage_full",
    "new_job_id",
    "no_room_reason",
    "write_atomically",
]

JobStatus = Literal["queued", "running", "succeeded", "failed", "canceled"]
JOB_STATUSES: tuple[str, ...] = ("queued", "running", "succeeded", "failed", "canceled")
TERMINAL_STATUSES = frozenset({"succeeded", "failed", "canceled"})
#: Upper bounds (seconds) of the job duration histogram, Prometheus style (cumulative).
DURATION_BUCKETS: tuple[float, ...] = (0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0,
                                       900.0)


class IdempotencyConflict(Exception):
    """An ``Idempotency-Key`` was reused with a different request."""

    def __init__(self, job_id: str) -> None:
        super().__init__(job_id)
        self.job_id = job_id


class JobNotFinished(Exception):
    """The operation needs a finished job (or a succeeded one) and this one is not."""

    def __init__(self, status: str) -> None:
        super().__init__(status)
        self.status = status


class ResultCorrupted(Exception):
    """A stored result does not match the checksum recorded when it was written."""


class TooManyActiveJobs(Exception):
    """The principal already has ``limit`` jobs queued or running (``max_active_jobs_per_key``).

    ``retry_after_s`` is a hint of when to try again.
    """

    def __init__(self, limit: int, active: int, retry_after_s: int = 2) -> None:
        super().__init__(f"{active} active jobs, limit {limit}")
        self.limit = limit
        self.active = active
        self.retry_after_s = retry_after_s


class QueueUnavailable(Exception):
    """The job store cannot be reached (Redis down); the operation may work if retried."""


class StorageFull(Exception):
    """The data folder (or Redis' memory) has no room: nothing of the operation was kept."""


#: ``errno`` values meaning "no room left" (a full disk, an exhausted quota).
_NO_ROOM = frozenset({errno.ENOSPC, errno.EDQUOT})


def is_storage_full(exc: BaseException) -> bool:
    """Whether ``exc`` says the disk (or quota) is full: an ``OSError`` with ENOSPC or EDQUOT,
    or SQLite's "database or disk is full"."""
    if isinstance(exc, OSError):
        return exc.errno in _NO_ROOM
    if isinstance(exc, sqlite3.OperationalError):
        return "full" in str(exc)
    return False


def no_room_reason(exc: BaseException) -> str:
    """What a :func:`is_storage_full` error says, without the file names it may carry."""
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc)


@dataclass(frozen=True)
class JobRecord:
    """One job as the store knows it.

    ``version`` grows by one at every change of the record, so it is an entity tag and the
    cursor of the event stream. Times are seconds since the epoch.
    """

    id: str
    principal: str
    engine: str
    status: str
    created: float
    started: float | None = None
    finished: float | None = None
    attempts: int = 0
    progress: Mapping[str, Any] = field(default_factory=dict)
    error: Mapping[str, Any] | None = None
    result: Mapping[str, Any] | None = None
    cancel_requested: bool = False
    version: int = 1
    seq: int = 0

    @property
    def terminal(self) -> bool:
        """Whether the job has finished (succeeded, failed or canceled)."""
        return self.status in TERMINAL_STATUSES


@dataclass(frozen=True)
class SubmitOutcome:
    """What :meth:`JobQueue.submit` did: the job, and whether it was created by this call."""

    job: JobRecord
    created: bool


@dataclass(frozen=True)
class JobPage:
    """A page of jobs, newest first, and the opaque cursor of the next page (None at the end)."""

    items: tuple[JobRecord, ...]
    next_cursor: str | None


@dataclass(frozen=True)
class QueueStats:
    """Figures for ``/metrics``.

    ``by_status`` counts the jobs the store holds now; ``finished_total`` counts every job that
    ever finished (by final status) and the histogram covers their run time, so both only grow.
    """

    by_status: Mapping[str, int]
    finished_total: Mapping[str, int]
    duration_buckets: tuple[tuple[float, int], ...]
    duration_count: int
    duration_sum: float
    running_slots: int


def new_job_id() -> str:
    """An unguessable job id: 128 random bits, URL safe (22 characters)."""
    return secrets.token_urlsafe(16)


def encode_cursor(seq: int) -> str:
    """Opaque pagination cursor for the position after job number ``seq``."""
    return base64.urlsafe_b64encode(f"seq:{seq}".encode()).decode().rstrip("=")


def decode_cursor(cursor: str) -> int:
    """The job number of a cursor from :func:`encode_cursor`; ValueError if it is not one."""
    try:
        text = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4)).decode()
        prefix, _, value = text.partition(":")
        if prefix != "seq" or not value.isdigit():
            raise ValueError
        return int(value)
    except (ValueError, binascii.Error, UnicodeDecodeError):
        raise ValueError(f"invalid cursor {cursor!r}") from None


def document_json(document: Mapping[str, Any], *, sort_keys: bool = False) -> bytes:
    """Compact UTF-8 JSON of a parsed document (orjson: ten times faster than ``json``).

    Integers beyond 64 bits, which orjson refuses and a geometry may hold as coordinates, go
    through :mod:`json` instead.
    """
    try:
        return orjson.dumps(document, option=orjson.OPT_SORT_KEYS if sort_keys else 0)
    except orjson.JSONEncodeError:
        return json.dumps(document, sort_keys=sort_keys, separators=(",", ":"),
                          ensure_ascii=False, allow_nan=False).encode("utf-8")


def fingerprint_request(document: Mapping[str, Any], engine: str) -> str:
    """Checksum identifying a submission, insensitive to JSON formatting and key order."""
    canonical = document_json({"engine": engine, "geometry": document}, sort_keys=True)
    return hashlib.sha256(canonical).hexdigest()


@contextlib.contextmanager
def _temporary_beside(path: Path):
    """A new temporary file in ``path``'s folder, as ``(fd, name)``: the caller writes it and
    moves it into place; if anything fails first, it is removed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        yield fd, tmp
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_atomically(path: Path, data: bytes, *, durable: bool = True) -> str:
    """Write ``data`` to ``path`` so readers see the old file or the new one, never a part.

    ``durable=False`` skips the fsync: for files that can be made again from durable ones (a
    power failure may then leave them empty or damaged, which their checksum tells).
    Returns the SHA-256 of ``data``.
    """
    with _temporary_beside(path) as (fd, tmp):
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            if durable:
                os.fsync(handle.fileno())
        os.replace(tmp, path)
    return hashlib.sha256(data).hexdigest()


def _sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class _VerifiedDigests:
    """SHA-256 digests of result files this process has read, by path, with the ``stat``
    signature each had then.

    Every download checks its file against the checksum recorded for it; a file downloaded
    again (another format's page, a front end reloading the mesh) is not hashed again while it
    is unchanged: 2.0 -> 1.6 ms of server CPU per repeated MSH download of naca0012-euler. The
    first download of each file still hashes it. A file is hashed again
    whenever its inode, size, modification or change time differs from when it was hashed: a
    file replaced (every writer here renames a new file over it) or written to in place
    changes its change time, which no one but the kernel sets. A new server process starts
    with nothing remembered, so files damaged while it was down are always hashed.
    """

    def __init__(self, limit: int = 4096) -> None:
        self._limit = limit
        self._known: dict[str, tuple[tuple[int, int, int, int], str]] = {}
        self._lock = threading.Lock()

    def sha256(self, path: Path) -> str:
        """The SHA-256 of the file at ``path`` (FileNotFoundError if there is none)."""
        signature = file_signature(path)
        with self._lock:
            known = self._known.get(str(path))
        if known is not None and known[0] == signature:
            return known[1]
        digest = _sha256_of(path)
        if file_signature(path) == signature:  # not replaced while it was being read
            self.remember(path, signature, digest)
        return digest

    def remember(self, path: Path, signature: Sequence[int], digest: str) -> None:
        """Keep ``digest`` for the file at ``path`` while its signature is ``signature``.

        Also for a file this process did not hash itself: the job process that wrote it
        hashed the bytes it wrote and read the file's signature after renaming it into place.
        The same rule then holds as for a file hashed here: any change since, in place or by a
        rename, changes the signature, and the file is hashed again. So a freshly finished
        job's first download is not hashed (0.6 ms of server CPU for naca0012-euler's MSH
        4.1)."""
        with self._lock:
            if len(self._known) >= self._limit:
                self._known.pop(next(iter(self._known)))
            self._known[str(path)] = (tuple(signature), digest)


def file_signature(path: Path) -> tuple[int, int, int, int]:
    """What tells whether a file changed: its inode, size, modification and change times."""
    status = os.stat(path)
    return (status.st_ino, status.st_size, status.st_mtime_ns, status.st_ctime_ns)


def _matches_checksum_file(path: Path, checksum_file: Path, digests: _VerifiedDigests) -> bool:
    """Whether ``path`` exists and its SHA-256 is the one ``checksum_file`` holds."""
    try:
        expected = checksum_file.read_text(encoding="ascii").strip()
        return bool(expected) and digests.sha256(path) == expected
    except (FileNotFoundError, UnicodeDecodeError):
        return False


def _write_with_checksum(write: Callable[[Any], None], target: Path,
                         checksum_file: Path) -> None:
    """Write ``target`` atomically with ``write(handle)``, then its checksum beside it."""
    with _temporary_beside(target) as (fd, tmp):
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        # The checksum goes first: a reader that sees it before the new file finds a mismatch
        # and waits for this conversion, never the other way round.
        write_atomically(checksum_file, _sha256_of(Path(tmp)).encode("ascii"))
        os.replace(tmp, target)


class _Waiter:
    """One coroutine waiting for news of a job (see :meth:`JobQueue._pause`)."""

    __slots__ = ("loop", "event", "only_ends", "seen_version", "record")

    def __init__(self, loop: asyncio.AbstractEventLoop, only_ends: bool,
                 seen_version: int | None) -> None:
        self.loop = loop
        self.event = asyncio.Event()
        self.only_ends = only_ends
        self.seen_version = seen_version
        self.record: JobRecord | None = None


def _owned(job: JobRecord | None, principal: str) -> JobRecord | None:
    """``job`` if it belongs to ``principal`` (what :meth:`JobQueue.get` would return)."""
    return job if job is not None and job.principal == principal else None


class JobQueue(abc.ABC):
    """Stores meshing jobs and runs them.

    Implementations: :class:`service.queue.EmbeddedJobQueue` (SQLite and supervised processes
    inside the server) and :class:`service.queue.RQJobQueue` (Redis and RQ workers). Every
    method that takes a ``principal`` only sees that principal's jobs: another principal's job
    is reported as missing.
    """

    #: Seconds between two looks at a job while waiting for it to change. Changes made in this
    #: process (see :meth:`_notify`) wake the waiters at once; polling catches the others.
    poll_interval_s = 0.1

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._convert_lock = threading.Lock()
        self._digests = _VerifiedDigests()
        self._waiters: dict[str, set[_Waiter]] = {}
        self._waiters_lock = threading.Lock()
        self._open_streams = 0
        self._streams_lock = threading.Lock()

    def _notify(self, job_id: str, *, ended: bool | None = None,
                record: JobRecord | None = None) -> None:
        """Wake whoever waits for a change of this job (callable from any thread).

        ``ended`` says whether the change ended the job (False: progress or a start, which
        waiters for the end need not look at; None: cannot tell). ``record``: the job as it is
        now, handed to the waiters so they need not read it again.
        """
        with self._waiters_lock:
            waiters = list(self._waiters.get(job_id, ()))
        for waiter in waiters:
            if waiter.only_ends and ended is False:
                continue
            self._wake(waiter, record)

    @staticmethod
    def _wake(waiter: "_Waiter", record: JobRecord | None = None) -> None:
        def wake() -> None:
            if record is not None and (waiter.record is None
                                       or record.version >= waiter.record.version):
                waiter.record = record
            waiter.event.set()

        try:
            waiter.loop.call_soon_threadsafe(wake)
        except RuntimeError:
            pass  # that loop has closed: nobody is waiting there any more

    #: Seconds between two looks of the shared poller (see :meth:`_poll_waiters`); None: no
    #: shared poller, every waiter looks for itself every :attr:`poll_interval_s`.
    shared_poll_interval_s: float | None = None
    #: With the shared poller, how long a waiter sleeps at most before it looks by itself.
    fallback_poll_s = 5.0

    async def _pause(self, job_id: str, *, only_ends: bool = False,
                     seen_version: int | None = None) -> JobRecord | None:
        """Sleep until :meth:`_notify` says the job changed (with ``only_ends``: in a way that
        may have ended it), or one poll interval; the job as the notification had it, if it
        came with it (None: read it again).

        With ``seen_version`` (the version the caller last read) and a shared poller, the
        poller looks for changes made by other processes for every waiter at once, so the
        waiter itself only looks again after :attr:`fallback_poll_s`.
        """
        waiter = _Waiter(asyncio.get_running_loop(), only_ends, seen_version)
        shared = self.shared_poll_interval_s is not None and seen_version is not None
        with self._waiters_lock:
            self._waiters.setdefault(job_id, set()).add(waiter)
        try:
            with anyio.move_on_after(self.fallback_poll_s if shared else self.poll_interval_s):
                await waiter.event.wait()
        finally:
            with self._waiters_lock:
                entries = self._waiters.get(job_id)
                if entries is not None:
                    entries.discard(waiter)
                    if not entries:
                        del self._waiters[job_id]
        return waiter.record

    def _job_versions(self, job_ids: list[str]) -> dict[str, tuple[int, bool]]:
        """``{id: (version, terminal)}`` of the jobs that exist (for the shared poller)."""
        raise NotImplementedError

    def _poll_waiters(self, stop: threading.Event) -> None:
        """The shared poller: every :attr:`shared_poll_interval_s`, one look at the versions of
        every job somebody waits for, and a wake-up for each waiter whose job changed since it
        last looked (or vanished). Changes made in this process wake waiters at once through
        :meth:`_notify`; this catches those made by other server processes sharing the store."""
        while not stop.wait(self.shared_poll_interval_s):
            with self._waiters_lock:
                waiting = {job_id: [w for w in entries if w.seen_version is not None]
                           for job_id, entries in self._waiters.items()}
            waiting = {job_id: entries for job_id, entries in waiting.items() if entries}
            if not waiting:
                continue
            try:
                versions = self._job_versions(list(waiting))
            except Exception:  # noqa: BLE001 - the waiters' own fallback polls still work
                continue
            for job_id, entries in waiting.items():
                current = versions.get(job_id)
                for waiter in entries:
                    if current is None:
                        self._wake(waiter)  # deleted
                    elif current[0] != waiter.seen_version and (current[1]
                                                                or not waiter.only_ends):
                        self._wake(waiter)

    # Life cycle -------------------------------------------------------------------------------
    @abc.abstractmethod
    def start(self) -> None:
        """Open the store and start running jobs."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop running jobs (in-flight ones go back to the queue) and close the store."""

    # Jobs -------------------------------------------------------------------------------------
    @abc.abstractmethod
    def submit(self, document: Mapping[str, Any], engine: str, *, principal: str,
               idempotency_key: str | None = None,
               validated: mesher_core.Geometry | None = None) -> SubmitOutcome:
        """Queue a validated geometry document for meshing with ``engine``.

        ``validated`` is what :func:`mesher_core.load_geometry` made of ``document``, when the
        caller has it: a backend may hand it to the job process instead of the document, which
        spares the job parsing and validating it again.

        Raises
        ------
        IdempotencyConflict
            ``idempotency_key`` was already used by this principal for another request.
        """

    @abc.abstractmethod
    def get(self, job_id: str, principal: str) -> JobRecord | None:
        """The job, or None when it does not exist (for this principal)."""

    @abc.abstractmethod
    def list_jobs(self, principal: str, *, limit: int, cursor: str | None = None,
                  status: str | None = None) -> JobPage:
        """A page of the principal's jobs, newest first.

        Raises
        ------
        ValueError
            ``cursor`` is not one this queue handed out.
        """

    @abc.abstractmethod
    def cancel(self, job_id: str, principal: str) -> JobRecord | None:
        """Cancel a queued job at once, or ask a running one to stop; None if there is no job."""

    @abc.abstractmethod
    def delete(self, job_id: str, principal: str) -> bool:
        """Delete a finished job and its files; False if there is no job.

        Raises
        ------
        JobNotFinished
            The job is queued or running (cancel it first).
        """

    @abc.abstractmethod
    def stats(self) -> QueueStats:
        """Figures for the metrics endpoint."""

    @abc.abstractmethod
    def check_ready(self) -> dict[str, str]:
        """Readiness checks: name -> ``"ok"`` or a reason why not."""

    @abc.abstractmethod
    def _read_result(self, job: JobRecord, name: str) -> bytes:
        """Bytes of a stored result (``"mesh"`` or ``"report"``) of a succeeded job."""

    @abc.abstractmethod
    def _cache_dir(self, job_id: str) -> Path:
        """Local folder where converted meshes of the job are kept."""

    # Results ----------------------------------------------------------------------------------
    def _verified_result(self, job: JobRecord, name: str) -> bytes:
        if job.status != "succeeded" or not job.result:
            raise JobNotFinished(job.status)
        try:
            data = self._read_result(job, name)
        except FileNotFoundError:
            raise ResultCorrupted(f"the stored {name} of job {job.id} is missing") from None
        expected = job.result["files"][name]["sha256"]
        if hashlib.sha256(data).hexdigest() != expected:
            raise ResultCorrupted(f"the stored {name} of job {job.id} fails its checksum")
        return data

    def report(self, job: JobRecord) -> dict[str, Any]:
        """The quality report of a succeeded job.

        Measured from the stored mesh on first request and kept beside the converted formats
        (a job stored by an older version brought its own, verified against its checksum).

        Raises
        ------
        JobNotFinished
            The job has not succeeded.
        ResultCorrupted
            The stored mesh (or the job's own report) fails its checksum.
        StorageFull
            There is no room to keep the report; nothing partial is left.
        """
        if job.status != "succeeded" or not job.result:
            raise JobNotFinished(job.status)
        if "report" in job.result["files"]:
            return json.loads(self._verified_result(job, "report"))

        def measure(handle: Any) -> None:
            mesh = unpack_mesh(self._verified_result(job, "mesh"))
            report = mesh_report(mesh, job.result["summary"])
            handle.write(json.dumps(report, allow_nan=False, default=float).encode("utf-8"))

        return json.loads(self._derived_file(job, "report.json", measure).read_bytes())

    def mesh_file(self, job: JobRecord, fmt: str) -> Path:
        """A file holding the job's mesh in format ``fmt`` (a ``mesher_core.FORMATS`` key).

        Results are stored once in a compact canonical form; each format is written from it on
        first request and kept beside it with its checksum. A kept file that no longer matches
        its checksum is written again from the (verified) canonical form, so a damaged copy is
        never served.

        Raises
        ------
        JobNotFinished
            The job has not succeeded.
        ResultCorrupted
            The stored mesh fails its checksum.
        StorageFull
            There is no room to write the file; nothing partial is left.
        """
        if job.status != "succeeded" or not job.result:
            raise JobNotFinished(job.status)
        written_by_job = job.result["files"].get(f"format:{fmt}")
        if written_by_job is not None:
            # The job process wrote this format itself (without waiting for the disk: it can be
            # made again from the stored mesh). Served if it matches the checksum the job
            # recorded; otherwise it is written again from the verified mesh, as a cached one.
            target = self._cache_dir(job.id) / f"mesh.{fmt}"
            try:
                if self._digests.sha256(target) == written_by_job["sha256"]:
                    return target
            except FileNotFoundError:
                pass

        def convert(handle: Any) -> None:
            mesher_core.write_mesh(unpack_mesh(self._verified_result(job, "mesh")), handle, fmt)

        return self._derived_file(job, f"mesh.{fmt}", convert)

    def _derived_file(self, job: JobRecord, name: str, write: Callable[[Any], None]) -> Path:
        """The file ``name`` in the job's cache folder, made by ``write(handle)`` the first
        time (and again whenever the kept copy fails the checksum kept beside it)."""
        target = self._cache_dir(job.id) / name
        checksum_file = target.with_name(target.name + ".sha256")
        if _matches_checksum_file(target, checksum_file, self._digests):
            return target
        # One at a time: they are CPU bound, and two requests for the same file should not
        # both pay for it.
        with self._convert_lock:
            if _matches_checksum_file(target, checksum_file, self._digests):
                return target
            try:
                _write_with_checksum(write, target, checksum_file)
            except OSError as exc:
                if is_storage_full(exc):
                    raise StorageFull(no_room_reason(exc)) from exc
                raise
        return target

    # Event streams ----------------------------------------------------------------------------
    @property
    def open_event_streams(self) -> int:
        """How many :meth:`events` iterators are open now (a leak shows as a count that grows)."""
        with self._streams_lock:
            return self._open_streams

    def _count_stream(self, change: int) -> None:
        with self._streams_lock:
            self._open_streams += change

    # Waiting ----------------------------------------------------------------------------------
    async def wait_for_change(self, job_id: str, principal: str, version: int,
                              timeout: float) -> JobRecord | None:
        """The job once its version differs from ``version`` or ``timeout`` s have passed."""
        with anyio.move_on_after(timeout):
            job = None
            while True:
                if job is None or job.version == version:
                    job = await anyio.to_thread.run_sync(self.get, job_id, principal)
                if job is None or job.version != version:
                    return job
                job = _owned(await self._pause(job_id, seen_version=job.version), principal)
        return await anyio.to_thread.run_sync(self.get, job_id, principal)

    async def wait_until_finished(self, job_id: str, principal: str, timeout: float, *,
                                  current: JobRecord | None = None) -> JobRecord | None:
        """The job once it has finished or ``timeout`` s have passed (None if it vanished).

        ``current``: the job as the caller just read it, so it is not read again first.
        """
        with anyio.move_on_after(timeout):
            job = current
            while True:
                if job is None:
                    job = await anyio.to_thread.run_sync(self.get, job_id, principal)
                    if job is None:
                        return None
                if job.terminal:
                    return job
                job = _owned(await self._pause(job_id, only_ends=True,
                                               seen_version=job.version), principal)
        return await anyio.to_thread.run_sync(self.get, job_id, principal)

    async def events(self, job_id: str, principal: str, *, since_version: int = 0,
                     heartbeat_s: float = 15.0) -> AsyncIterator[JobRecord | None]:
        """Successive versions of the job, until it finishes or disappears.

        Yields the job each time its version changes (first at once when it is newer than
        ``since_version``), and None when ``heartbeat_s`` passed without a change so the
        caller can keep its connection alive. Ends after yielding a finished job, or as soon
        as the job no longer exists (deleted).
        """
        version = since_version
        self._count_stream(+1)
        try:
            while True:
                job = await self.wait_for_change(job_id, principal, version, heartbeat_s)
                if job is None:
                    return
                if job.version == version:
                    yield None
                    continue
                version = job.version
                yield job
                if job.terminal:
                    return
        finally:
            # Also reached when the client goes away: the server cancels the stream, or closes
            # the abandoned iterator.
            self._count_stream(-1)
