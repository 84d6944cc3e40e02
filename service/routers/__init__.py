"""HTTP routers: ``mesh_jobs`` (the ``/v1`` API) and ``health`` (operations)."""

from . import health, mesh_jobs

__all__ = ["health", "mesh_jobs"]
