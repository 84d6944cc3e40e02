"""SQLite job store of the embedded backend (WAL mode: readers never wait for the writer).

One database file serves every process of the server (several uvicorn workers each run a
supervisor): claims happen in ``BEGIN IMMEDIATE`` transactions, so a job runs once, and the
concurrency limit counts running jobs across all processes. A running job holds a lease that its
supervisor renews; a job whose lease ran out lost its supervisor and is recovered.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping

from ..problems import problem_body
from ._base import (DURATION_BUCKETS, JOB_STATUSES, JobPage, JobRecord, QueueStats,
                    TooManyActiveJobs, decode_cursor, encode_cursor)

__all__ = ["JobStore"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq              INTEGER PRIMARY KEY AUTOINCREMENT,
    id               TEXT    NOT NULL UNIQUE,
    principal        TEXT    NOT NULL,
    engine           TEXT    NOT NULL,
    status           TEXT    NOT NULL,
    idempotency_key  TEXT,
    fingerprint      TEXT    NOT NULL,
    created          REAL    NOT NULL,
    started          REAL,
    finished         REAL,
    attempts         INTEGER NOT NULL DEFAULT 0,
    interruptions    INTEGER NOT NULL DEFAULT 0,
    owner            TEXT,
    lease_expires    REAL,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    progress         TEXT    NOT NULL DEFAULT '{}',
    error            TEXT,
    result           TEXT,
    version          INTEGER NOT NULL DEFAULT 1
);
CREATE UNIQUE INDEX IF NOT EXISTS jobs_idempotency
    ON jobs (principal, idempotency_key) WHERE idempotency_key IS NOT NULL;
CREATE INDEX IF NOT EXISTS jobs_by_status ON jobs (status, seq);
CREATE INDEX IF NOT EXISTS jobs_by_principal ON jobs (principal, seq);
CREATE INDEX IF NOT EXISTS jobs_active_by_principal ON jobs (principal, status);
CREATE TABLE IF NOT EXISTS geometries (
    job_id   TEXT PRIMARY KEY,
    document BLOB NOT NULL
);
CREATE TABLE IF NOT EXISTS counters (
    name  TEXT PRIMARY KEY,
    value REAL NOT NULL
);
"""

_COLUMNS = ("seq, id, principal, engine, status, created, started, finished, attempts, "
            "progress, error, result, cancel_requested, version")


def _record(row: sqlite3.Row) -> JobRecord:
    return JobRecord(
        id=row["id"], principal=row["principal"], engine=row["engine"], status=row["status"],
        created=row["created"], started=row["started"], finished=row["finished"],
        attempts=row["attempts"], progress=json.loads(row["progress"]),
        error=json.loads(row["error"]) if row["error"] else None,
        result=json.loads(row["result"]) if row["result"] else None,
        cancel_requested=bool(row["cancel_requested"]), version=row["version"], seq=row["seq"])


