"""Mesh output: Gmsh MSH 4.1 / 2.2, VTK XML (``.vtu``) and legacy (``.vtk``), JSON,
OpenFOAM polyMesh (``.tar.gz``) and SU2.

Public API
----------
FORMATS                          name -> :class:`FormatInfo` (extension, media type)
format_for_path(path)            format name from a file extension
write_mesh(mesh, target, fmt)    write to a path (atomically) or a binary file object
mesh_to_bytes(mesh, fmt)         the file contents as bytes
read_json_mesh(source)           read a ``frod.mesh/1`` JSON document back into a Mesh
write_preview_svg(mesh, target)  an SVG picture: cells coloured by quality, curves by name
write_openfoam(mesh, stream, span)   the ``openfoam`` writer with a span other than
                                     DEFAULT_OPENFOAM_SPAN (1.0)

Every writer is ours (no meshio): it streams chunks of rows formatted in C, so a
10^6-triangle mesh is written in a few seconds, and prints floats in shortest
round-trip form (the ``.vtu`` writer stores raw doubles), so nothing is lost. The file
layouts are described in the private modules ``_gmsh``, ``_vtk``, ``_json``,
``_openfoam`` and ``_su2``.
"""

from ._formats import FORMATS, FormatInfo, format_for_path, mesh_to_bytes, write_mesh
from ._json import read_json_mesh
from ._svg import write_preview_svg
from ._openfoam import DEFAULT_OPENFOAM_SPAN, write_openfoam

__all__ = ["DEFAULT_OPENFOAM_SPAN", "FORMATS", "FormatInfo", "format_for_path",
           "mesh_to_bytes", "read_json_mesh", "write_mesh", "write_openfoam", "write_preview_svg"]
