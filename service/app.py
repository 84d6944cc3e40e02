"""The FastAPI application of the meshing service: :func:`create_app` builds one.

Run it with ``frod serve`` (or ``python -m service serve``); tests and embedders call
``create_app(Settings(...))`` directly.
"""

from __future__ import annotations

import logging
import os
from contextlib import asynccontextmanager
from typing import AsyncIterator

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware

from . import __version__
from .middleware import BodySizeLimitMiddleware, SecurityHeadersMiddleware
from .problems import PROBLEM_TYPE_BASE, PROBLEM_TYPES, Problem, install_problem_handlers
from .queue import JobQueue, create_queue
from .routers import examples, health, mesh_jobs, web
from .security import hashed_settings
from .settings import Settings

__all__ = ["create_app"]

_log = logging.getLogger("service")

_DESCRIPTION = """\
Meshes 2-D CFD geometries (`frod.geometry/1` documents) with the Frontal Delaunay Method.

Submit a geometry to `POST /v1/mesh-jobs`: it is validated at once, then meshed in the background.
Follow the job at its `Location` (poll with `If-None-Match`, or stream `…/events`), then download
the mesh as Gmsh MSH 4.1/2.2, VTK or JSON, and its quality report. Every error is an RFC 9457
problem document (`application/problem+json`).
"""


def create_app(settings: Settings | None = None, *, queue: JobQueue | None = None) -> FastAPI:
    """Build the service.

    Parameters
    ----------
    settings : Settings, optional
        Configuration; read from the ``FROD_*`` environment when omitted (and then
        ``FROD_API_KEYS`` is removed from the environment, so that job processes started
        later do not inherit the keys). The app keeps a copy with the plain API keys replaced
        by their digests.
    queue : JobQueue, optional
        Job queue to use instead of the one ``settings.backend`` names (it is started and
        stopped with the app).

    Returns
    -------
    FastAPI
        The application; its job queue starts with the app's lifespan.
    """
    if settings is None:
        settings = Settings()
        os.environ.pop("FROD_API_KEYS", None)
    settings = hashed_settings(settings)
    job_queue = queue or create_queue(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        job_queue.start()
        _log.info("job queue %s started (data in %s)", type(job_queue).__name__,
                  settings.data_dir)
        try:
            yield
        finally:
            job_queue.stop()

    app = FastAPI(
        title="FroD meshing service",
        version=__version__,
        description=_DESCRIPTION,
        lifespan=lifespan,
        openapi_tags=[{"name": "mesh jobs", "description": "Meshing jobs and their results."},
                      {"name": "operations", "description": "Health and metrics."}],
    )
    app.state.settings = settings
    app.state.queue = job_queue
    install_problem_handlers(app)
    app.include_router(mesh_jobs.router)
    app.include_router(health.router)
    app.include_router(examples.router)
    app.include_router(web.router)

    @app.get(PROBLEM_TYPE_BASE + "{slug}", tags=["operations"], summary="Describe a problem type",
             include_in_schema=False)
    def describe_problem(slug: str) -> dict[str, str]:
        if slug not in PROBLEM_TYPES:
            raise Problem(404, None, f"There is no problem type {slug!r}.")
        title, description = PROBLEM_TYPES[slug]
        return {"type": PROBLEM_TYPE_BASE + slug, "title": title, "description": description}

    # Order matters: the last added runs first. CORS must wrap the size limit so that even a
    # 413 carries the CORS headers a browser needs to read it; the security headers wrap both.
    app.add_middleware(BodySizeLimitMiddleware, max_body_bytes=settings.max_body_bytes)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware, allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "DELETE", "OPTIONS"],
            allow_headers=["Authorization", "Content-Type", "Idempotency-Key", "Prefer",
                           "If-None-Match", "Last-Event-ID"],
            expose_headers=["Location", "ETag", "Retry-After", "Preference-Applied",
                            "Idempotent-Replayed", "Link", "Content-Disposition"])
    app.add_middleware(SecurityHeadersMiddleware)
    return app