class JobStore:
    """Job records in one SQLite file; safe to share between threads and processes.

    Parameters
    ----------
    path : Path
        The database file (created if missing).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._local = threading.local()
        self._connection().executescript(_SCHEMA)

    # Connections ------------------------------------------------------------------------------
    def _connection(self) -> sqlite3.Connection:
        db = getattr(self._local, "db", None)
        if db is None:
            # Autocommit mode: transactions are opened explicitly where they matter.
            db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None,
                                 check_same_thread=False)
            self._local.synchronous = "FULL"
            db.row_factory = sqlite3.Row
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=FULL")
            db.execute("PRAGMA foreign_keys=ON")
            self._local.db = db
        return db

    @contextmanager
    def _transaction(self, *, durable: bool = True) -> Iterator[sqlite3.Connection]:
        """A write transaction. ``durable=False`` commits without waiting for the disk
        (``synchronous=NORMAL``: a crash of the process loses nothing, a power failure may lose
        the transaction); for writes whose loss only makes a job run again or look less far
        along (claims, leases, progress). Submissions, outcomes, cancellations and deletions
        stay durable (``synchronous=FULL``), and their fsync covers any earlier commit too."""
        db = self._connection()
        mode = "FULL" if durable else "NORMAL"
        if getattr(self._local, "synchronous", "FULL") != mode:
            db.execute(f"PRAGMA synchronous={mode}")
            self._local.synchronous = mode
        db.execute("BEGIN IMMEDIATE")
        try:
            yield db
            db.execute("COMMIT")
        except BaseException:
            # SQLite may have rolled back by itself (a full disk does that).
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise

    def close(self) -> None:
        """Close this thread's connection."""
        db = getattr(self._local, "db", None)
        if db is not None:
            db.close()
            self._local.db = None

    # Reads ------------------------------------------------------------------------------------
    def get(self, job_id: str, principal: str | None = None) -> JobRecord | None:
        """The job, or None; with ``principal``, only if it belongs to it."""
        sql = f"SELECT {_COLUMNS} FROM jobs WHERE id = ?"
        args: list[Any] = [job_id]
        if principal is not None:
            sql += " AND principal = ?"
            args.append(principal)
        row = self._connection().execute(sql, args).fetchone()
        return _record(row) if row else None

    def versions(self, job_ids: list[str]) -> dict[str, tuple[int, bool]]:
        """``{id: (version, finished)}`` of those of ``job_ids`` that exist."""
        found: dict[str, tuple[int, bool]] = {}
        for start in range(0, len(job_ids), 500):
            chunk = job_ids[start:start + 500]
            rows = self._connection().execute(
                f"SELECT id, version, status FROM jobs WHERE id IN "
                f"({','.join('?' * len(chunk))})", chunk).fetchall()
            for row in rows:
                found[row["id"]] = (row["version"],
                                    row["status"] in ("succeeded", "failed", "canceled"))
        return found

    def has_queued(self) -> bool:
        """Whether any job waits to be claimed."""
        return self._connection().execute(
            "SELECT 1 FROM jobs WHERE status = 'queued' LIMIT 1").fetchone() is not None

    def list_jobs(self, principal: str, *, limit: int, cursor: str | None,
                  status: str | None) -> JobPage:
        """A page of jobs, newest first (keyset pagination on the insertion order)."""
        sql = f"SELECT {_COLUMNS} FROM jobs WHERE principal = ?"
        args: list[Any] = [principal]
        if cursor:
            sql += " AND seq < ?"
            args.append(decode_cursor(cursor))
        if status:
            sql += " AND status = ?"
            args.append(status)
        sql += " ORDER BY seq DESC LIMIT ?"
        args.append(limit + 1)
        rows = self._connection().execute(sql, args).fetchall()
        items = tuple(_record(r) for r in rows[:limit])
        next_cursor = encode_cursor(items[-1].seq) if len(rows) > limit else None
        return JobPage(items=items, next_cursor=next_cursor)

    def find_idempotent(self, principal: str, key: str) -> tuple[JobRecord, str] | None:
        """The job submitted with this idempotency key, and its request fingerprint."""
        row = self._connection().execute(
            f"SELECT {_COLUMNS}, fingerprint FROM jobs WHERE principal = ? AND "
            "idempotency_key = ?", (principal, key)).fetchone()
        return (_record(row), row["fingerprint"]) if row else None

    def owned_running(self, owner: str) -> list[tuple[str, int, bool]]:
        """``(id, attempts, cancel_requested)`` of the jobs this supervisor runs."""
        rows = self._connection().execute(
            "SELECT id, attempts, cancel_requested FROM jobs WHERE status = 'running' "
            "AND owner = ?", (owner,)).fetchall()
        return [(r["id"], r["attempts"], bool(r["cancel_requested"])) for r in rows]

    def stats(self, running_slots: int) -> QueueStats:
        """Counts by status now, and the cumulative counters of finished jobs."""
        db = self._connection()
        by_status = dict.fromkeys(JOB_STATUSES, 0)
        for row in db.execute("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status"):
            by_status[row["status"]] = row["n"]
        counters = {r["name"]: r["value"] for r in db.execute("SELECT name, value FROM counters")}
        finished = {s: int(counters.get(f"finished:{s}", 0))
                    for s in ("succeeded", "failed", "canceled")}
        buckets = tuple((le, int(counters.get(f"duration_le:{le}", 0)))
                        for le in DURATION_BUCKETS)
        return QueueStats(by_status=by_status, finished_total=finished,
                          duration_buckets=buckets,
                          duration_count=int(counters.get("duration_count", 0)),
                          duration_sum=float(counters.get("duration_sum", 0.0)),
                          running_slots=running_slots)

    def ping(self) -> None:
        """Raise if the database cannot take a write transaction."""
        with self._transaction() as db:
            db.execute("SELECT 1")

    # Writes -----------------------------------------------------------------------------------
    def insert(self, *, job_id: str, principal: str, engine: str, fingerprint: str,
               idempotency_key: str | None, max_active: int | None = None,
               geometry: bytes | None = None) -> JobRecord | None:
        """Add a queued job; None if the idempotency key is already taken.

        ``geometry`` (the document's JSON) is stored with the job in the same transaction, so
        one commit makes the submission durable (see :meth:`geometry`).

        Raises
        ------
        TooManyActiveJobs
            ``principal`` already has ``max_active`` jobs queued or running (counted in the
            same transaction as the insertion, so concurrent submissions cannot overshoot).
        """
        try:
            with self._transaction() as db:
                if max_active is not None:
                    active = db.execute(
                        "SELECT COUNT(*) FROM jobs WHERE principal = ? AND status IN "
                        "('queued', 'running')", (principal,)).fetchone()[0]
                    if active >= max_active:
                        raise TooManyActiveJobs(max_active, active)
                db.execute(
                    "INSERT INTO jobs (id, principal, engine, status, idempotency_key, "
                    "fingerprint, created) VALUES (?, ?, ?, 'queued', ?, ?, ?)",
                    (job_id, principal, engine, idempotency_key, fingerprint, time.time()))
                if geometry is not None:
                    db.execute("INSERT OR REPLACE INTO geometries (job_id, document) "
                               "VALUES (?, ?)", (job_id, geometry))
        except sqlite3.IntegrityError:
            if idempotency_key is None:
                raise
            return None
        return self.get(job_id)

    def claim(self, owner: str, *, capacity: int, global_limit: int,
              lease_s: float) -> list[tuple[str, str, int]]:
        """Start up to ``capacity`` queued jobs, oldest first, within the global limit.

        Returns ``(id, engine, attempts)`` of each claimed job, now running under ``owner``.
        """
        if capacity <= 0:
            return []
        now = time.time()
        with self._transaction(durable=False) as db:
            running = db.execute(
                "SELECT COUNT(*) FROM jobs WHERE status = 'running'").fetchone()[0]
            room = min(capacity, global_limit - running)
            if room <= 0:
                return []
            rows = db.execute(
                "SELECT id, engine, attempts FROM jobs WHERE status = 'queued' "
                "ORDER BY seq LIMIT ?", (room,)).fetchall()
            claimed = []
            for row in rows:
                db.execute(
                    "UPDATE jobs SET status = 'running', owner = ?, lease_expires = ?, "
                    "started = ?, attempts = attempts + 1, progress = ?, "
                    "version = version + 1 WHERE id = ?",
                    (owner, now + lease_s, now, json.dumps({"stage": "starting"}), row["id"]))
                claimed.append((row["id"], row["engine"], row["attempts"] + 1))
        return claimed

    def renew_leases(self, owner: str, lease_s: float) -> None:
        """Extend the leases of every job ``owner`` runs."""
        with self._transaction(durable=False) as db:
            db.execute("UPDATE jobs SET lease_expires = ? WHERE status = 'running' AND owner = ?",
                       (time.time() + lease_s, owner))

    def update_progress(self, job_id: str, owner: str, attempt: int,
                        progress: Mapping[str, Any]) -> None:
        """Record the progress of a running job (ignored if the job is no longer ours)."""
        with self._transaction(durable=False) as db:
            db.execute(
                "UPDATE jobs SET progress = ?, version = version + 1 WHERE id = ? AND "
                "status = 'running' AND owner = ? AND attempts = ?",
                (json.dumps(dict(progress)), job_id, owner, attempt))

    def finish(self, job_id: str, status: str, *, owner: str | None, attempt: int | None,
               error: Mapping[str, Any] | None = None,
               result: Mapping[str, Any] | None = None,
               progress: Mapping[str, Any] | None = None) -> bool:
        """Move a job to a final status and count it; False if it was not ours to finish.

        With ``owner`` and ``attempt`` the job must be that run of that supervisor; without them
        it must be queued (cancelling before it started).
        """
        with self._transaction() as db:
            if owner is None:
                row = db.execute("SELECT started, progress FROM jobs WHERE id = ? AND "
                                 "status = 'queued'", (job_id,)).fetchone()
            else:
                row = db.execute("SELECT started, progress FROM jobs WHERE id = ? AND "
                                 "status = 'running' AND owner = ? AND attempts = ?",
                                 (job_id, owner, attempt)).fetchone()
            if row is None:
                return False
            self._finish_row(db, job_id, row, status, error=error, result=result,
                             progress=progress)
        return True

    def _finish_row(self, db: sqlite3.Connection, job_id: str, row: sqlite3.Row, status: str, *,
                    error: Mapping[str, Any] | None, result: Mapping[str, Any] | None,
                    progress: Mapping[str, Any] | None) -> None:
        now = time.time()
        final_progress = dict(json.loads(row["progress"]))
        final_progress.update(progress or {})
        final_progress["stage"] = status
        db.execute(
            "UPDATE jobs SET status = ?, finished = ?, owner = NULL, lease_expires = NULL, "
            "error = ?, result = ?, progress = ?, version = version + 1 WHERE id = ?",
            (status, now, json.dumps(error) if error else None,
             json.dumps(result) if result else None, json.dumps(final_progress), job_id))
        self._count_finished(db, status, now - row["started"] if row["started"] else None)

    @staticmethod
    def _count_finished(db: sqlite3.Connection, status: str, duration: float | None) -> None:
        amounts: list[tuple[str, float]] = [(f"finished:{status}", 1)]
        if duration is not None:
            amounts += [("duration_count", 1), ("duration_sum", duration)]
            amounts += [(f"duration_le:{le}", 1) for le in DURATION_BUCKETS if duration <= le]
        # One statement for every counter: a fast job touches all 13 histogram buckets.
        db.executemany("INSERT INTO counters (name, value) VALUES (?, ?) ON CONFLICT(name) "
                       "DO UPDATE SET value = value + excluded.value", amounts)

    def request_cancel(self, job_id: str, principal: str) -> JobRecord | None:
        """Cancel a queued job at once, or flag a running one for its supervisor."""
        job = self.get(job_id, principal)
        if job is None or job.terminal:
            return job
        if job.status == "queued" and self.finish(job_id, "canceled", owner=None, attempt=None):
            return self.get(job_id)
        with self._transaction() as db:
            db.execute("UPDATE jobs SET cancel_requested = 1, version = version + 1 "
                       "WHERE id = ? AND status = 'running' AND cancel_requested = 0", (job_id,))
        return self.get(job_id)

    def delete(self, job_id: str) -> None:
        """Remove a finished job's record."""
        with self._transaction() as db:
            deleted = db.execute("DELETE FROM jobs WHERE id = ? AND status IN "
                                 "('succeeded', 'failed', 'canceled')", (job_id,)).rowcount
            if deleted:
                db.execute("DELETE FROM geometries WHERE job_id = ?", (job_id,))

    def geometry(self, job_id: str) -> bytes | None:
        """The geometry JSON stored with the job (None for jobs stored without one)."""
        row = self._connection().execute(
            "SELECT document FROM geometries WHERE job_id = ?", (job_id,)).fetchone()
        return bytes(row[0]) if row else None

    def requeue_owned(self, owner: str) -> list[str]:
        """Give the jobs of a stopping supervisor back to the queue, without penalty."""
        with self._transaction() as db:
            ids = [r["id"] for r in db.execute(
                "SELECT id FROM jobs WHERE status = 'running' AND owner = ?", (owner,))]
            db.execute(
                "UPDATE jobs SET status = 'queued', owner = NULL, lease_expires = NULL, "
                "started = NULL, attempts = MAX(attempts - 1, 0), progress = '{}', "
                "version = version + 1 WHERE status = 'running' AND owner = ?", (owner,))
        return ids

    def recover_interrupted(self, is_dead: Any) -> tuple[list[str], list[str]]:
        """Recover running jobs whose supervisor is gone.

        A job is orphaned when its lease ran out, or when ``is_dead(owner)`` says its owner
        process no longer exists. It is queued again the first time this happens to it and
        failed the second time (a job that keeps taking its server down must not loop).

        Returns the ids requeued and the ids failed.
        """
        now = time.time()
        requeued, failed = [], []
        with self._transaction() as db:
            rows = db.execute("SELECT id, owner, lease_expires, interruptions, cancel_requested, "
                              "started, progress FROM jobs WHERE status = 'running'").fetchall()
            for row in rows:
                if not (row["lease_expires"] is None or row["lease_expires"] < now
                        or is_dead(row["owner"])):
                    continue
                if row["cancel_requested"]:
                    self._finish_row(db, row["id"], row, "canceled", error=None, result=None,
                                     progress=None)
                elif row["interruptions"] < 1:
                    db.execute(
                        "UPDATE jobs SET status = 'queued', owner = NULL, lease_expires = NULL, "
                        "started = NULL, interruptions = interruptions + 1, progress = '{}', "
                        "cancel_requested = 0, version = version + 1 WHERE id = ?", (row["id"],))
                    requeued.append(row["id"])
                else:
                    self._finish_row(db, row["id"], row, "failed", result=None, progress=None,
                                     error=problem_body(
                                         500, "job-interrupted",
                                         "The server running this job stopped twice while it "
                                         "ran; it is not tried again.",
                                         title="Job interrupted"))
                    failed.append(row["id"])
        return requeued, failed
