"""The RQ backend: job records and results in Redis, jobs run by RQ workers.

Nothing but Redis connects the HTTP servers and the workers: the geometry, the job record, its
progress and its result files all travel through it (keys under ``FROD_REDIS_NAMESPACE``). The
servers keep only a local cache of converted downloads.

An RQ worker (``frod worker``) forks a work horse per job, as RQ does; the horse supervises the
job's own process with the same :class:`~service.queue._process.JobProcess` as the embedded
backend, so cancellation (a flag in the job record, polled ten times a second), the time limit
and crash reporting behave the same. The horse holds a lease on the job while it runs; a server
whose janitor finds a lease run out (the worker died) queues the job again once, then fails it.
Concurrency is the number of worker processes.

Every state change is one Lua script, so it is atomic and guarded: a stale horse (its lease
taken over) can no longer change the job.
"""

from __future__ import annotations

import functools
import importlib
import itertools
import json
import logging
import multiprocessing
import os
import shutil
import signal
import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping, TypeVar

from redis import Redis
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import ResponseError
from redis.exceptions import TimeoutError as RedisTimeoutError
from rq import Queue, Worker, get_current_job
from rq.job import Job as RQJob
from rq.job import JobStatus

import mesher_core

from ..problems import problem_body
from ..settings import Settings
from ._base import (DURATION_BUCKETS, JOB_STATUSES, IdempotencyConflict, JobNotFinished, JobPage,
                    JobQueue, JobRecord, QueueStats, QueueUnavailable, ResultCorrupted,
                    StorageFull, SubmitOutcome, TooManyActiveJobs, decode_cursor, document_json,
                    encode_cursor, fingerprint_request, is_storage_full, new_job_id, no_room_reason)
from ._process import JobProcess, wait_any

__all__ = ["RQJobQueue", "perform_job", "run_rq_worker"]

_log = logging.getLogger("service.queue.rq")

LEASE_S = 3.0  # renewed every tick (0.1 s) by the horse
TICK_S = 0.1
PROGRESS_INTERVAL_S = 0.2
#: Extra seconds RQ grants a job beyond the service's own limit (ours fires first).
RQ_TIMEOUT_MARGIN_S = 30


# ------------------------------------------------------------------------------------------------
# Lua scripts. ARGV[1] is always the key prefix ("<namespace>:").
# ------------------------------------------------------------------------------------------------
_FINISH_BODY = """
local function finish(p, id, status, now, error_json, result_json, progress_json, buckets)
  local k = p .. 'job:' .. id
  local old = redis.call('HGET', k, 'status')
  redis.call('SREM', p .. 'active:' .. redis.call('HGET', k, 'principal'), id)
  local started = tonumber(redis.call('HGET', k, 'started'))
  redis.call('HSET', k, 'status', status, 'finished', now, 'owner', '', 'lease_expires', '',
             'error', error_json, 'result', result_json, 'progress', progress_json)
  redis.call('HINCRBY', k, 'version', 1)
  redis.call('SMOVE', p .. 'status:' .. old, p .. 'status:' .. status, id)
  redis.call('HINCRBY', p .. 'counters', 'finished:' .. status, 1)
  if started then
    local duration = tonumber(now) - started
    redis.call('HINCRBY', p .. 'counters', 'duration_count', 1)
    redis.call('HINCRBYFLOAT', p .. 'counters', 'duration_sum', duration)
    for le in string.gmatch(buckets, '[^,]+') do
      if duration <= tonumber(le) then
        redis.call('HINCRBY', p .. 'counters', 'duration_le:' .. le, 1)
      end
    end
  end
  redis.call('PUBLISH', p .. 'ended', id)
end
"""

