"""FroD HTTP meshing service.

``service.app.create_app`` builds the FastAPI application, ``service.settings.Settings`` holds
its configuration (``FROD_*`` environment variables), ``service.queue`` runs the jobs and
``service.cli`` starts the server (``frod serve``) or an RQ worker (``frod worker``).
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
