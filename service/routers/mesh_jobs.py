"""``/v1/mesh-jobs``: submit geometries, follow the jobs, download the meshes."""

from __future__ import annotations

import hashlib
import io
import json
import logging
import re
from typing import Annotated, Any, AsyncIterator, Literal

import mesher_core
from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse
from mesher_core.io import read_json_mesh, write_preview_svg

from ..dependencies import JobIdDep, PrincipalDep, QueueDep, SettingsDep
from ..problems import PROBLEM_MEDIA_TYPE, Problem
from ..request_body import parse_geometry_body
from ..queue import IdempotencyConflict, JobNotFinished, JobRecord, ResultCorrupted
from ..schemas import (FORMAT_NAMES, GEOMETRY_EXAMPLE, GEOMETRY_SCHEMA, EngineName, FormatName,
                       JobStatusName, MeshJob, MeshJobPage, job_document)

__all__ = ["router"]

_log = logging.getLogger("service.api")

PREFIX = "/v1/mesh-jobs"
router = APIRouter(prefix=PREFIX, tags=["mesh jobs"])


_JSON_MEDIA = re.compile(r"^application/(?:[\w.+-]+\+)?json$")
_IDEMPOTENCY_KEY = re.compile(r"^[\x21-\x7e]{1,255}$")