# ARGV: prefix, id, principal, engine, fingerprint, idempotency key ('' for none), now, geometry,
#       most active jobs of the principal (0 for no limit)
#   -> {1, id} created, {0, existing id} idempotent replay, {-1, active count} over the limit
_SUBMIT = """
local p, id, principal = ARGV[1], ARGV[2], ARGV[3]
local idem = ARGV[6]
if idem ~= '' then
  local existing = redis.call('GET', p .. 'idem:' .. principal .. ':' .. idem)
  if existing then return {0, existing} end
end
local limit = tonumber(ARGV[9])
if limit > 0 then
  local active = redis.call('SCARD', p .. 'active:' .. principal)
  if active >= limit then return {-1, tostring(active)} end
end
if idem ~= '' then
  redis.call('SET', p .. 'idem:' .. principal .. ':' .. idem, id)
end
local seq = redis.call('INCR', p .. 'seq')
redis.call('HSET', p .. 'job:' .. id, 'id', id, 'principal', principal, 'engine', ARGV[4],
           'fingerprint', ARGV[5], 'idempotency_key', idem, 'status', 'queued',
           'created', ARGV[7], 'started', '', 'finished', '', 'attempts', 0,
           'interruptions', 0, 'owner', '', 'lease_expires', '', 'cancel_requested', 0,
           'progress', '{}', 'error', '', 'result', '', 'version', 1, 'seq', seq)
redis.call('SET', p .. 'geometry:' .. id, ARGV[8])
redis.call('ZADD', p .. 'jobs:' .. principal, seq, id)
redis.call('SADD', p .. 'status:queued', id)
redis.call('SADD', p .. 'active:' .. principal, id)
return {1, id}
"""

# ARGV: prefix, id, attempt, owner, now, lease_s  ->  1 started, 0 not to be run
_START = """
local p, id = ARGV[1], ARGV[2]
local k = p .. 'job:' .. id
if redis.call('HGET', k, 'status') ~= 'queued' then return 0 end
if tonumber(redis.call('HGET', k, 'attempts')) + 1 ~= tonumber(ARGV[3]) then return 0 end
redis.call('HSET', k, 'status', 'running', 'owner', ARGV[4], 'attempts', ARGV[3],
           'started', ARGV[5], 'lease_expires', tonumber(ARGV[5]) + tonumber(ARGV[6]),
           'progress', '{"stage": "starting"}')
redis.call('HINCRBY', k, 'version', 1)
redis.call('SMOVE', p .. 'status:queued', p .. 'status:running', id)
return 1
"""

# ARGV: prefix, id, owner, attempt, now, lease_s, progress ('' for none)
#   -> -1 the job is not ours any more, 0 carry on, 1 cancellation requested
_RENEW = """
local p, id = ARGV[1], ARGV[2]
local k = p .. 'job:' .. id
local f = redis.call('HMGET', k, 'status', 'owner', 'attempts', 'cancel_requested')
if f[1] ~= 'running' or f[2] ~= ARGV[3] or f[3] ~= ARGV[4] then return -1 end
redis.call('HSET', k, 'lease_expires', tonumber(ARGV[5]) + tonumber(ARGV[6]))
if ARGV[7] ~= '' then
  redis.call('HSET', k, 'progress', ARGV[7])
  redis.call('HINCRBY', k, 'version', 1)
end
if f[4] == '1' then return 1 end
return 0
"""

# ARGV: prefix, id, owner, attempt, status, now, error, result, progress, buckets
_FINISH_OWNED = _FINISH_BODY + """
local p, id = ARGV[1], ARGV[2]
local f = redis.call('HMGET', p .. 'job:' .. id, 'status', 'owner', 'attempts')
if f[1] ~= 'running' or f[2] ~= ARGV[3] or f[3] ~= ARGV[4] then return 0 end
finish(p, id, ARGV[5], ARGV[6], ARGV[7], ARGV[8], ARGV[9], ARGV[10])
return 1
"""

# ARGV: prefix, id, principal, now, buckets -> 'missing', 'canceled', 'flagged', or the status
_CANCEL = _FINISH_BODY + """
local p, id = ARGV[1], ARGV[2]
local k = p .. 'job:' .. id
local f = redis.call('HMGET', k, 'status', 'principal')
if not f[1] or f[2] ~= ARGV[3] then return 'missing' end
if f[1] == 'queued' then
  finish(p, id, 'canceled', ARGV[4], '', '', '{"stage": "canceled"}', ARGV[5])
  return 'canceled'
end
if f[1] == 'running' then
  if redis.call('HGET', k, 'cancel_requested') ~= '1' then
    redis.call('HSET', k, 'cancel_requested', 1)
    redis.call('HINCRBY', k, 'version', 1)
  end
  return 'flagged'
end
return f[1]
"""

