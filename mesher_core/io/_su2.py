"""SU2 native mesh writer (ASCII ``.su2``, 2-D).

Layout: ``NDIME= 2``; ``NELEM=`` with one row ``5 a b c t`` per triangle ``t`` (VTK type 5,
counter-clockwise, 0-based node indices, the element index last); ``NPOIN=`` with one row
``x y k`` per node ``k``; ``NMARK=`` with, for every curve in the mesh's curve order, a
``MARKER_TAG=`` named after the curve and ``MARKER_ELEMS=`` followed by its edges as
``3 a b`` rows (VTK line) in the curve's direction. Wake curves are markers too: SU2 treats
them as internal boundaries when a configuration lists them under ``MARKER_INTERNAL``.
Floats are printed in shortest round-trip form.
"""

from __future__ import annotations

import re
from typing import BinaryIO

import numpy as np

from .._mesh import Mesh
from ._common import boundary_lines
from ._text import write_rows, write_text

__all__ = ["write_su2"]

_TRIANGLE, _LINE = 5, 3  # VTK cell types, which SU2 uses

#: SU2's configuration files split marker lists at white space, commas and brackets.
_MARKER_NAME = re.compile(r"[^\s,()=%;]+")


def write_su2(mesh: Mesh, stream: BinaryIO) -> None:
    """Write ``mesh`` as an SU2 native 2-D mesh (see the module docstring for the layout).

    Raises
    ------
    ValueError
        If a curve name could not be named in an SU2 configuration (white space, ``,``,
        ``(``, ``)``, ``=``, ``%`` or ``;``).
    """
    lines = boundary_lines(mesh)
    for name in lines.names:
        if not _MARKER_NAME.fullmatch(name):
            raise ValueError(f"curve name {name!r} cannot be an SU2 marker: it must not "
                             "contain white space or any of , ( ) = % ;")
    triangles = np.asarray(mesh.triangles, dtype=np.int64)
    write_text(stream, f"NDIME= 2\nNELEM= {mesh.n_triangles}\n")
    write_rows(stream, f"{_TRIANGLE} %d %d %d %d\n",
               [triangles, np.arange(mesh.n_triangles, dtype=np.int64)])
    write_text(stream, f"NPOIN= {mesh.n_points}\n")
    write_rows(stream, "%r %r %d\n", [mesh.points, np.arange(mesh.n_points, dtype=np.int64)])
    write_text(stream, f"NMARK= {len(lines.names)}\n")
    for index, name in enumerate(lines.names):
        edges = lines.curve_edges(index)
        write_text(stream, f"MARKER_TAG= {name}\nMARKER_ELEMS= {len(edges)}\n")
        write_rows(stream, f"{_LINE} %d %d\n", [edges])
