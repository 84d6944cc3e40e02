"""Operational endpoints: liveness, readiness, Prometheus metrics (no authentication)."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, PlainTextResponse

from ..dependencies import QueueDep
from ..metrics import CONTENT_TYPE, render_metrics
from ..problems import PROBLEM_MEDIA_TYPE
from ..schemas import HealthStatus, ProblemDocument, ReadinessStatus

__all__ = ["router"]

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=HealthStatus, summary="Liveness")
def healthz() -> dict[str, str]:
    """200 while the process serves requests."""
    return {"status": "ok"}


@router.get("/readyz", response_model=ReadinessStatus, summary="Readiness",
            responses={503: {"description": "A check failed: do not send traffic. A problem "
                             "document whose `checks` member tells which.",
                             "model": ProblemDocument,
                             "content": {PROBLEM_MEDIA_TYPE: {"schema": {
                                 "$ref": "#/components/schemas/ProblemDocument"}}}}})
def readyz(queue: QueueDep) -> JSONResponse:
    """200 when the job store, the data folder (or Redis) and the job runner work."""
    checks = queue.check_ready()
    ready = all(value == "ok" for value in checks.values())
    if ready:
        return JSONResponse({"status": "ready", "checks": checks})
    # A problem document that still carries the checks, so a probe log says which one failed.
    return JSONResponse({"type": "/problems/not-ready", "title": "Service Unavailable",
                         "status": 503, "detail": "Some readiness checks failed.",
                         "instance": "/readyz", "checks": checks},
                        status_code=503, media_type=PROBLEM_MEDIA_TYPE,
                        headers={"Retry-After": "5"})


@router.get("/metrics", summary="Prometheus metrics",
            response_class=PlainTextResponse,
            responses={200: {"content": {CONTENT_TYPE: {"schema": {"type": "string"}}},
                             "description": "Prometheus text format 0.0.4."}})
async def metrics(queue: QueueDep) -> PlainTextResponse:
    """Jobs by status, queue depth, finished jobs and the run time histogram; open event
    streams and asyncio tasks of the server process."""
    tasks = len(asyncio.all_tasks())
    stats = await run_in_threadpool(queue.stats)
    return PlainTextResponse(render_metrics(stats, event_streams=queue.open_event_streams,
                                            tasks=tasks), media_type=CONTENT_TYPE)
