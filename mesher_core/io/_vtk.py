"""VTK writers: XML unstructured grid (``.vtu``) and legacy ASCII (``.vtk``).

Both hold the same grid. Points get ``z = 0``. Cells are the ``M`` triangles
(``VTK_TRIANGLE``), in mesh order, followed by the boundary edges (``VTK_LINE``), curve
by curve in ``mesh.boundary_edges`` order. Cell data:

- ``min_angle``, ``max_angle`` (degrees) and ``aspect_ratio`` of each triangle (see
  :func:`mesher_core.cell_quality`); **NaN** on the line cells, which have none (NaN
  rather than 0 so that a line never looks like a degenerate triangle in a colour map or
  a minimum);
- ``curve_id``: -1 on triangles, on a line the index of its curve;
- every ``mesh.cell_data`` array, padded on the line cells with NaN (float arrays) or
  -1 (integer and boolean arrays, written as integers). A ``mesh.cell_data`` array named
  like one of the arrays above replaces it.

Field data: string arrays ``curve_names`` and ``curve_kinds``, indexed by ``curve_id``.

The ``.vtu`` file stores every array as base64 of the raw little-endian values
(``format="binary"``, no compression; integers as Int32 when they fit): exact, and far
faster to write and read than decimal text. The legacy file is version 4.2 (``CELLS`` with counts, read by every VTK
since 4.2) with decimal values in shortest round-trip form.
"""

from __future__ import annotations

import base64
from typing import BinaryIO
from urllib.parse import quote
from xml.sax.saxutils import quoteattr

import numpy as np

from .._mesh import Mesh
from .._quality import cell_quality
from ._common import BoundaryLines, boundary_lines
from ._text import write_rows, write_text

__all__ = ["write_legacy_vtk", "write_vtu"]

_VTK_LINE, _VTK_TRIANGLE = 3, 5


def _cell_arrays(mesh: Mesh, lines: BoundaryLines) -> dict[str, np.ndarray]:
    """Every cell data array over all cells (triangles, then lines), padded as documented."""
    n_lines = len(lines.edges)
    arrays = {name: values for name, values in cell_quality(mesh).items()}
    arrays["curve_id"] = np.full(mesh.n_triangles, -1, dtype=np.int64)
    arrays.update(mesh.cell_data)
    padded = {}
    for name, values in arrays.items():
        values = np.asarray(values)
        if values.dtype.kind in "biu":
            values, pad = values.astype(np.int64), -1
        elif values.dtype.kind == "f":
            values, pad = values.astype(np.float64), np.nan
        else:
            raise TypeError(f"cell_data[{name!r}] has dtype {values.dtype}: only numbers and "
                            "booleans can be written to VTK")
        if name == "curve_id" and name not in mesh.cell_data:
            tail = lines.curve_id
        else:
            tail = np.full((n_lines,) + values.shape[1:], pad, dtype=values.dtype)
        padded[name] = np.concatenate([values, tail])
    return padded


def _connectivity(mesh: Mesh, lines: BoundaryLines) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat connectivity, end offsets and cell types of all cells."""
    n_triangles, n_lines = mesh.n_triangles, len(lines.edges)
    connectivity = np.concatenate([mesh.triangles.ravel(), lines.edges.ravel()])
    offsets = np.concatenate([np.arange(1, n_triangles + 1) * 3,
                              3 * n_triangles + np.arange(1, n_lines + 1) * 2]).astype(np.int64)
    types = np.concatenate([np.full(n_triangles, _VTK_TRIANGLE, dtype=np.uint8),
                            np.full(n_lines, _VTK_LINE, dtype=np.uint8)])
    return connectivity.astype(np.int64), offsets, types


def _points_3d(mesh: Mesh) -> np.ndarray:
    return np.column_stack([mesh.points, np.zeros(mesh.n_points)])


# --------------------------------------------------------------------------- VTU

_XML_TYPES = {"f8": "Float64", "i4": "Int32", "i8": "Int64", "u1": "UInt8"}


def _narrow(values: np.ndarray) -> np.ndarray:
    """Int64 values as Int32 when they fit: the file shrinks by a third, readers widen."""
    if values.dtype == np.int64 and (values.size == 0 or
                                     (values.min() >= -2**31 and values.max() < 2**31)):
        return values.astype(np.int32)
    return values

#: Bytes base64-encoded per write: a multiple of 3, so the pieces concatenate into one
#: valid base64 stream.
_BASE64_CHUNK = 3 << 18


def _write_base64(stream: BinaryIO, payload: bytes | memoryview) -> None:
    view = memoryview(payload)
    for start in range(0, len(view), _BASE64_CHUNK):
        stream.write(base64.b64encode(view[start:start + _BASE64_CHUNK]))


def _write_data_array(stream: BinaryIO, tag: str, name: str, values: np.ndarray,
                      components: int = 1) -> None:
    values = _narrow(values)
    little = values.astype(values.dtype.newbyteorder("<"), copy=False)
    xml_type = _XML_TYPES[little.dtype.str[1:]]
    write_text(stream, f'<{tag} type="{xml_type}" Name={quoteattr(name)} '
                       f'NumberOfComponents="{components}" format="binary">\n')
    raw = np.ascontiguousarray(little).tobytes()
    # Uncompressed binary data: one base64 stream of a UInt64 byte count, then the bytes.
    _write_base64(stream, np.array([len(raw)], dtype="<u8").tobytes() + raw)
    write_text(stream, f"\n</{tag}>\n")


def _string_bytes(strings: tuple[str, ...]) -> np.ndarray:
    """A VTK string array's binary payload: each string UTF-8 encoded, NUL-terminated."""
    return np.frombuffer(b"".join(s.encode("utf-8") + b"\0" for s in strings), dtype=np.uint8)


