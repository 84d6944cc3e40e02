"""RFC 9457 problem details: the one error format of the service.

Every error response, including the ones FastAPI and Starlette produce themselves (request
validation, unknown route, wrong method, unhandled exceptions), is an
``application/problem+json`` document with ``type``, ``title``, ``status``, ``detail`` and
``instance``, plus extension members where a problem has more to say (``errors``, ``curve``,
``point``, ``pointer``, ``job_status``...). Unhandled exceptions are logged with their traceback
on the server and answered with a 500 that carries none of it.
"""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any, Mapping

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from .security import NON_HTML_CSP, SECURITY_HEADERS

__all__ = [
    "PROBLEM_MEDIA_TYPE",
    "PROBLEM_TYPE_BASE",
    "PROBLEM_TYPES",
    "Problem",
    "install_problem_handlers",
    "problem_body",
    "problem_response",
]

PROBLEM_MEDIA_TYPE = "application/problem+json"
#: Problem types are relative references under this path; ``GET /problems/{slug}`` describes each.
PROBLEM_TYPE_BASE = "/problems/"

_log = logging.getLogger("service.problems")

#: Every problem type the service answers with: slug -> (title, when it happens).
PROBLEM_TYPES: dict[str, tuple[str, str]] = {
    "body-too-large": ("Content too large", "The request body is over FROD_MAX_BODY_BYTES."),
    "cursor-invalid": ("Invalid cursor", "The pagination cursor was not made by this server."),
    "engine-unavailable": ("Engine unavailable", "The engine asked for is not installed."),
    "format-not-acceptable": ("Not acceptable", "Accept names no mesh format; use ?format=."),
    "geometry-invalid": ("Invalid geometry", "The body is not a valid frod.geometry/1 "
                         "document; `curve`, `point` and `pointer` say where."),
    "geometry-too-large": ("Geometry too large", "The geometry has more points than "
                           "FROD_MAX_POINTS."),
    "idempotency-key-invalid": ("Invalid Idempotency-Key", "The key is empty, too long or "
                                "not visible ASCII."),
    "idempotency-key-reused": ("Idempotency-Key reused", "The key was used before for a "
                               "different request; `job` is the job it made."),
    "internal-error": ("Internal server error", "A bug; the server log has the details."),
    "job-crashed": ("Job process crashed", "The job's process died (signal or exit status "
                    "in `detail`)."),
    "job-has-no-result": ("No result", "The job failed or was canceled: it has no mesh."),
    "job-interrupted": ("Job interrupted", "The server stopped twice while the job ran."),
    "job-not-finished": ("Job not finished", "The job is queued or running."),
    "job-not-found": ("Job not found", "No job has this id (or it is someone else's)."),
    "job-start-failed": ("Job could not start", "The server could not start a job process."),
    "job-timeout": ("Job timed out", "The job ran longer than FROD_JOB_TIMEOUT_S."),
    "json-too-deep": ("JSON nested too deeply", "The body is well-formed JSON, but nests arrays "
                      "or objects deeper than the parser goes (a geometry needs four levels)."),
    "key-read-only": ("Read-only API key", "The API key has the 'ro' scope: it may only read."),
    "malformed-json": ("Malformed JSON", "The body is not JSON."),
    "mesh-limit-exceeded": ("Mesh too large", "The mesh would have more triangles than "
                            "FROD_MAX_TRIANGLES."),
    "meshing-failed": ("Meshing failed", "The mesher refused the job."),
    "not-ready": ("Service Unavailable", "A readiness check failed."),
    "queue-unavailable": ("Job queue unavailable", "The job store (Redis, or the database) "
                          "cannot be reached; retry after `Retry-After` seconds."),
    "request-invalid": ("Invalid request", "A query parameter or header is invalid; see "
                        "`errors`."),
    "result-corrupted": ("Result corrupted", "A stored result fails its checksum."),
    "storage-full": ("Insufficient storage", "The data folder is full: the job or file could "
                     "not be stored, and nothing partial was kept."),
    "too-many-jobs": ("Too many active jobs", "The API key already has "
                      "FROD_MAX_ACTIVE_JOBS_PER_KEY jobs queued or running; retry after "
                      "`Retry-After` seconds."),
    "triangulation-failed": ("Triangulation failed", "The kernel failed on valid input: a bug."),
    "unauthorized": ("Authentication required", "Send 'Authorization: Bearer <API key>'."),
    "unsupported-media-type": ("Unsupported media type", "The body must be application/json."),
}


class Problem(Exception):
    """An error answered as a problem document.

    Parameters
    ----------
    status : int
        HTTP status code.
    slug : str or None
        Short name of the problem type (``geometry-invalid``); its ``type`` URI is
        ``/problems/<slug>``. None gives ``about:blank``, for plain HTTP errors.
    detail : str
        Explanation specific to this occurrence.
    title : str or None
        Summary of the problem type; defaults to the status code's reason phrase.
    headers : mapping, optional
        Extra response headers (``Allow``, ``WWW-Authenticate``, ``Retry-After``...).
    **extensions
        Extension members added to the document.
    """

    def __init__(self, status: int, slug: str | None, detail: str, *, title: str | None = None,
                 headers: Mapping[str, str] | None = None, **extensions: Any) -> None:
        super().__init__(detail)
        self.status = int(status)
        self.slug = slug
        self.detail = detail
        self.title = title
        self.headers = dict(headers or {})
        self.extensions = extensions

    def body(self, instance: str | None = None) -> dict[str, Any]:
        """The problem document, with ``instance`` set to the request path when given."""
        return problem_body(self.status, self.slug, self.detail, title=self.title,
                            instance=instance, **self.extensions)