def _problem_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI entries for error responses: problem documents."""
    reasons = {400: "Malformed request", 401: "API key missing or invalid",
               403: "The API key is read-only", 404: "No such job",
               406: "No acceptable format", 409: "Conflict with the job's state",
               413: "Request body too large", 415: "Body is not JSON",
               422: "Invalid geometry or request",
               429: "The API key has too many jobs queued or running (see Retry-After)",
               500: "Internal error", 503: "Job queue unavailable (see Retry-After)",
               507: "The server's storage is full"}
    responses: dict[int | str, dict[str, Any]] = {}
    for code in codes:
        responses[code] = {"description": reasons[code],
                           "content": {PROBLEM_MEDIA_TYPE: {"schema": {
                               "$ref": "#/components/schemas/ProblemDocument"}}}}
    return responses


def _job_json(job: JobRecord) -> dict[str, Any]:
    return job_document(job, PREFIX).model_dump(mode="json", by_alias=True)


def _etag(job: JobRecord) -> str:
    return f'"{job.id}.{job.version}"'


def _not_found() -> Problem:
    return Problem(404, "job-not-found", "There is no job with this id.", title="Job not found")


def _require_job(job: JobRecord | None) -> JobRecord:
    if job is None:
        raise _not_found()
    return job


def _parse_wait(prefer: str | None) -> float | None:
    """The ``wait`` preference of a ``Prefer`` header (RFC 7240), in seconds."""
    if not prefer:
        return None
    for preference in prefer.split(","):
        token, _, value = preference.split(";")[0].strip().partition("=")
        if token.strip().lower() == "wait":
            try:
                seconds = float(value.strip().strip('"'))
            except ValueError:
                return None
            return seconds if seconds >= 0 else None
    return None


def _validate_geometry(document: dict[str, Any]) -> mesher_core.Geometry:
    try:
        return mesher_core.load_geometry(document)
    except mesher_core.GeometryError as exc:
        where = {"pointer": exc.pointer or None, "curve": exc.curve, "point": exc.point}
        raise Problem(422, "geometry-invalid", str(exc), title="Invalid geometry", **where,
                      errors=[{**where, "detail": exc.detail}]) from exc


_SUBMIT_BODY = {
    "required": True,
    "description": "A `frod.geometry/1` document, exactly as the mesher's other front ends take "
                   "it.",
    "content": {"application/json": {"schema": GEOMETRY_SCHEMA,
                                      "examples": {"square-with-hole": {
                                          "summary": "Unit square with a square hole",
                                          "value": GEOMETRY_EXAMPLE}}}},
}


@router.post(
    "", status_code=202, response_model=MeshJob, summary="Submit a geometry for meshing",
    openapi_extra={"requestBody": _SUBMIT_BODY},
    responses={200: {"description": "Replay of an earlier submission with the same "
                                    "Idempotency-Key: the job it created.", "model": MeshJob},
               201: {"description": "Finished within the `Prefer: wait` time.",
                     "model": MeshJob},
               202: {"description": "Accepted: follow `Location`."},
               **_problem_responses(400, 401, 403, 413, 415, 422, 429, 503, 507)})
async def submit_mesh_job(
    request: Request,
    queue: QueueDep,
    settings: SettingsDep,
    principal: PrincipalDep,
    engine: Annotated[EngineName, Query(
        description="Meshing engine: `frod` (Frontal Delaunay) or the `triangle` baseline.")]
    = "frod",
    idempotency_key: Annotated[str | None, Header(
        alias="Idempotency-Key", description="Any unique string (at most 255 characters). "
        "Resending the same request with the same key returns the first job instead of "
        "creating another; the same key with a different request is a 422.")] = None,
    prefer: Annotated[str | None, Header(
        description="`wait=N` (N at most 60): hold the response up to N seconds and answer "
        "201 with the finished job if it finishes in time.", examples=["wait=10"])] = None,
) -> Response:
    """Validate the geometry at once (422 names the curve and point at fault), queue a job,
    and answer 202 with its `Location`."""
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if not _JSON_MEDIA.match(content_type):
        raise Problem(415, "unsupported-media-type", "Send the geometry as application/json.",
                      title="Unsupported media type", headers={"Accept-Post": "application/json"})
    if idempotency_key is not None and not _IDEMPOTENCY_KEY.match(idempotency_key):
        raise Problem(400, "idempotency-key-invalid", "Idempotency-Key must be 1 to 255 "
                      "visible ASCII characters.", title="Invalid Idempotency-Key")
    body = await request.body()
    try:
        # Off the event loop, in one hop: a large body takes a while to count and parse.
        outcome = await run_in_threadpool(_parse_validate_submit, queue, body, engine,
                                          settings.max_points, principal, idempotency_key)
    except IdempotencyConflict as exc:
        raise Problem(422, "idempotency-key-reused", "This Idempotency-Key was used for a "
                      "different request.", title="Idempotency-Key reused",
                      job=f"{PREFIX}/{exc.job_id}") from exc
    job = outcome.job
    headers = {"Location": f"{PREFIX}/{job.id}"}
    wait = _parse_wait(prefer)
    if wait is not None:
        applied = min(wait, settings.max_wait_s)
        headers["Preference-Applied"] = f"wait={applied:g}"
        if not job.terminal and applied > 0:
            job = _require_job(await queue.wait_until_finished(job.id, principal, applied,
                                                               current=job))
    if not outcome.created:
        headers["Idempotent-Replayed"] = "true"
        status = 200
    elif job.terminal:
        status = 201
    else:
        status = 202
    if not job.terminal:
        headers["Retry-After"] = "1"
    headers["ETag"] = _etag(job)
    return JSONResponse(_job_json(job), status_code=status, headers=headers)


def _parse_validate_submit(queue: Any, body: bytes, engine: str, max_points: int,
                           principal: str, idempotency_key: str | None) -> Any:
    """Parse and validate a submitted geometry and queue its job (raises the Problem)."""
    document = parse_geometry_body(body, max_points=max_points)
    validated = _validate_geometry(document)
    return queue.submit(document, engine, principal=principal, idempotency_key=idempotency_key,
                        validated=validated)


@router.get("", response_model=MeshJobPage, summary="List jobs, newest first",
            responses=_problem_responses(400, 401, 422))
def list_mesh_jobs(
    queue: QueueDep,
    principal: PrincipalDep,
    response: Response,
    limit: Annotated[int, Query(ge=1, le=100, description="Jobs per page.")] = 20,
    cursor: Annotated[str | None, Query(max_length=64, description="`next_cursor` of the "
                                        "previous page.")] = None,
    status: Annotated[JobStatusName | None,
                      Query(description="Only jobs with this status.")] = None,
) -> dict[str, Any]:
    """Your jobs, newest first, `limit` at a time; follow `links.next` (or the `Link` header)."""
    try:
        page = queue.list_jobs(principal, limit=limit, cursor=cursor, status=status)
    except ValueError as exc:
        raise Problem(400, "cursor-invalid", "The cursor is not one this server handed out.",
                      title="Invalid cursor") from exc
    query = f"limit={limit}" + (f"&status={status}" if status else "")
    links = {"self": f"{PREFIX}?{query}" + (f"&cursor={cursor}" if cursor else ""),
             "next": f"{PREFIX}?{query}&cursor={page.next_cursor}" if page.next_cursor else None}
    if links["next"]:
        response.headers["Link"] = f'<{links["next"]}>; rel="next"'
    return {"items": [_job_json(j) for j in page.items], "next_cursor": page.next_cursor,
            "links": links}


def _matches_etag(if_none_match: str | None, etag: str) -> bool:
    if not if_none_match:
        return False
    candidates = [tag.strip() for tag in if_none_match.split(",")]
    return "*" in candidates or any(tag.removeprefix("W/") == etag for tag in candidates)


@router.get("/{job_id}", response_model=MeshJob, summary="Get a job",
            responses={304: {"description": "Not modified since the `ETag` you sent."},
                       **_problem_responses(401, 404, 422)})
def get_mesh_job(
    job_id: JobIdDep,
    queue: QueueDep,
    principal: PrincipalDep,
    if_none_match: Annotated[str | None, Header(description="An `ETag` from an earlier "
                                                "response: 304 if the job has not changed.")]
    = None,
) -> Response:
    """Status, progress, timings, error and links of one job. Poll it with `If-None-Match`,
    or follow `links.events`."""
    job = _require_job(queue.get(job_id, principal))
    headers = {"ETag": _etag(job), "Cache-Control": "no-cache"}
    if not job.terminal:
        headers["Retry-After"] = "1"
    if _matches_etag(if_none_match, headers["ETag"]):
        return Response(status_code=304, headers=headers)
    return JSONResponse(_job_json(job), headers=headers)


def _format_from_accept(accept: str | None) -> str | None:
    """The format the ``Accept`` header prefers; ``msh41`` when it accepts anything.

    Formats sharing a media type (the text formats may all be ``text/plain``) resolve to the
    first in :data:`FORMAT_NAMES` order.
    """
    if not accept:
        return "msh41"
    candidates = []  # (media type without parameters, format)
    for name in FORMAT_NAMES:
        info = mesher_core.FORMATS.get(name)
        if info is not None:
            candidates.append((info.media_type.split(";")[0].strip().lower(), name))
    ranked = []
    for position, item in enumerate(accept.split(",")):
        media, *params = [part.strip() for part in item.split(";")]
        quality = 1.0
        for param in params:
            key, _, value = param.partition("=")
            if key.strip().lower() == "q":
                try:
                    quality = float(value)
                except ValueError:
                    quality = 0.0
        if quality > 0 and media:
            ranked.append((-quality, position, media.lower()))
    for _, _, media in sorted(ranked):
        if media in ("*/*", "application/octet-stream"):
            return "msh41"
        kind, _, subtype = media.partition("/")
        for candidate, name in candidates:
            if candidate == media or (subtype == "*" and candidate.startswith(kind + "/")):
                return name
    return None


def _no_mesh(job: JobRecord) -> Problem:
    if job.terminal:
        return Problem(409, "job-has-no-result", f"The job {job.status}; it has no result.",
                       title="No result", job_status=job.status)
    return Problem(409, "job-not-finished", f"The job is {job.status}; its result is not "
                   "ready yet.", title="Job not finished", job_status=job.status,
                   headers={"Retry-After": "1"})


def _corrupted(job: JobRecord) -> Problem:
    _log.error("stored result of job %s fails its checksum", job.id)
    return Problem(500, "result-corrupted", "The stored result of this job is damaged.",
                   title="Result corrupted")


def _example_mesh() -> mesher_core.Mesh:
    """Two triangles filling a unit square: the mesh the download examples are written from."""
    import numpy as np

    return mesher_core.Mesh(
        points=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        triangles=np.array([[0, 1, 2], [0, 2, 3]]),
        boundary_edges={"outer": np.array([[0, 1], [1, 2], [2, 3], [3, 0]])},
        curve_kinds={"outer": "boundary"}, cell_data={}, info={})


def _mesh_download_response() -> dict[str, Any]:
    """The 200 response of the download: every media type served, with the formats served
    as each and an example of each format (written by the mesher's own writers from a
    two-triangle mesh, so the examples cannot drift from what is served)."""
    from mesher_core.io import mesh_to_bytes

    mesh = _example_mesh()
    content: dict[str, dict[str, Any]] = {}
    for name in FORMAT_NAMES:
        info = mesher_core.FORMATS[name]
        media = info.media_type.split(";")[0].strip()
        entry = content.setdefault(media, {"formats": [], "examples": {}})
        entry["formats"].append(name)
        query = f"`format={name}` ({info.description}, `{info.extension}`)"
        if info.binary:
            entry["examples"][name] = {"summary": info.description, "description":
                                       f"{query}: binary; no inline example."}
            continue
        data = mesh_to_bytes(mesh, name).decode("utf-8")
        value: Any = json.loads(data) if media == "application/json" else data
        entry["examples"][name] = {"summary": f"{info.description}: a two-triangle square",
                                   "description": query, "value": value}
    described = {}
    for media, entry in content.items():
        formats = entry["formats"]
        if media == "application/json":
            schema: dict[str, Any] = {
                "type": "object", "description": "A `frod.mesh/1` document.",
                "required": ["format", "points", "triangles"],
                "properties": {"format": {"const": "frod.mesh/1"},
                               "points": {"type": "array", "items": {
                                   "type": "array", "items": {"type": "number"}}},
                               "triangles": {"type": "array", "items": {
                                   "type": "array", "items": {"type": "integer"}}}}}
        elif mesher_core.FORMATS[formats[0]].binary:
            schema = {"type": "string", "format": "binary"}
        else:
            schema = {"type": "string"}
        schema["description"] = (schema.get("description", "") + " Served for "
                                 + ", ".join(f"`format={f}`" for f in formats) + ".").strip()
        described[media] = {"schema": schema, "examples": entry["examples"]}
    table = "; ".join(f"`{name}`: `{mesher_core.FORMATS[name].media_type}`"
                      for name in FORMAT_NAMES)
    return {"description": "The mesh file, as an attachment named `{job id}{extension}`. The "
                           f"media type depends on the format: {table}.",
            "headers": {
                "Content-Disposition": {"description": "`attachment; filename=\"{job id}"
                                                       "{extension}\"`",
                                        "schema": {"type": "string"}},
                "ETag": {"description": "Names the stored mesh and the format.",
                         "schema": {"type": "string"}}},
            "content": described}


@router.get("/{job_id}/mesh", summary="Download the mesh", response_class=Response,
            responses={200: _mesh_download_response(),
                       **_problem_responses(401, 404, 406, 409, 422)})
async def download_mesh(
    job_id: JobIdDep,
    queue: QueueDep,
    principal: PrincipalDep,
    format: Annotated[FormatName | None, Query(
        description="Gmsh MSH 4.1 or 2.2, VTK XML (`vtu`) or legacy (`vtk`), JSON, an "
        "OpenFOAM polyMesh extruded one cell thick (`openfoam`, `.tar.gz`) or SU2 (`su2`). "
        "Without it the `Accept` header decides (default `msh41`).")] = None,
    accept: Annotated[str | None, Header(include_in_schema=False)] = None,
) -> Response:
    """The finished mesh in the format asked for; 409 while the job has not succeeded."""
    fmt = format or _format_from_accept(accept)
    try:
        # One hop off the event loop: the job, then (if it has a mesh) its verified file.
        job, path, data = await run_in_threadpool(_job_mesh_file_and_data, queue, job_id,
                                                  principal, fmt)
    except ResultCorrupted as exc:
        raise _corrupted(exc.args[1]) from exc
    if fmt is None:
        raise Problem(406, "format-not-acceptable", "None of the media types in Accept is a "
                      "mesh format this server writes; use ?format=.", title="Not acceptable",
                      formats=list(FORMAT_NAMES))
    if job.status != "succeeded":
        raise _no_mesh(job)
    info = mesher_core.FORMATS[fmt]
    checksum = job.result["files"]["mesh"]["sha256"]
    filename = f"{job.id}{info.extension}"
    headers = {"ETag": f'"{checksum[:32]}.{fmt}"',
               "Cache-Control": "private, max-age=31536000, immutable"}
    if data is None:
        return FileResponse(path, media_type=info.media_type, filename=filename,
                            headers=headers)
    # Job ids and extensions are plain ASCII: the header FileResponse would write.
    headers["Content-Disposition"] = f'attachment; filename="{filename}"'
    return Response(data, media_type=info.media_type, headers=headers)


#: Meshes up to this size are sent from memory in one piece; larger ones stream from the file.
_IN_MEMORY_DOWNLOAD_BYTES = 16 * 1024 * 1024


def _job_mesh_file_and_data(queue: Any, job_id: str, principal: str, fmt: str | None
                            ) -> tuple[JobRecord, Any, bytes | None]:
    """The job (or the 404 Problem), and for a succeeded job asked for a known format the
    verified file of ``fmt`` with its bytes when small enough to send in one piece.

    Raises
    ------
    ResultCorrupted
        With the job as its second argument.
    """
    job = _require_job(queue.get(job_id, principal))
    if fmt is None or job.status != "succeeded":
        return job, None, None
    try:
        path = queue.mesh_file(job, fmt)
    except ResultCorrupted as exc:
        raise ResultCorrupted(str(exc), job) from exc
    try:
        if path.stat().st_size <= _IN_MEMORY_DOWNLOAD_BYTES:
            return job, path, path.read_bytes()
    except FileNotFoundError:
        pass  # replaced meanwhile: stream the path, FileResponse reports what it finds
    return job, path, None


@router.get("/{job_id}/report", summary="Get the quality report",
            responses={200: {"description": "Quality report of the mesh (angles, aspect "
                             "ratios, the method's certificate) as made by the mesher.",
                             "content": {"application/json": {"schema": {"type": "object"}}}},
                       **_problem_responses(401, 404, 409, 422)})
async def get_report(job_id: JobIdDep, queue: QueueDep, principal: PrincipalDep) -> Response:
    """Mesh quality of a succeeded job; 409 while it has not succeeded."""
    job = _require_job(await run_in_threadpool(queue.get, job_id, principal))
    if job.status != "succeeded":
        raise _no_mesh(job)
    try:
        report = await run_in_threadpool(queue.report, job)
    except ResultCorrupted as exc:
        raise _corrupted(job) from exc
    return JSONResponse(report)


def _zoom_target(zoom: str | None) -> str | tuple[float, ...] | None:
    """``?zoom=``: a box when it is four comma separated numbers (curve names have no comma)."""
    if zoom is None:
        return None
    parts = zoom.split(",")
    if len(parts) == 4:
        try:
            return tuple(float(part) for part in parts)
        except ValueError:
            pass
    return zoom


def _render_preview(path: Any, color_by: str, zoom: str | None, width: int) -> bytes:
    mesh = read_json_mesh(path)
    buffer = io.BytesIO()
    try:
        write_preview_svg(mesh, buffer, color_by=color_by, zoom=_zoom_target(zoom), width=width)
    except ValueError as exc:
        raise Problem(422, "request-invalid", str(exc), title="Invalid request",
                      errors=[{"in": "query", "name": "zoom", "pointer": "/zoom",
                               "detail": str(exc)}]) from exc
    return buffer.getvalue()


@router.get("/{job_id}/preview.svg", summary="Get a picture of the mesh (SVG)",
            responses={200: {"description": "The mesh with its boundary curves by name, cells "
                             "coloured by a quality measure, and a legend. The nested "
                             "`<svg id=\"mesh\">` has the framed world rectangle as viewBox.",
                             "content": {"image/svg+xml": {"schema": {"type": "string"}}}},
                       **_problem_responses(401, 404, 409, 422)})
async def get_preview(
    job_id: JobIdDep,
    queue: QueueDep,
    principal: PrincipalDep,
    color_by: Annotated[Literal["max_angle", "min_angle", "area_ratio", "aspect_ratio"], Query(
        description="The measure the cells are coloured by (`area_ratio`: a cell's largest "
        "area ratio to a neighbour).")] = "max_angle",
    zoom: Annotated[str | None, Query(
        max_length=200, description="A curve name, to frame that curve with a margin "
        "(`aerofoil`), or a box `x0,y0,x1,y1` to frame (a trailing edge: `0.9,-0.05,1.1,0.05`)."
        " Without it the whole mesh.")] = None,
    width: Annotated[int, Query(ge=200, le=4000, description="Width in pixels.")] = 1200,
) -> Response:
    """An SVG picture of a succeeded job's mesh, for pipelines and documents."""
    job = _require_job(await run_in_threadpool(queue.get, job_id, principal))
    if job.status != "succeeded":
        raise _no_mesh(job)
    try:
        path = await run_in_threadpool(queue.mesh_file, job, "json")
    except ResultCorrupted as exc:
        raise _corrupted(job) from exc
    svg = await run_in_threadpool(_render_preview, path, color_by, zoom, width)
    checksum = job.result["files"]["mesh"]["sha256"]
    variant = hashlib.sha256(f"{color_by}|{zoom}|{width}".encode()).hexdigest()[:8]
    return Response(svg, media_type="image/svg+xml", headers={
        "ETag": f'"{checksum[:32]}.svg.{variant}"',
        "Cache-Control": "private, max-age=31536000, immutable",
        # Opened on its own the picture is a document: it needs nothing, runs nothing.
        "Content-Security-Policy": "default-src 'none'; frame-ancestors 'none'",
        "X-Content-Type-Options": "nosniff"})