def _write_string_array(stream: BinaryIO, name: str, strings: tuple[str, ...]) -> None:
    raw = _string_bytes(strings).tobytes()
    write_text(stream, f'<Array type="String" Name={quoteattr(name)} '
                       f'NumberOfTuples="{len(strings)}" format="binary">\n')
    _write_base64(stream, np.array([len(raw)], dtype="<u8").tobytes() + raw)
    write_text(stream, "\n</Array>\n")


def write_vtu(mesh: Mesh, stream: BinaryIO) -> None:
    """Write ``mesh`` as a VTK XML unstructured grid (see the module docstring)."""
    lines = boundary_lines(mesh)
    connectivity, offsets, types = _connectivity(mesh, lines)
    arrays = _cell_arrays(mesh, lines)
    write_text(stream, '<?xml version="1.0"?>\n'
                       '<VTKFile type="UnstructuredGrid" version="0.1" '
                       'byte_order="LittleEndian" header_type="UInt64">\n'
                       "<UnstructuredGrid>\n<FieldData>\n")
    _write_string_array(stream, "curve_names", lines.names)
    _write_string_array(stream, "curve_kinds", lines.kinds)
    write_text(stream, f'</FieldData>\n<Piece NumberOfPoints="{mesh.n_points}" '
                       f'NumberOfCells="{len(types)}">\n<Points>\n')
    _write_data_array(stream, "DataArray", "Points", _points_3d(mesh), components=3)
    write_text(stream, "</Points>\n<Cells>\n")
    _write_data_array(stream, "DataArray", "connectivity", connectivity)
    _write_data_array(stream, "DataArray", "offsets", offsets)
    _write_data_array(stream, "DataArray", "types", types)
    write_text(stream, "</Cells>\n<CellData>\n")
    for name, values in arrays.items():
        components = 1 if values.ndim == 1 else int(np.prod(values.shape[1:]))
        _write_data_array(stream, "DataArray", name, values, components)
    write_text(stream, "</CellData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n")


# --------------------------------------------------------------------------- legacy

def _legacy_name(text: str) -> str:
    """Legacy VTK names and strings are whitespace-delimited tokens; VTK's reader decodes
    ``%XX`` escapes, so everything but unreserved URL characters is escaped."""
    return quote(text, safe="")


def write_legacy_vtk(mesh: Mesh, stream: BinaryIO) -> None:
    """Write ``mesh`` as a legacy ASCII VTK file, version 4.2 (see the module docstring)."""
    lines = boundary_lines(mesh)
    arrays = _cell_arrays(mesh, lines)
    n_cells = mesh.n_triangles + len(lines.edges)
    header = (f"# vtk DataFile Version 4.2\n"
              f"FroD mesh: {mesh.n_points} nodes, {mesh.n_triangles} triangles, "
              f"{len(lines.edges)} boundary edges\nASCII\nDATASET UNSTRUCTURED_GRID\n")
    if lines.names:
        header += "FIELD FieldData 2\n"
        for name, strings in (("curve_names", lines.names), ("curve_kinds", lines.kinds)):
            header += f"{name} 1 {len(strings)} string\n"
            header += "".join(_legacy_name(s) + "\n" for s in strings)
    write_text(stream, header + f"POINTS {mesh.n_points} double\n")
    write_rows(stream, "%r %r 0\n", [mesh.points])

    write_text(stream, f"CELLS {n_cells} {4 * mesh.n_triangles + 3 * len(lines.edges)}\n")
    write_rows(stream, "3 %d %d %d\n", [mesh.triangles])
    write_rows(stream, "2 %d %d\n", [lines.edges])
    write_text(stream, f"CELL_TYPES {n_cells}\n")
    write_text(stream, f"{_VTK_TRIANGLE}\n" * mesh.n_triangles)
    write_text(stream, f"{_VTK_LINE}\n" * len(lines.edges))

    write_text(stream, f"CELL_DATA {n_cells}\nFIELD FieldData {len(arrays)}\n")
    for name, values in arrays.items():
        components = 1 if values.ndim == 1 else int(np.prod(values.shape[1:]))
        if values.dtype.kind == "f":
            vtk_type, row = "double", "%r"
        elif values.size == 0 or (values.min() >= -2**31 and values.max() < 2**31):
            vtk_type, row = "int", "%d"
        else:
            # Legacy 4.2 has no portable 64-bit integer type; doubles hold these exactly
            # up to 2**53.
            vtk_type, row, values = "double", "%r", values.astype(np.float64)
        write_text(stream, f"{_legacy_name(name)} {components} {n_cells} {vtk_type}\n")
        write_rows(stream, " ".join([row] * components) + "\n",
                   [values.reshape(n_cells, components)])