# ARGV: prefix, id, now, buckets, interrupted problem
#   -> 'alive', 'requeued:<next attempt>', 'canceled', 'failed' or 'gone'
_RECOVER = _FINISH_BODY + """
local p, id = ARGV[1], ARGV[2]
local k = p .. 'job:' .. id
local f = redis.call('HMGET', k, 'status', 'lease_expires', 'cancel_requested', 'interruptions',
                     'attempts', 'progress')
if f[1] ~= 'running' then return 'gone' end
if tonumber(f[2]) and tonumber(f[2]) >= tonumber(ARGV[3]) then return 'alive' end
if f[3] == '1' then
  finish(p, id, 'canceled', ARGV[3], '', '', '{"stage": "canceled"}', ARGV[4])
  return 'canceled'
end
if tonumber(f[4]) < 1 then
  redis.call('HSET', k, 'status', 'queued', 'owner', '', 'lease_expires', '', 'started', '',
             'progress', '{}', 'interruptions', tonumber(f[4]) + 1)
  redis.call('HINCRBY', k, 'version', 1)
  redis.call('SMOVE', p .. 'status:running', p .. 'status:queued', id)
  return 'requeued:' .. (tonumber(f[5]) + 1)
end
finish(p, id, 'failed', ARGV[3], ARGV[5], '', '{"stage": "failed"}', ARGV[4])
return 'failed'
"""

# ARGV: prefix, id, now, buckets, problem -> 1 if the queued job is now failed
_FAIL_QUEUED = _FINISH_BODY + """
local p, id = ARGV[1], ARGV[2]
if redis.call('HGET', p .. 'job:' .. id, 'status') ~= 'queued' then return 0 end
finish(p, id, 'failed', ARGV[3], ARGV[5], '', '{"stage": "failed"}', ARGV[4])
return 1
"""

# ARGV: prefix, id, principal -> 1 deleted, 0 missing, -1 not finished
_DELETE = """
local p, id = ARGV[1], ARGV[2]
local k = p .. 'job:' .. id
local f = redis.call('HMGET', k, 'status', 'principal', 'idempotency_key', 'result')
if not f[1] or f[2] ~= ARGV[3] then return 0 end
if f[1] == 'queued' or f[1] == 'running' then return -1 end
if f[3] and f[3] ~= '' then redis.call('DEL', p .. 'idem:' .. f[2] .. ':' .. f[3]) end
if f[4] and f[4] ~= '' then
  local files = cjson.decode(f[4])['files']
  for _, record in pairs(files) do redis.call('DEL', record['key']) end
end
redis.call('DEL', k, p .. 'geometry:' .. id)
redis.call('ZREM', p .. 'jobs:' .. f[2], id)
redis.call('SREM', p .. 'status:' .. f[1], id)
redis.call('SREM', p .. 'active:' .. f[2], id)
return 1
"""

_BUCKETS = ",".join(repr(le) for le in DURATION_BUCKETS)


def _optional_float(value: str | None) -> float | None:
    return float(value) if value else None