def _sse(event: str, data: Any, event_id: int | None = None) -> str:
    lines = [f"event: {event}"]
    if event_id is not None:
        lines.append(f"id: {event_id}")
    lines.append("data: " + json.dumps(data, separators=(",", ":")))
    return "\n".join(lines) + "\n\n"


def _event_schema(event: str, data_schema: dict[str, Any], data_description: str,
                  *, numbered: bool = True) -> dict[str, Any]:
    """One kind of Server-Sent Event, as the fields an event stream parser yields."""
    properties: dict[str, Any] = {
        "event": {"const": event},
        "data": {"type": "string", "contentMediaType": "application/json",
                 "contentSchema": data_schema, "description": data_description},
        "id": {"type": "string", "pattern": "^[0-9]+$",
               "description": "The job's version: send it back as `Last-Event-ID` to resume."},
        "retry": {"type": "integer", "minimum": 0}}
    return {"title": f"{event} event", "type": "object",
            "required": ["event", "data", *(["id"] if numbered else [])],
            "properties": properties}


_EVENT_EXAMPLE_JOB = {**MeshJob.model_config["json_schema_extra"]["examples"][0]}  # type: ignore[index]
_EVENTS_RESPONSE: dict[str, Any] = {
    "description": (
        "A stream of Server-Sent Events (each event below is one `event:`/`id:`/`data:` "
        "record, its `data` one line of JSON). The stream opens with `retry: 1000`, then sends "
        "a `status` event with the whole job at each change of status and `progress` events "
        "in between (`: keep-alive` comments while nothing happens). It ends after the "
        "`status` event of the job's end, or with a `deleted` event if the job is deleted "
        "meanwhile. For example:\n\n"
        "```\nretry: 1000\n\nevent: status\nid: 2\ndata: {\"id\":\"Vx3j...\",\"status\":"
        "\"running\",...}\n\nevent: progress\nid: 3\ndata: {\"stage\":\"rows\",\"rows\":"
        "12,\"nodes\":2210,\"triangles\":0}\n\nevent: status\nid: 5\ndata: {\"id\":"
        "\"Vx3j...\",\"status\":\"succeeded\",...}\n\n```"),
    "content": {"text/event-stream": {
        "schema": {"description": "One event of the stream.", "oneOf": [
            _event_schema("status", {"$ref": "#/components/schemas/MeshJob"},
                          "The job (as `GET /v1/mesh-jobs/{job_id}` returns it)."),
            _event_schema("progress", {"$ref": "#/components/schemas/JobProgress"},
                          "The job's progress."),
            # A parser carries the last id over to an event without one: id may appear.
            _event_schema("deleted", {"type": "object", "required": ["id"],
                                      "properties": {"id": {"type": "string"}}},
                          "The id of the job, deleted while followed.", numbered=False)]},
        "examples": {
            "status": {"summary": "A status event (the job ended)", "value": {
                "event": "status", "id": "5",
                "data": json.dumps(_EVENT_EXAMPLE_JOB, separators=(",", ":"))}},
            "progress": {"summary": "A progress event", "value": {
                "event": "progress", "id": "3", "data": json.dumps(
                    {"stage": "rows", "rows": 12, "nodes": 2210, "triangles": 0},
                    separators=(",", ":"))}},
            "deleted": {"summary": "The job was deleted while followed", "value": {
                "event": "deleted", "data": '{"id":"Vx3jP0a6XkQWw8c0sQ2ZJg"}'}}}}},
}