def problem_body(status: int, slug: str | None, detail: str, *, title: str | None = None,
                 instance: str | None = None, **extensions: Any) -> dict[str, Any]:
    """Build a problem document as a dict (see :class:`Problem` for the parameters)."""
    body: dict[str, Any] = {
        "type": f"{PROBLEM_TYPE_BASE}{slug}" if slug else "about:blank",
        "title": title or _reason(status),
        "status": int(status),
        "detail": detail,
    }
    if instance:
        body["instance"] = instance
    for key, value in extensions.items():
        if key in body:
            raise ValueError(f"extension member {key!r} would overwrite a standard member")
        body[key] = value
    return body


def problem_response(status: int, slug: str | None, detail: str, *, title: str | None = None,
                     instance: str | None = None, headers: Mapping[str, str] | None = None,
                     **extensions: Any) -> JSONResponse:
    """A ready ``application/problem+json`` response."""
    return JSONResponse(
        problem_body(status, slug, detail, title=title, instance=instance, **extensions),
        status_code=status, headers=dict(headers or {}), media_type=PROBLEM_MEDIA_TYPE)


def _reason(status: int) -> str:
    try:
        return HTTPStatus(status).phrase
    except ValueError:
        return "Error"


def _json_pointer(location: tuple[Any, ...]) -> str:
    """RFC 6901 pointer of a FastAPI error location, relative to the part it is in."""
    parts = [str(p).replace("~", "~0").replace("/", "~1") for p in location[1:]]
    return "/" + "/".join(parts) if parts else ""


async def _on_problem(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, Problem)
    return JSONResponse(exc.body(instance=request.url.path), status_code=exc.status,
                        headers=exc.headers, media_type=PROBLEM_MEDIA_TYPE)


async def _on_http_exception(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    detail = exc.detail if isinstance(exc.detail, str) else _reason(exc.status_code)
    if exc.status_code == 404 and detail == "Not Found":
        detail = f"There is no resource at {request.url.path}."
    headers = dict(getattr(exc, "headers", None) or {})
    if exc.status_code == 405:
        if detail == "Method Not Allowed":
            detail = f"{request.method} is not allowed on {request.url.path}."
        # Starlette names only the first route that matched the path; list them all.
        headers["Allow"] = ", ".join(sorted(_allowed_methods(request)))
    return problem_response(exc.status_code, None, detail, instance=request.url.path,
                            headers=headers)


def _allowed_methods(request: Request) -> set[str]:
    allowed: set[str] = set()
    for method in ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE"):
        scope = {**request.scope, "method": method}
        if any(route.matches(scope)[0] == Match.FULL for route in request.app.router.routes):
            allowed.add(method)
    return allowed


async def _on_validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = []
    for error in exc.errors():
        location = tuple(error.get("loc", ()))
        errors.append({
            "in": str(location[0]) if location else "request",
            "name": ".".join(str(p) for p in location[1:]) or None,
            "pointer": _json_pointer(location),
            "detail": str(error.get("msg", "invalid value")),
        })
    summary = "; ".join(f"{e['in']} {e['name'] or ''}: {e['detail']}".replace("  ", " ")
                        for e in errors) or "The request is invalid."
    return problem_response(422, "request-invalid", summary, title="Invalid request",
                            instance=request.url.path, errors=errors)


async def _on_unhandled(request: Request, exc: Exception) -> JSONResponse:
    _log.error("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    # This answer is made outside every middleware (Starlette's outermost error handler), so
    # it carries the security headers itself. Starlette raises the error again once it is
    # sent, and the server then drops the connection: say so, or a client reusing it for its
    # next request would see that one fail.
    return problem_response(500, "internal-error",
                            "The server met an unexpected error; it has been logged.",
                            title="Internal server error", instance=request.url.path,
                            headers={**dict(SECURITY_HEADERS), "Connection": "close",
                                     "Content-Security-Policy": NON_HTML_CSP})


def _queue_problem(exc: Exception) -> Problem:
    """The problem answering one of the job queue's own exceptions."""
    from .queue import QueueUnavailable, StorageFull, TooManyActiveJobs

    if isinstance(exc, TooManyActiveJobs):
        return Problem(429, "too-many-jobs", f"This API key has {exc.active} jobs queued or "
                       f"running; the limit is {exc.limit}. Retry when one has finished.",
                       title="Too many active jobs", limit=exc.limit,
                       headers={"Retry-After": str(exc.retry_after_s)})
    if isinstance(exc, StorageFull):
        _log.error("data folder full: %s", exc)
        return Problem(507, "storage-full", f"The server's data folder is full ({exc}); "
                       "nothing was stored. Retry later.", title="Insufficient storage",
                       headers={"Retry-After": "30"})
    assert isinstance(exc, QueueUnavailable)
    _log.error("job queue unavailable: %s", exc)
    return Problem(503, "queue-unavailable", "The job queue cannot be reached right now; "
                   "retry later.", title="Job queue unavailable", headers={"Retry-After": "5"})


async def _on_queue_error(request: Request, exc: Exception) -> JSONResponse:
    return await _on_problem(request, _queue_problem(exc))


def install_problem_handlers(app: FastAPI) -> None:
    """Make every error of ``app`` a problem document."""
    from .queue import QueueUnavailable, StorageFull, TooManyActiveJobs

    app.add_exception_handler(Problem, _on_problem)
    app.add_exception_handler(StarletteHTTPException, _on_http_exception)
    app.add_exception_handler(RequestValidationError, _on_validation_error)
    for queue_error in (QueueUnavailable, StorageFull, TooManyActiveJobs):
        app.add_exception_handler(queue_error, _on_queue_error)
    app.add_exception_handler(Exception, _on_unhandled)