class _RedisJobs:
    """Job records in Redis under ``<namespace>:``; the Lua scripts above do every change."""

    def __init__(self, redis: Any, namespace: str) -> None:
        self.redis = redis
        self.prefix = f"{namespace}:"
        self._submit = redis.register_script(_SUBMIT)
        self._start = redis.register_script(_START)
        self._renew = redis.register_script(_RENEW)
        self._finish = redis.register_script(_FINISH_OWNED)
        self._cancel = redis.register_script(_CANCEL)
        self._recover = redis.register_script(_RECOVER)
        self._delete = redis.register_script(_DELETE)
        self._fail_queued = redis.register_script(_FAIL_QUEUED)

    @staticmethod
    def _text(value: Any) -> str:
        return value.decode() if isinstance(value, bytes) else str(value)

    def _record(self, raw: Mapping[bytes, bytes]) -> JobRecord | None:
        if not raw:
            return None
        f = {self._text(k): self._text(v) for k, v in raw.items()}
        return JobRecord(
            id=f["id"], principal=f["principal"], engine=f["engine"], status=f["status"],
            created=float(f["created"]), started=_optional_float(f.get("started")),
            finished=_optional_float(f.get("finished")), attempts=int(f["attempts"]),
            progress=json.loads(f.get("progress") or "{}"),
            error=json.loads(f["error"]) if f.get("error") else None,
            result=json.loads(f["result"]) if f.get("result") else None,
            cancel_requested=f.get("cancel_requested") == "1", version=int(f["version"]),
            seq=int(f["seq"]))

    def get(self, job_id: str) -> JobRecord | None:
        return self._record(self.redis.hgetall(self.prefix + "job:" + job_id))

    def fingerprint(self, job_id: str) -> str | None:
        value = self.redis.hget(self.prefix + "job:" + job_id, "fingerprint")
        return self._text(value) if value is not None else None

    def submit(self, job_id: str, principal: str, engine: str, fingerprint: str,
               idempotency_key: str | None, geometry: bytes,
               max_active: int | None = None) -> tuple[bool, str]:
        """Create a queued job: ``(True, job_id)``, or ``(False, id)`` of an idempotent match.

        Raises
        ------
        TooManyActiveJobs
            The principal already has ``max_active`` jobs queued or running.
        """
        outcome, value = self._submit(args=[self.prefix, job_id, principal, engine, fingerprint,
                                            idempotency_key or "", time.time(), geometry,
                                            max_active or 0])
        if int(outcome) < 0:
            raise TooManyActiveJobs(int(max_active or 0), int(self._text(value)))
        return bool(outcome), self._text(value)

    def geometry(self, job_id: str) -> bytes | None:
        return self.redis.get(self.prefix + "geometry:" + job_id)

    def start(self, job_id: str, attempt: int, owner: str) -> bool:
        return bool(self._start(args=[self.prefix, job_id, attempt, owner, time.time(),
                                      LEASE_S]))

    def renew(self, job_id: str, owner: str, attempt: int,
              progress: Mapping[str, Any] | None) -> int:
        return int(self._renew(args=[self.prefix, job_id, owner, attempt, time.time(), LEASE_S,
                                     json.dumps(dict(progress)) if progress else ""]))

    def finish(self, job_id: str, owner: str, attempt: int, status: str, *,
               error: Mapping[str, Any] | None, result: Mapping[str, Any] | None,
               progress: Mapping[str, Any]) -> bool:
        final_progress = {**progress, "stage": status}
        return bool(self._finish(args=[
            self.prefix, job_id, owner, attempt, status, time.time(),
            json.dumps(error) if error else "", json.dumps(result) if result else "",
            json.dumps(final_progress), _BUCKETS]))

    def cancel(self, job_id: str, principal: str) -> str:
        return self._text(self._cancel(args=[self.prefix, job_id, principal, time.time(),
                                             _BUCKETS]))

    def recover(self, job_id: str) -> str:
        problem = problem_body(500, "job-interrupted", "The worker running this job stopped "
                               "twice while it ran; it is not tried again.",
                               title="Job interrupted")
        return self._text(self._recover(args=[self.prefix, job_id, time.time(), _BUCKETS,
                                              json.dumps(problem)]))

    def delete(self, job_id: str, principal: str) -> int:
        return int(self._delete(args=[self.prefix, job_id, principal]))

    def fail_queued(self, job_id: str, problem: Mapping[str, Any]) -> bool:
        return bool(self._fail_queued(args=[self.prefix, job_id, time.time(), _BUCKETS,
                                            json.dumps(problem)]))

    def running_ids(self) -> list[str]:
        return [self._text(m) for m in self.redis.smembers(self.prefix + "status:running")]

    def queued_ids(self) -> list[str]:
        return [self._text(m) for m in self.redis.smembers(self.prefix + "status:queued")]

    def page(self, principal: str, *, limit: int, cursor: str | None,
             status: str | None) -> JobPage:
        key = self.prefix + "jobs:" + principal
        upper = f"({decode_cursor(cursor)}" if cursor else "+inf"
        items: list[JobRecord] = []
        has_more = False
        batch = max(limit + 1, 50 if status else limit + 1)
        while True:
            ids = self.redis.zrevrangebyscore(key, upper, "-inf", start=0, num=batch,
                                              withscores=True)
            if not ids:
                break
            pipe = self.redis.pipeline(transaction=False)
            for member, _ in ids:
                pipe.hgetall(self.prefix + "job:" + self._text(member))
            for raw in pipe.execute():
                job = self._record(raw)
                if job is None or (status and job.status != status):
                    continue
                if len(items) == limit:
                    has_more = True
                    break
                items.append(job)
            if has_more or len(ids) < batch:
                break
            upper = f"({int(ids[-1][1])}"
        next_cursor = encode_cursor(items[-1].seq) if has_more and items else None
        return JobPage(items=tuple(items), next_cursor=next_cursor)

    def stats(self) -> tuple[dict[str, int], dict[str, float]]:
        pipe = self.redis.pipeline(transaction=False)
        for status in JOB_STATUSES:
            pipe.scard(self.prefix + "status:" + status)
        pipe.hgetall(self.prefix + "counters")
        *counts, counters = pipe.execute()
        return (dict(zip(JOB_STATUSES, (int(c) for c in counts))),
                {self._text(k): float(v) for k, v in counters.items()})


