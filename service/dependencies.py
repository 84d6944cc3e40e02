"""FastAPI dependencies: the settings, the job queue, the caller's identity, the job id."""

from __future__ import annotations

import hashlib
import hmac
import re
from typing import Annotated

from fastapi import Depends, Path, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from .problems import Problem
from .queue import JobQueue
from .settings import Settings

__all__ = [
    "ANONYMOUS",
    "JOB_ID_PATTERN",
    "JobIdDep",
    "PrincipalDep",
    "QueueDep",
    "SettingsDep",
    "get_principal",
    "get_queue",
    "get_settings",
]

#: Principal of every request when API keys are off.
ANONYMOUS = "anonymous"
#: Job ids are 22 URL-safe base64 characters (128 random bits); nothing else reaches the store.
JOB_ID_PATTERN = re.compile(r"[A-Za-z0-9_-]{22}")

_bearer = HTTPBearer(auto_error=False, description="API key, required only when the server "
                     "is configured with FROD_API_KEYS.")


def get_settings(request: Request) -> Settings:
    """The settings the app was created with."""
    return request.app.state.settings


def get_queue(request: Request) -> JobQueue:
    """The app's job queue."""
    return request.app.state.queue


SettingsDep = Annotated[Settings, Depends(get_settings)]
QueueDep = Annotated[JobQueue, Depends(get_queue)]


def get_principal(settings: SettingsDep, credentials: Annotated[
        HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> str:
    """Who is calling: a digest of their API key, or :data:`ANONYMOUS` when keys are off.

    Raises
    ------
    Problem
        401 when keys are on and the request has no valid ``Authorization: Bearer`` key.
    """
    if not settings.auth_enabled:
        return ANONYMOUS
    challenge = {"WWW-Authenticate": 'Bearer realm="frod"'}
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise Problem(401, "unauthorized", "This server needs an API key: send "
                      "'Authorization: Bearer <key>'.", title="Authentication required",
                      headers=challenge)
    offered = credentials.credentials.encode("utf-8")
    # Compare against every key so the time taken does not tell which one nearly matched.
    matched = False
    for key in settings.api_keys:
        matched |= hmac.compare_digest(offered, key.get_secret_value().encode("utf-8"))
    if not matched:
        raise Problem(401, "unauthorized", "The API key is not valid.",
                      title="Authentication required",
                      headers={**challenge, "WWW-Authenticate": 'Bearer realm="frod", '
                               'error="invalid_token"'})
    return "key:" + hashlib.sha256(offered).hexdigest()[:32]


PrincipalDep = Annotated[str, Depends(get_principal)]


def get_job_id(job_id: Annotated[str, Path(description="Job id (22 URL-safe characters).",
                                           examples=["Vx3jP0a6XkQWw8c0sQ2ZJg"])]) -> str:
    """The job id of the path, if well formed; anything else is a missing job (404)."""
    if not JOB_ID_PATTERN.fullmatch(job_id):
        raise Problem(404, "job-not-found", "There is no job with this id.",
                      title="Job not found")
    return job_id


JobIdDep = Annotated[str, Depends(get_job_id)]
