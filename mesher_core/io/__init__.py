"""Mesh output: Gmsh MSH 4.1 / 2.2, VTK XML (``.vtu``) and legacy (``.vtk``), JSON.

Public API
----------
FORMATS                          name -> :class:`FormatInfo` (extension, media type)
format_for_path(path)            format name from a file extension
write_mesh(mesh, target, fmt)    write to a path (atomically) or a binary file object
mesh_to_bytes(mesh, fmt)         the file contents as bytes
read_json_mesh(source)           read a ``frod.mesh/1`` JSON document back into a Mesh

Every writer is ours (no meshio): it streams chunks of rows formatted in C, so a
10^6-triangle mesh is written in a few seconds, and prints floats in shortest
round-trip form (the ``.vtu`` writer stores raw doubles), so nothing is lost. The file
layouts are described in the private modules ``_gmsh``, ``_vtk`` and ``_json``.
"""

from ._formats import FORMATS, FormatInfo, format_for_path, mesh_to_bytes, write_mesh
from ._json import read_json_mesh

__all__ = ["FORMATS", "FormatInfo", "format_for_path", "mesh_to_bytes", "read_json_mesh",
           "write_mesh"]