@router.get("/{job_id}/events", summary="Follow a job (Server-Sent Events)",
            response_class=Response,
            responses={200: _EVENTS_RESPONSE,
                       204: {"description": "The job ended before the event in Last-Event-ID "
                             "(tells an EventSource to stop reconnecting)."},
                       **_problem_responses(401, 404, 422)})
async def job_events(
    job_id: JobIdDep,
    queue: QueueDep,
    principal: PrincipalDep,
    last_event_id: Annotated[str | None, Header(description="Resume after this event id.")]
    = None,
) -> Response:
    """Live status and progress of one job, until it ends."""
    job = _require_job(await run_in_threadpool(queue.get, job_id, principal))
    since = int(last_event_id) if last_event_id and last_event_id.isdigit() else 0
    if job.terminal and since >= job.version:
        return Response(status_code=204)

    async def stream() -> AsyncIterator[str]:
        yield "retry: 1000\n\n"
        status = None
        last: JobRecord | None = None
        async for current in queue.events(job_id, principal, since_version=since):
            if current is None:
                yield ": keep-alive\n\n"
                continue
            last = current
            if current.status != status:
                status = current.status
                yield _sse("status", _job_json(current), current.version)
            else:
                yield _sse("progress", dict(current.progress), current.version)
        if last is None or not last.terminal:
            # The stream ended because the job was deleted under it: say so.
            yield _sse("deleted", {"id": job_id})

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


