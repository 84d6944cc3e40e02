"""FroD: the Frontal Delaunay Method for 2-D CFD meshes.

Public API
----------
load_geometry(source)            validate a ``frod.geometry/1`` document (path, str or dict)
generate(geometry, engine=...)   mesh it: ``"frod"`` (default) or the ``"triangle"`` baseline
quality(mesh, tolerance)         quality report and the paper's certificate
write_mesh(mesh, target, fmt)    Gmsh MSH 4.1/2.2, VTK (.vtu/.vtk), JSON
Mesh, Geometry                   the immutable data models
MesherError and subclasses       see :mod:`mesher_core._exceptions` (also LargeMeshWarning)
"""

from ._exceptions import (
    EngineUnavailable,
    GeometryError,
    LargeMeshWarning,
    MesherError,
    MeshingCancelled,
    MeshLimitExceeded,
    TriangulationError,
)
from ._mesh import Mesh
from ._geometry import BoundaryGraph, Curve, Geometry, Layers, load_geometry
from .io import FORMATS, format_for_path, write_mesh
from ._quality import cell_quality, quality
from ._engine import ENGINES, Progress, available_engines, generate

__all__ = [
    "BoundaryGraph",
    "Curve",
    "ENGINES",
    "EngineUnavailable",
    "FORMATS",
    "Geometry",
    "GeometryError",
    "LargeMeshWarning",
    "Layers",
    "Mesh",
    "MesherError",
    "MeshingCancelled",
    "MeshLimitExceeded",
    "Progress",
    "TriangulationError",
    "available_engines",
    "cell_quality",
    "format_for_path",
    "generate",
    "load_geometry",
    "quality",
    "write_mesh",
]
