"""Pydantic models of the API's JSON documents (they also make the OpenAPI schemas)."""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field

from .queue import JobRecord

__all__ = [
    "ENGINE_NAMES",
    "FORMAT_NAMES",
    "EngineName",
    "FormatName",
    "JobStatusName",
    "GEOMETRY_EXAMPLE",
    "GEOMETRY_SCHEMA",
    "HealthStatus",
    "JobLinks",
    "JobProgress",
    "JobResult",
    "JobTimings",
    "MeshJob",
    "MeshJobPage",
    "PageLinks",
    "ProblemDocument",
    "ReadinessStatus",
    "job_document",
]

#: Engines a job may ask for (``mesher_core.ENGINES``; fixed here so the API contract is too).
EngineName = Literal["frod", "triangle"]
#: Download formats (keys of ``mesher_core.FORMATS``).
FormatName = Literal["msh41", "msh22", "vtu", "vtk", "json", "openfoam", "su2"]
JobStatusName = Literal["queued", "running", "succeeded", "failed", "canceled"]
ENGINE_NAMES: tuple[str, ...] = get_args(EngineName)
FORMAT_NAMES: tuple[str, ...] = get_args(FormatName)


class ProblemDocument(BaseModel):
    """An RFC 9457 problem; extension members (``errors``, ``curve``, ``point``...) may follow."""

    model_config = ConfigDict(extra="allow", json_schema_extra={"examples": [{
        "type": "/problems/geometry-invalid", "title": "Invalid geometry", "status": 422,
        "detail": "segment 3-4 crosses curve 'main' at segment 17-18",
        "instance": "/v1/mesh-jobs", "pointer": "/curves/1/points/3", "curve": "flap",
        "point": 3, "errors": [{"pointer": "/curves/1/points/3", "curve": "flap", "point": 3,
                                "detail": "segment 3-4 crosses curve 'main' at segment 17-18"}],
    }]})

    type: str = Field("about:blank", description="URI reference naming the problem type.")
    title: str = Field(description="Short summary of the problem type.")
    status: int = Field(description="HTTP status code.")
    detail: str = Field(description="What went wrong this time.")
    instance: str | None = Field(None, description="The request path.")


class JobProgress(BaseModel):
    """How far a job has got, as last reported by the engine."""

    stage: str | None = Field(None, description="Engine stage (``meshing``, ``layers``, "
                              "``rows``...), or the final status once finished.")
    rows: int = Field(0, description="Frontal rows done.")
    nodes: int = Field(0, description="Mesh nodes so far.")
    triangles: int = Field(0, description="Triangles so far.")


class JobTimings(BaseModel):
    """When the job was created, started and finished, and how long each phase took."""

    created: datetime
    started: datetime | None = None
    finished: datetime | None = None
    queued_s: float | None = Field(None, description="Seconds between creation and start.")
    run_s: float | None = Field(None, description="Seconds between start and finish.")


class JobResult(BaseModel):
    """Size of the finished mesh and the time the engine took."""

    points: int
    triangles: int
    mesher_s: float = Field(description="Wall time spent inside the meshing engine.")
    tolerance: float | None = Field(None, description="The geometry's spacing tolerance `a`, "
                                    "which sets the bounds of the report's certificate.")


class JobLinks(BaseModel):
    """Where to find the job and what it made."""

    model_config = ConfigDict(populate_by_name=True)

    self_: str = Field(alias="self")
    mesh: dict[str, str] = Field(description="Download link per format.")
    report: str
    events: str


class MeshJob(BaseModel):
    """A meshing job."""

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "id": "Vx3jP0a6XkQWw8c0sQ2ZJg", "status": "succeeded", "engine": "frod",
        "progress": {"stage": "succeeded", "rows": 31, "nodes": 5630, "triangles": 10958},
        "timings": {"created": "2026-01-01T12:00:00Z", "started": "2026-01-01T12:00:00.05Z",
                    "finished": "2026-01-01T12:00:01.2Z", "queued_s": 0.05, "run_s": 1.15},
        "attempts": 1, "result": {"points": 5630, "triangles": 10958, "mesher_s": 0.93},
        "error": None,
        "links": {"self": "/v1/mesh-jobs/Vx3jP0a6XkQWw8c0sQ2ZJg",
                  "mesh": {"msh41": "/v1/mesh-jobs/Vx3jP0a6XkQWw8c0sQ2ZJg/mesh?format=msh41"},
                  "report": "/v1/mesh-jobs/Vx3jP0a6XkQWw8c0sQ2ZJg/report",
                  "events": "/v1/mesh-jobs/Vx3jP0a6XkQWw8c0sQ2ZJg/events"},
    }]})

    id: str
    status: JobStatusName
    engine: str
    progress: JobProgress
    timings: JobTimings
    attempts: int = Field(description="How many times the job was started.")
    cancel_requested: bool = False
    result: JobResult | None = None
    error: ProblemDocument | None = Field(None, description="Why the job failed.")
    links: JobLinks


