"""FastAPI dependencies: the settings, the job queue, the caller's identity, the job id.

They are ``async def`` because none of them blocks: FastAPI runs a plain ``def`` dependency in
its thread pool, and those hand-offs were a tenth of the server's CPU time per job.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Path, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from .problems import Problem
from .queue import JobQueue
from .security import SAFE_METHODS, identify_key, key_table
from .settings import Settings

__all__ = [
    "ANONYMOUS",
    "Caller",
    "JOB_ID_PATTERN",
    "JobIdDep",
    "PrincipalDep",
    "QueueDep",
    "SettingsDep",
    "authenticate",
    "get_principal",
    "get_queue",
    "get_request_principal",
    "get_settings",
]

#: Principal of every request when API keys are off.
ANONYMOUS = "anonymous"
#: Job ids are 22 URL-safe base64 characters (128 random bits); nothing else reaches the store.
JOB_ID_PATTERN = re.compile(r"[A-Za-z0-9_-]{22}")

_bearer = HTTPBearer(auto_error=False, description="API key, required only when the server "
                     "is configured with FROD_API_KEYS or FROD_API_KEY_HASHES. A read-only "
                     "key may only read (GET).")


async def get_settings(request: Request) -> Settings:
    """The settings the app was created with."""
    return request.app.state.settings


async def get_queue(request: Request) -> JobQueue:
    """The app's job queue."""
    return request.app.state.queue


SettingsDep = Annotated[Settings, Depends(get_settings)]
QueueDep = Annotated[JobQueue, Depends(get_queue)]


@dataclass(frozen=True)
class Caller:
    """Who is calling: the principal owning their jobs, and whether their key may only read."""

    principal: str
    read_only: bool = False


_CHALLENGE = 'Bearer realm="frod"'


def authenticate(settings: Settings,
                 credentials: HTTPAuthorizationCredentials | None) -> Caller:
    """The caller of a request with these credentials.

    The offered key is hashed and its digest compared, in constant time, with the digest of
    every configured key (:func:`service.security.identify_key`).

    Raises
    ------
    Problem
        401 when keys are on and the request has no valid ``Authorization: Bearer`` key.
    """
    if not settings.auth_enabled:
        return Caller(ANONYMOUS)
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise Problem(401, "unauthorized", "This server needs an API key: send "
                      "'Authorization: Bearer <key>'.", title="Authentication required",
                      headers={"WWW-Authenticate": _CHALLENGE})
    key = identify_key(credentials.credentials, key_table(settings))
    if key is None:
        raise Problem(401, "unauthorized", "The API key is not valid.",
                      title="Authentication required",
                      headers={"WWW-Authenticate": _CHALLENGE + ', error="invalid_token"'})
    return Caller(key.principal, read_only=key.read_only)


def get_principal(settings: SettingsDep, credentials: Annotated[
        HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> str:
    """Who is calling: their key's account or digest, or :data:`ANONYMOUS` when keys are off.

    Raises
    ------
    Problem
        401 when keys are on and the request has no valid ``Authorization: Bearer`` key.
    """
    return authenticate(settings, credentials).principal


async def get_request_principal(request: Request, settings: SettingsDep, credentials: Annotated[
        HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> str:
    """:func:`get_principal`, and a read-only key may only make safe (reading) requests.

    Every route that takes :data:`PrincipalDep` is guarded this way, so a new route that
    changes something is closed to read-only keys without having to say so.

    Raises
    ------
    Problem
        401 as for :func:`get_principal`; 403 when a read-only key asks for a change.
    """
    caller = authenticate(settings, credentials)
    if caller.read_only and request.method not in SAFE_METHODS:
        raise Problem(403, "key-read-only", f"This API key may only read; "
                      f"{request.method} needs a key with the 'rw' scope.",
                      title="Read-only API key")
    return caller.principal


PrincipalDep = Annotated[str, Depends(get_request_principal)]


async def get_job_id(job_id: Annotated[str, Path(description="Job id (22 URL-safe characters).",
                                           examples=["Vx3jP0a6XkQWw8c0sQ2ZJg"])]) -> str:
    """The job id of the path, if well formed; anything else is a missing job (404)."""
    if not JOB_ID_PATTERN.fullmatch(job_id):
        raise Problem(404, "job-not-found", "There is no job with this id.",
                      title="Job not found")
    return job_id


JobIdDep = Annotated[str, Depends(get_job_id)]
