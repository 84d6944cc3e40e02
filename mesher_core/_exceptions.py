"""Exceptions raised by the mesher.

The hierarchy::

    MesherError                 every error the mesher raises on purpose
    ├── GeometryError           the geometry document is invalid; names the field, curve and point
    ├── TriangulationError      the kernel could not build a valid triangulation of valid input
    ├── MeshLimitExceeded       the mesh would exceed a node or triangle budget
    ├── MeshingCancelled        the caller asked the mesher to stop
    └── EngineUnavailable       the requested engine (e.g. the optional ``triangle``) is not installed

    LargeMeshWarning            (a ``UserWarning``) the geometry asks for a very large mesh, and no
                                ``max_triangles`` budget was given to stop it

Callers at the edge (the command line, the HTTP service) catch :class:`MesherError`
and turn it into a one-line message or a problem document; anything else is a bug.
"""

from __future__ import annotations

__all__ = [
    "MesherError",
    "GeometryError",
    "TriangulationError",
    "MeshLimitExceeded",
    "MeshingCancelled",
    "EngineUnavailable",
    "LargeMeshWarning",
    "LARGE_MESH_TRIANGLES",
]

#: Estimated size above which a mesh made without a ``max_triangles`` budget is warned about
#: (:class:`LargeMeshWarning`): about a minute of meshing and 2 GB on a laptop.
LARGE_MESH_TRIANGLES = 10_000_000


class MesherError(Exception):
    """Base class of every error the mesher raises on purpose."""


class GeometryError(MesherError, ValueError):
    """A ``frod.geometry/1`` document breaks a rule of the format.

    Attributes
    ----------
    detail : str
        Human readable description of the problem, without location.
    pointer : str
        RFC 6901 JSON pointer to the offending value, e.g. ``/curves/1/points/17``.
    curve : str or None
        Name of the curve at fault, when one is.
    point : int or None
        Index of the point at fault within that curve's ``points``, when one is.
    """

    def __init__(self, detail: str, *, pointer: str = "", curve: str | None = None,
                 point: int | None = None) -> None:
        self.detail = detail
        self.pointer = pointer
        self.curve = curve
        self.point = point
        where = []
        if curve is not None:
            where.append(f"curve {curve!r}")
        if point is not None:
            where.append(f"point {point}")
        prefix = ", ".join(where)
        if not prefix and pointer:
            prefix = pointer
        super().__init__(f"{prefix}: {detail}" if prefix else detail)


class TriangulationError(MesherError):
    """The triangulation kernel failed on input it should have handled."""


class MeshLimitExceeded(MesherError):
    """The mesh would need more nodes or triangles than allowed."""


class MeshingCancelled(MesherError):
    """Meshing was cancelled by the caller between two frontal rows."""


class EngineUnavailable(MesherError):
    """The requested meshing engine is not installed."""


class LargeMeshWarning(UserWarning):
    """The geometry asks for a mesh of more than :data:`LARGE_MESH_TRIANGLES` triangles.

    Issued before the work starts, when no ``max_triangles`` budget was given: a stretched
    layer law over a finely spaced wall can ask for tens of millions of wedges, which takes
    minutes and gigabytes. The message says what the estimate comes from and what would
    make it smaller.
    """