class PageLinks(BaseModel):
    """Links of a page of jobs."""

    model_config = ConfigDict(populate_by_name=True)

    self_: str = Field(alias="self")
    next: str | None = None


class MeshJobPage(BaseModel):
    """A page of jobs, newest first."""

    items: list[MeshJob]
    next_cursor: str | None = Field(None, description="Pass as ``cursor`` for the next page.")
    links: PageLinks


class HealthStatus(BaseModel):
    """Liveness."""

    status: Literal["ok"] = "ok"


class ReadinessStatus(BaseModel):
    """Readiness, with the result of each check."""

    status: Literal["ready", "not ready"]
    checks: dict[str, str]


def _timestamp(value: float | None) -> datetime | None:
    return None if value is None else datetime.fromtimestamp(value, tz=timezone.utc)


def job_document(job: JobRecord, prefix: str = "/v1/mesh-jobs") -> MeshJob:
    """The API representation of a stored job."""
    base = f"{prefix}/{job.id}"
    queued_s = job.started - job.created if job.started else None
    run_s = job.finished - job.started if job.finished and job.started else None
    result = job.result.get("summary") if job.result else None
    return MeshJob(
        id=job.id, status=job.status, engine=job.engine,  # type: ignore[arg-type]
        progress=JobProgress(**{k: v for k, v in job.progress.items()
                                if k in JobProgress.model_fields}),
        timings=JobTimings(created=_timestamp(job.created), started=_timestamp(job.started),
                           finished=_timestamp(job.finished), queued_s=queued_s, run_s=run_s),
        attempts=job.attempts, cancel_requested=job.cancel_requested,
        result=JobResult(**result) if result else None,
        error=ProblemDocument(**job.error) if job.error else None,
        links=JobLinks(**{"self": base,
                          "mesh": {f: f"{base}/mesh?format={f}" for f in FORMAT_NAMES},
                          "report": f"{base}/report", "events": f"{base}/events"}))


_POINT = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}

#: JSON Schema of a ``frod.geometry/1`` document (the full rules are checked by the mesher).
GEOMETRY_SCHEMA: dict[str, Any] = {
    "title": "frod.geometry/1",
    "description": "Boundary curves to mesh. See docs/geometry-format.md; the mesher checks the "
                   "rules this schema cannot express (crossings, nesting, ranges).",
    "type": "object",
    "required": ["format", "curves"],
    "additionalProperties": False,
    "properties": {
        "format": {"const": "frod.geometry/1"},
        "curves": {"type": "array", "minItems": 1, "items": {
            "type": "object", "required": ["name", "kind", "points"],
            "additionalProperties": False,
            "properties": {
                "name": {"type": "string", "pattern": "^[A-Za-z_][A-Za-z0-9_.-]{0,63}$"},
                "kind": {"enum": ["wall", "farfield", "wake", "boundary"]},
                "closed": {"type": "boolean"},
                "points": {"type": "array", "items": _POINT, "minItems": 2},
            }}},
        "layers": {"type": ["object", "null"], "required": ["thickness", "max_aspect_ratio"],
                   "properties": {"thickness": {"type": "number", "exclusiveMinimum": 0},
                                  "max_aspect_ratio": {"type": "number", "minimum": 1},
                                  "law": {"enum": ["exact", "supercircle"]}}},
        "disconnect": {"type": "array", "items": {
            "type": "array", "items": {"type": "string"}, "minItems": 2, "maxItems": 2}},
        "tolerance": {"type": "number", "minimum": 0.5, "maximum": 1},
    },
}

#: A small valid geometry: a unit square with a square hole.
GEOMETRY_EXAMPLE: dict[str, Any] = {
    "format": "frod.geometry/1",
    "curves": [
        {"name": "outer", "kind": "boundary", "closed": True,
         "points": [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1], [0.5, 1], [0, 1], [0, 0.5]]},
        {"name": "hole", "kind": "wall", "closed": True,
         "points": [[0.4, 0.4], [0.4, 0.6], [0.6, 0.6], [0.6, 0.4]]},
    ],
    "tolerance": 0.6,
}
