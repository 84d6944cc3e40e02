"""Configuration of the meshing service, read from ``FROD_*`` environment variables.

Every field of :class:`Settings` maps to one environment variable: ``data_dir`` is
``FROD_DATA_DIR``, ``max_concurrent_jobs`` is ``FROD_MAX_CONCURRENT_JOBS`` and so on. List
fields (``FROD_API_KEYS``, ``FROD_CORS_ORIGINS``) take comma separated values.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

__all__ = ["Settings"]


def _default_concurrency() -> int:
    return os.cpu_count() or 1


class Settings(BaseSettings):
    """Service settings.

    Parameters
    ----------
    data_dir : Path
        Folder of the embedded job store (SQLite database, geometries, results). Created on start.
    backend : {"embedded", "rq"}
        ``embedded`` runs jobs in processes supervised by the server itself; ``rq`` hands them to
        RQ workers through Redis.
    redis_url : str
        Redis connection URL of the ``rq`` backend.
    redis_namespace : str
        Prefix of every Redis key of the ``rq`` backend, and the name of its RQ queue; several
        services can share one Redis under different namespaces.
    max_body_bytes : int
        Largest accepted request body; larger ones get 413 before any parsing.
    max_points : int
        Largest number of boundary points in one geometry.
    max_triangles : int
        Largest mesh a job may produce; a job that would exceed it fails cleanly.
    job_timeout_s : float
        Wall-clock limit of one job run; its process is killed when it is exceeded.
    job_memory_mb : int
        Address-space limit of each job process in MiB (default 4096; 0: none). A job that
        needs more fails with ``memory-limit-exceeded`` instead of exhausting the machine.
    max_concurrent_jobs : int
        Number of job processes that may run at once (default: the number of CPUs). With the
        ``rq`` backend the number of ``frod worker`` processes sets it instead.
    api_keys : list of SecretStr
        Accepted ``Authorization: Bearer`` keys, each ``KEY[:SCOPE[:ACCOUNT]]``
        (``FROD_API_KEYS="k3y1,k3y2:ro,k3y3:rw:team-a,k3y4:ro:team-a"``). Scope ``rw`` (the
        default) may do anything, ``ro`` may only read: its ``POST`` or ``DELETE`` gets 403.
        Jobs belong to the key that submitted them, or to its account: keys naming the same
        account see the same jobs. The service keeps only SHA-256 digests of the keys: the app
        replaces them by :attr:`api_key_hashes` when it is built, and an app built from the
        environment (``frod serve``) removes ``FROD_API_KEYS`` from it once read, so job
        processes never see the keys. With neither this nor :attr:`api_key_hashes` set (the
        default), authentication is off.
    api_key_hashes : list of str
        Accepted keys given by their SHA-256 digest (64 hexadecimal digits, from
        ``printf %s "$KEY" | sha256sum``) with the same optional ``:SCOPE[:ACCOUNT]``
        (``FROD_API_KEY_HASHES="9f86d0...0a08:ro:team-a"``), so a deployment need never store
        the keys themselves.
    max_active_jobs_per_key : int or None
        How many jobs one API key (or, with authentication off, all anonymous callers together)
        may have queued or running at once; one more submission gets 429 with ``Retry-After``.
        None (the default) sets no limit.
    cors_origins : list of str
        Origins allowed to call the API from a browser (``*`` for any). Empty: no CORS headers.
    max_wait_s : float
        Upper bound of ``Prefer: wait=N`` on job submission.
    job_start_method : {"forkserver", "spawn"}
        How job processes are started. ``forkserver`` forks each job from a clean server process
        that has the mesher already imported, so a job starts in milliseconds instead of the
        interpreter start-up time of ``spawn``.
    job_process_max_jobs : int
        How many jobs one embedded job process may run, one after the other (default 50; 1:
        a fresh process for every job). A process runs one job at a time whatever this says,
        so a crash, a time limit or a cancellation still ends only its own job; a process is
        given another only after a job that succeeded, and not once its address space grew
        by more than 512 MiB. Reuse saves each job a fork and a fresh process's first page
        faults.
    examples_dir : Path or None
        Folder of the example geometries ``GET /v1/examples`` lists (``*.json`` documents).
        Default: the project's shared ``geometries`` folder when the service runs from a
        checkout, else the copies packaged with the service.
    test_hook : str or None
        TEST ONLY. ``path/to/file.py:function`` of a replacement for ``mesher_core.generate`` run
        inside job processes, used by the test-suite to inject slow, crashing or uncooperative
        jobs. Never set it in production.
    """

    model_config = SettingsConfigDict(env_prefix="FROD_", extra="ignore")

    data_dir: Path = Path("data")
    backend: Literal["embedded", "rq"] = "embedded"
    redis_url: str = "redis://127.0.0.1:6379/0"
    redis_namespace: str = Field(default="frod", pattern=r"^[A-Za-z0-9_-]{1,64}$")
    max_body_bytes: int = Field(default=16 * 1024 * 1024, ge=1024)
    max_points: int = Field(default=200_000, ge=3)
    max_triangles: int = Field(default=5_000_000, ge=1)
    job_timeout_s: float = Field(default=600.0, gt=0)
    job_memory_mb: int = Field(default=4096, ge=0)
    max_concurrent_jobs: int = Field(default_factory=_default_concurrency, ge=1)
    api_keys: Annotated[list[SecretStr], NoDecode] = Field(default_factory=list)
    api_key_hashes: Annotated[list[str], NoDecode] = Field(default_factory=list, repr=False)
    max_active_jobs_per_key: int | None = Field(default=None, ge=1)
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)
    max_wait_s: float = Field(default=60.0, ge=0, le=60)
    job_start_method: Literal["forkserver", "spawn"] = "forkserver"
    job_process_max_jobs: int = Field(default=50, ge=1)
    examples_dir: Path | None = None
    test_hook: str | None = None

    @field_validator("api_keys", "api_key_hashes", "cors_origins", mode="before")
    @classmethod
    def _split_comma_separated(cls, value: object) -> object:
        # Environment variables carry lists as "a,b,c"; Python callers may pass real lists.
        if isinstance(value, str):
            return [item.strip() for item in value.split(",") if item.strip()]
        return value

    @field_validator("api_key_hashes")
    @classmethod
    def _check_key_hashes(cls, value: list[str]) -> list[str]:
        from .security import parse_hashed_key

        for entry in value:
            parse_hashed_key(entry)  # raises ValueError, reported as a settings error
        return value

    @property
    def auth_enabled(self) -> bool:
        """Whether requests to ``/v1`` need a bearer key."""
        return bool(self.api_keys or self.api_key_hashes)
