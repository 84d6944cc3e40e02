"""Prometheus text exposition (format 0.0.4) of the job queue's figures."""

from __future__ import annotations

from .queue import JOB_STATUSES, QueueStats

__all__ = ["CONTENT_TYPE", "render_metrics"]

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"


def _number(value: float) -> str:
    return repr(float(value)) if value != int(value) else str(int(value))


def render_metrics(stats: QueueStats, *, event_streams: int | None = None,
                   tasks: int | None = None) -> str:
    """The metrics page for ``stats``.

    Families: ``frod_jobs`` (gauge, jobs held now by status), ``frod_queue_depth`` (gauge,
    queued jobs), ``frod_job_slots`` (gauge, concurrent job limit), ``frod_jobs_finished_total``
    (counter, by final status) and ``frod_job_duration_seconds`` (histogram of run times).
    Figures of the server process answering, when given: ``frod_event_streams`` (gauge, open
    ``…/events`` streams) and ``frod_server_tasks`` (gauge, asyncio tasks alive); both fall
    back once clients are gone, so one that only grows is a leak.
    """
    lines = ["# HELP frod_jobs Jobs currently held by the store, by status.",
             "# TYPE frod_jobs gauge"]
    for status in JOB_STATUSES:
        lines.append(f'frod_jobs{{status="{status}"}} {stats.by_status.get(status, 0)}')
    lines += ["# HELP frod_queue_depth Jobs waiting for a job slot.",
              "# TYPE frod_queue_depth gauge",
              f"frod_queue_depth {stats.by_status.get('queued', 0)}",
              "# HELP frod_job_slots Jobs that may run at once.",
              "# TYPE frod_job_slots gauge",
              f"frod_job_slots {stats.running_slots}",
              "# HELP frod_jobs_finished_total Jobs that finished, by final status.",
              "# TYPE frod_jobs_finished_total counter"]
    for status, count in stats.finished_total.items():
        lines.append(f'frod_jobs_finished_total{{status="{status}"}} {count}')
    lines += ["# HELP frod_job_duration_seconds Run time of finished jobs (start to finish).",
              "# TYPE frod_job_duration_seconds histogram"]
    for le, count in stats.duration_buckets:
        lines.append(f'frod_job_duration_seconds_bucket{{le="{_number(le)}"}} {count}')
    lines += [f'frod_job_duration_seconds_bucket{{le="+Inf"}} {stats.duration_count}',
              f"frod_job_duration_seconds_sum {_number(stats.duration_sum)}",
              f"frod_job_duration_seconds_count {stats.duration_count}"]
    if event_streams is not None:
        lines += ["# HELP frod_event_streams Event streams open in this server process.",
                  "# TYPE frod_event_streams gauge", f"frod_event_streams {event_streams}"]
    if tasks is not None:
        lines += ["# HELP frod_server_tasks Asyncio tasks alive in this server process.",
                  "# TYPE frod_server_tasks gauge", f"frod_server_tasks {tasks}"]
    return "\n".join(lines) + "\n"