_Method = TypeVar("_Method", bound=Callable[..., Any])


def _redis_guard(method: _Method) -> _Method:
    """Report Redis being away as :class:`QueueUnavailable` and Redis out of memory as
    :class:`StorageFull`, so that callers can tell them from bugs."""

    @functools.wraps(method)
    def guarded(self: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except (RedisConnectionError, RedisTimeoutError) as exc:
            raise QueueUnavailable(f"Redis is unreachable ({type(exc).__name__})") from exc
        except ResponseError as exc:
            if str(exc).startswith("OOM"):
                raise StorageFull("Redis is out of memory") from exc
            raise

    return guarded  # type: ignore[return-value]


#: RQ job states in which RQ will still run the job.
_RQ_PENDING = frozenset(status.value for status in (
    JobStatus.CREATED, JobStatus.QUEUED, JobStatus.STARTED, JobStatus.DEFERRED,
    JobStatus.SCHEDULED, JobStatus.RATE_LIMITED, JobStatus.READY_TO_ENQUEUE))


def _connect(url: str) -> Redis:
    return Redis.from_url(url, socket_timeout=10, socket_connect_timeout=5,
                          health_check_interval=30)


def _rq_job_id(namespace: str, job_id: str, attempt: int) -> str:
    # RQ ids allow letters, digits, '_' and '-' only; the namespace goes first so that every
    # RQ key of a namespace can be found by it.
    return f"{namespace}-{job_id}-{attempt}"


class RQJobQueue(JobQueue):
    """Jobs in Redis, run by RQ workers (``frod worker``); see the module docstring."""

    janitor_interval_s = 1.0
    #: Seconds between two looks for queued jobs that no RQ job will run.
    unqueued_sweep_s = 5.0
    #: A queued job younger than this is never taken for one (its RQ job may be on its way).
    unqueued_grace_s = 10.0

    def __init__(self, settings: Settings) -> None:
        super().__init__(settings)
        self.namespace = settings.redis_namespace
        self.redis: Any = None
        self.jobs: _RedisJobs | None = None
        self.rq_queue: Any = None
        self._stop = threading.Event()
        self._janitor: threading.Thread | None = None
        self._listener: threading.Thread | None = None

    def start(self) -> None:
        self.redis = _connect(self.settings.redis_url)
        self.jobs = _RedisJobs(self.redis, self.namespace)
        self.rq_queue = Queue(self.namespace, connection=self.redis)
        self._stop.clear()
        self._janitor = threading.Thread(target=self._watch_leases, name="frod-rq-janitor",
                                         daemon=True)
        self._janitor.start()
        self._listener = threading.Thread(target=self._listen_for_ends,
                                          name="frod-rq-ended", daemon=True)
        self._listener.start()

    def stop(self) -> None:
        self._stop.set()
        for thread in (self._janitor, self._listener):
            if thread is not None:
                thread.join(timeout=5)
        if self.redis is not None:
            self.redis.close()

    # Jobs -------------------------------------------------------------------------------------
    def _enqueue(self, job_id: str, attempt: int, engine: str) -> None:
        self.rq_queue.enqueue_call(
            func=perform_job,
            args=(job_id, attempt, self.namespace, engine, self.settings.max_triangles,
                  self.settings.job_timeout_s),
            job_id=_rq_job_id(self.namespace, job_id, attempt),
            timeout=int(self.settings.job_timeout_s) + RQ_TIMEOUT_MARGIN_S,
            result_ttl=0, failure_ttl=24 * 3600, description=f"frod mesh job {job_id}")

    @_redis_guard
    def submit(self, document: Mapping[str, Any], engine: str, *, principal: str,
               idempotency_key: str | None = None,
               validated: mesher_core.Geometry | None = None) -> SubmitOutcome:
        # ``validated`` is not used: a worker on another machine gets the document's JSON.
        fingerprint = fingerprint_request(document, engine)
        job_id = new_job_id()
        created, winner = self.jobs.submit(
            job_id, principal, engine, fingerprint, idempotency_key,
            document_json(document),
            max_active=self.settings.max_active_jobs_per_key)
        if not created:
            if self.jobs.fingerprint(winner) != fingerprint:
                raise IdempotencyConflict(winner)
            existing = self.jobs.get(winner)
            if existing is None:
                raise RuntimeError("idempotent job vanished while being replayed")
            return SubmitOutcome(existing, created=False)
        try:
            self._enqueue(job_id, 1, engine)
        except Exception as exc:
            # A record no worker will ever see must not sit in the queue forever.
            self.jobs.fail_queued(job_id, problem_body(
                500, "job-start-failed", f"The job could not be queued ({type(exc).__name__}).",
                title="Job could not start"))
            raise
        return SubmitOutcome(self.jobs.get(job_id), created=True)

    @_redis_guard
    def get(self, job_id: str, principal: str) -> JobRecord | None:
        job = self.jobs.get(job_id)
        return job if job is not None and job.principal == principal else None

    @_redis_guard
    def list_jobs(self, principal: str, *, limit: int, cursor: str | None = None,
                  status: str | None = None) -> JobPage:
        return self.jobs.page(principal, limit=limit, cursor=cursor, status=status)

    @_redis_guard
    def cancel(self, job_id: str, principal: str) -> JobRecord | None:
        if self.jobs.cancel(job_id, principal) == "missing":
            return None
        return self.get(job_id, principal)

    @_redis_guard
    def delete(self, job_id: str, principal: str) -> bool:
        outcome = self.jobs.delete(job_id, principal)
        if outcome < 0:
            job = self.jobs.get(job_id)
            raise JobNotFinished(job.status if job else "unknown")
        shutil.rmtree(self._cache_dir(job_id), ignore_errors=True)
        return outcome == 1

    @_redis_guard
    def _read_result(self, job: JobRecord, name: str) -> bytes:
        data = self.redis.get(job.result["files"][name]["key"])
        if data is None:
            raise ResultCorrupted(f"the {name} of job {job.id} is missing from Redis")
        return data

    def _cache_dir(self, job_id: str) -> Path:
        return Path(self.settings.data_dir) / "rq-cache" / job_id

    @_redis_guard
    def stats(self) -> QueueStats:
        by_status, counters = self.jobs.stats()
        return QueueStats(
            by_status=by_status,
            finished_total={s: int(counters.get(f"finished:{s}", 0))
                            for s in ("succeeded", "failed", "canceled")},
            duration_buckets=tuple((le, int(counters.get(f"duration_le:{le!r}", 0)))
                                   for le in DURATION_BUCKETS),
            duration_count=int(counters.get("duration_count", 0)),
            duration_sum=float(counters.get("duration_sum", 0.0)),
            running_slots=self._worker_count())

    def _worker_count(self) -> int:
        try:
            return len(Worker.all(queue=self.rq_queue))
        except Exception:  # noqa: BLE001 - a metric, not worth an error page
            return 0

    def check_ready(self) -> dict[str, str]:
        checks = {}
        try:
            self.redis.ping()
            checks["redis"] = "ok"
        except Exception as exc:  # noqa: BLE001 - readiness reports, it does not raise
            checks["redis"] = f"unavailable: {type(exc).__name__}"
        alive = self._janitor is not None and self._janitor.is_alive()
        checks["janitor"] = "ok" if alive else "not running"
        return checks

    #: How long the listener waits for a message before it looks whether to stop.
    listen_timeout_s = 0.5

    def _listen_for_ends(self) -> None:
        """Wake this server's waiters as soon as a job ends anywhere: every script that ends a
        job publishes its id on ``<namespace>:ended``. Waiters otherwise look every
        :attr:`poll_interval_s` (0.1 s), half of which a ``Prefer: wait`` submission lost on
        average; they still do while Redis is unreachable or the subscription is lost."""
        channel = f"{self.namespace}:ended"
        while not self._stop.is_set():
            pubsub = None
            try:
                pubsub = self.redis.pubsub(ignore_subscribe_messages=True)
                pubsub.subscribe(channel)
                while not self._stop.is_set():
                    message = pubsub.get_message(timeout=self.listen_timeout_s)
                    if message is not None and message.get("type") == "message":
                        self._notify(_RedisJobs._text(message["data"]), ended=True)
            except (RedisConnectionError, RedisTimeoutError, OSError) as exc:
                _log.debug("job-end subscription lost (%s); waiters poll meanwhile", exc)
                self._stop.wait(1.0)
            except Exception:  # noqa: BLE001 - the waiters' own polls still work
                _log.exception("job-end subscription failed; waiters poll meanwhile")
                self._stop.wait(1.0)
            finally:
                if pubsub is not None:
                    try:
                        pubsub.close()
                    except Exception:  # noqa: BLE001 - closing a broken connection
                        pass

    # Recovery ---------------------------------------------------------------------------------
    def _watch_leases(self) -> None:
        last_sweep = 0.0
        while not self._stop.wait(self.janitor_interval_s):
            try:
                self.recover_orphans()
                if time.monotonic() - last_sweep >= self.unqueued_sweep_s:
                    last_sweep = time.monotonic()
                    self.recover_unqueued()
            except (RedisConnectionError, RedisTimeoutError) as exc:
                _log.warning("lease check skipped: Redis is unreachable (%s)", exc)
            except Exception:  # noqa: BLE001 - the janitor must outlive any one bad round
                _log.exception("lease check failed")

    def recover_orphans(self) -> None:
        """Requeue (once) or fail running jobs whose worker stopped renewing their lease."""
        for job_id in self.jobs.running_ids():
            verdict = self.jobs.recover(job_id)
            if verdict.startswith("requeued:"):
                attempt = int(verdict.partition(":")[2])
                job = self.jobs.get(job_id)
                _log.warning("job %s lost its worker; it runs again", job_id)
                if job is not None:
                    self._enqueue(job_id, attempt, job.engine)
            elif verdict == "failed":
                _log.warning("job %s lost its worker twice; it failed", job_id)

    def recover_unqueued(self) -> None:
        """Queue again the queued jobs that no RQ job will ever run.

        That happens when a server dies between storing a job and queueing it, or when RQ
        gave up on the RQ job (its work horse died) before the job started. Only jobs queued
        for longer than :attr:`unqueued_grace_s` are looked at, so a submission in flight is
        left alone; queueing one twice would be harmless anyway (the second run finds the job
        taken and skips it).
        """
        ids = self.jobs.queued_ids()
        if not ids:
            return
        pipe = self.redis.pipeline(transaction=False)
        for job_id in ids:
            pipe.hmget(self.jobs.prefix + "job:" + job_id, "status", "created", "attempts",
                       "engine")
        now = time.time()
        stale = [(job_id, int(attempts) + 1, engine.decode())
                 for job_id, (status, created, attempts, engine) in zip(ids, pipe.execute())
                 if status == b"queued" and created
                 and now - float(created) >= self.unqueued_grace_s]
        if not stale:
            return
        # The state RQ holds for the RQ job of each one's next attempt (None: no such job).
        pipe = self.redis.pipeline(transaction=False)
        for job_id, attempt, _ in stale:
            pipe.hget(RQJob.key_for(_rq_job_id(self.namespace, job_id, attempt)), "status")
        for (job_id, attempt, engine), rq_status in zip(stale, pipe.execute()):
            if rq_status is not None and rq_status.decode() in _RQ_PENDING:
                continue
            _log.warning("job %s was queued with no worker job to run it; queued again", job_id)
            self._enqueue(job_id, attempt, engine)


# ------------------------------------------------------------------------------------------------
# Worker side
# ------------------------------------------------------------------------------------------------
def perform_job(job_id: str, attempt: int, namespace: str, engine: str,
                max_triangles: int | None, timeout_s: float) -> str:
    """Run one job inside an RQ work horse; returns the job's final status.

    The horse claims the job (unless it was cancelled or already taken), copies its geometry
    from Redis into a private temporary folder, supervises a job process there, streams its
    progress to Redis and uploads the results. Nothing else is shared with the server.
    """
    settings = Settings()
    current = get_current_job()
    redis = current.connection if current is not None else _connect(settings.redis_url)
    jobs = _RedisJobs(redis, namespace)
    owner = f"{socket.gethostname()}:{os.getpid()}:{current.worker_name if current else '-'}"
    if not jobs.start(job_id, attempt, owner):
        return "skipped"
    geometry = jobs.geometry(job_id)
    folder = None
    try:
        folder = Path(tempfile.mkdtemp(prefix="frod-job-"))
        job_dir = folder / job_id
        job_dir.mkdir()
        (job_dir / "geometry.json").write_bytes(geometry or b"{}")
        # The horse is single threaded here, so plain fork is safe and instant.
        process = JobProcess(multiprocessing.get_context("fork"), job_dir, engine=engine,
                             max_triangles=max_triangles, test_hook=settings.test_hook,
                             timeout_s=timeout_s, memory_mb=settings.job_memory_mb)
    except Exception as exc:  # noqa: BLE001 - the job fails, the worker carries on
        if is_storage_full(exc):
            error = problem_body(507, "storage-full", f"The worker had no room for the job: "
                                 f"{no_room_reason(exc)}.", title="Insufficient storage")
        else:
            _log.exception("could not start job %s", job_id)
            error = problem_body(500, "job-start-failed", f"The job process could not start "
                                 f"({type(exc).__name__}).", title="Job could not start")
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
        jobs.finish(job_id, owner, attempt, "failed", progress={}, result=None, error=error)
        return "failed"
    try:
        status = _supervise(process, jobs, job_id, owner, attempt, job_dir)
    finally:
        process.kill()
        process.close()
        shutil.rmtree(folder, ignore_errors=True)
    return status


def _supervise(process: JobProcess, jobs: _RedisJobs, job_id: str, owner: str, attempt: int,
               job_dir: Path) -> str:
    pending: dict[str, Any] | None = None
    written_at = 0.0
    cancel = False
    while not process.done:
        wait_any([process], [], TICK_S)
        progress = process.poll()
        if progress is not None:
            pending = progress
        now = time.monotonic()
        send = pending if pending is not None and now - written_at >= PROGRESS_INTERVAL_S \
            else None
        state = jobs.renew(job_id, owner, attempt, send)
        if send is not None:
            pending, written_at = None, now
        if state < 0:
            _log.warning("job %s was taken over; stopping this run", job_id)
            process.kill()
            return "abandoned"
        cancel = cancel or state == 1
        process.enforce(cancel_requested=cancel, now=now)
    outcome = process.outcome()
    result = None
    if outcome.status == "succeeded":
        files = {}
        for name, record in outcome.files.items():
            key = f"{jobs.prefix}result:{job_id}:{attempt}:{name}"
            jobs.redis.set(key, (job_dir / record["file"]).read_bytes())
            files[name] = {**record, "key": key}
        result = {"summary": outcome.summary, "files": files}
    if not jobs.finish(job_id, owner, attempt, outcome.status, error=outcome.error,
                       result=result, progress=outcome.progress):
        for record in (result or {}).get("files", {}).values():
            jobs.redis.delete(record["key"])
        return "abandoned"
    return outcome.status


class _FrodWorker(Worker):
    """An RQ worker without RQ's command channel, that remembers being asked to stop.

    Jobs are cancelled through their record, not RQ's stop-job command, and the channel's
    listener thread would hold a warm shutdown (SIGTERM) up for a minute.
    """

    #: Set by SIGTERM/SIGINT: the end of :meth:`work` was asked for, not caused by a failure.
    stop_asked = False

    def subscribe(self) -> None:
        self.pubsub_thread = None

    def request_stop(self, signum: Any, frame: Any) -> None:
        self.stop_asked = True
        super().request_stop(signum, frame)


#: Seconds a worker that lost Redis waits before it starts again (doubling up to the maximum).
WORKER_RESTART_S = (1.0, 30.0)


def run_rq_worker(settings: Settings, *, burst: bool = False, name: str | None = None) -> int:
    """Serve the namespace's RQ queue until stopped (or, with ``burst``, until it is empty).

    RQ's worker loop waits for Redis while it is idle, but quits when Redis goes away while it
    runs a job (its bookkeeping fails). A worker that ends without being asked to stop is
    therefore started again, under a new name (RQ may still list the old one), after a pause
    that grows while Redis stays away: a Redis restart must not leave the queue without workers.
    """
    # Imported before any fork, so every work horse starts with the mesher loaded and warm.
    importlib.import_module("service.queue._preload")

    delay, longest = WORKER_RESTART_S
    for run in itertools.count():
        worker = None
        try:
            redis = _connect(settings.redis_url)
            queue = Queue(settings.redis_namespace, connection=redis)
            worker = _FrodWorker([queue], connection=redis,
                                 name=name if run == 0 or name is None else f"{name}-{run}")
            worker.work(burst=burst, logging_level="WARNING", with_scheduler=False)
            failure = None
        except (RedisConnectionError, RedisTimeoutError) as exc:
            failure = exc
        if burst and failure is None:
            return 0
        if worker is not None and worker.stop_asked:
            return 0
        _log.warning("worker ended without being asked to (%s); starting again in %g s",
                     failure or "its loop quit", delay)
        stop_asked = threading.Event()
        previous = {sig: signal.signal(sig, lambda *_: stop_asked.set())
                    for sig in (signal.SIGTERM, signal.SIGINT)}
        try:
            if stop_asked.wait(delay):
                return 0
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        delay = min(2 * delay, longest)
    return 0