@router.delete("/{job_id}", summary="Cancel or delete a job",
               responses={200: {"description": "The job was queued or running and is now "
                                "canceled.", "model": MeshJob},
                          202: {"description": "Cancellation asked; the job is stopping.",
                                "model": MeshJob},
                          204: {"description": "The finished job and its files are deleted."},
                          **_problem_responses(401, 403, 404, 422)})
async def delete_mesh_job(job_id: JobIdDep, queue: QueueDep, principal: PrincipalDep) -> Response:
    """Cancel a queued or running job (a running job's process stops within a second), or
    delete a finished job with its results."""
    job = _require_job(await run_in_threadpool(queue.get, job_id, principal))
    if job.terminal:
        try:
            deleted = await run_in_threadpool(queue.delete, job_id, principal)
        except JobNotFinished as exc:
            raise Problem(409, "job-not-finished", "The job started again meanwhile; cancel "
                          "it first.", title="Job not finished", job_status=exc.status) from exc
        if not deleted:
            raise _not_found()
        return Response(status_code=204)
    job = _require_job(await run_in_threadpool(queue.cancel, job_id, principal))
    if not job.terminal:
        job = _require_job(await queue.wait_until_finished(job_id, principal, 2.0))
    status = 200 if job.terminal else 202
    return JSONResponse(_job_json(job), status_code=status, headers={"ETag": _etag(job)})
