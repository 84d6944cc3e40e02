"""The ``frod.mesh/1`` JSON format: writer and reader.

Layout::

    {"format": "frod.mesh/1",
     "points": [[x, y], ...],
     "triangles": [[i, j, k], ...],
     "boundaries": {"<curve>": {"kind": "<kind>", "edges": [[i, j], ...]}, ...},
     "cell_data": {"<name>": [v, ...], ...},
     "info": {...}}

Indices are 0-based. Floats are written in shortest round-trip form, so reading gives
back the very same doubles. In ``cell_data`` NaN is written ``null`` and infinities
``1e999`` / ``-1e999`` (valid JSON that parsers read as infinity), so float arrays
round-trip exactly too; integer arrays read back as int64, float arrays as float64,
boolean arrays as bool. ``info`` values that JSON cannot hold are converted: NumPy
scalars and arrays to numbers and lists, tuples to lists, non-finite floats to ``null``,
anything else to its ``str``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from .._mesh import Mesh
from ._text import write_rows, write_text

__all__ = ["FORMAT_ID", "read_json_mesh", "write_json"]

FORMAT_ID = "frod.mesh/1"

_CELL_DATA_SPELLING = (("nan", "null"), ("inf", "1e999"), ("True", "true"), ("False", "false"))


def _write_table(stream: BinaryIO, table: np.ndarray, value: str,
                 replacements=()) -> None:
    """A JSON list, one row per line: ``[[a, b], ...]`` for 2-D, ``[a, ...]`` for 1-D."""
    if len(table) == 0:
        write_text(stream, "[]")
        return
    if table.ndim == 1:
        row = value
    else:
        width = int(np.prod(table.shape[1:]))
        table = table.reshape(len(table), width)
        row = "[" + ",".join([value] * width) + "]"
    write_text(stream, "[\n")
    write_rows(stream, row + ",\n", [table], last_row_template=row + "]",
               replacements=replacements)


def _plain(value: Any) -> Any:
    """``value`` with everything turned into what :func:`json.dumps` writes as strict JSON."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return _plain(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return str(value)


def write_json(mesh: Mesh, stream: BinaryIO) -> None:
    """Write ``mesh`` as ``frod.mesh/1`` JSON (see the module docstring)."""
    write_text(stream, f'{{"format": "{FORMAT_ID}",\n"points": ')
    _write_table(stream, mesh.points, "%r")
    write_text(stream, ',\n"triangles": ')
    _write_table(stream, mesh.triangles, "%d")
    write_text(stream, ',\n"boundaries": {')
    for index, (name, edges) in enumerate(mesh.boundary_edges.items()):
        separator = "," if index else ""
        write_text(stream, f'{separator}\n{json.dumps(name)}: '
                           f'{{"kind": {json.dumps(mesh.curve_kinds[name])}, "edges": ')
        _write_table(stream, edges, "%d")
        write_text(stream, "}")
    write_text(stream, '},\n"cell_data": {')
    for index, (name, values) in enumerate(mesh.cell_data.items()):
        values = np.asarray(values)
        if values.dtype.kind == "b":
            spelling = "%r"
        elif values.dtype.kind in "iu":
            spelling = "%d"
        elif values.dtype.kind == "f":
            spelling, values = "%r", values.astype(np.float64)
        else:
            raise TypeError(f"cell_data[{name!r}] has dtype {values.dtype}: only numbers and "
                            "booleans can be written to JSON")
        separator = "," if index else ""
        write_text(stream, f"{separator}\n{json.dumps(name)}: ")
        _write_table(stream, values, spelling, _CELL_DATA_SPELLING)
    write_text(stream, '},\n"info": ' + json.dumps(_plain(dict(mesh.info)), allow_nan=False)
               + "}\n")


# --------------------------------------------------------------------------- reader

def _load_document(source: Any) -> Any:
    if isinstance(source, dict):
        return source
    if isinstance(source, (bytes, bytearray, memoryview)):
        return json.loads(bytes(source))
    if isinstance(source, str) and source.lstrip()[:1] in ("{", "["):
        return json.loads(source)
    if isinstance(source, (str, os.PathLike)):
        with open(Path(source), "rb") as handle:
            return json.load(handle)
    if hasattr(source, "read"):
        return json.load(source)
    raise TypeError("source must be a path, a JSON string or bytes, a dict or a file object, "
                    f"got {type(source).__name__}")


def _index_table(value: Any, width: int, where: str) -> np.ndarray:
    if not isinstance(value, list):
        raise ValueError(f"{where} must be a list")
    if not value:
        return np.empty((0, width), dtype=np.int64)
    try:
        table = np.array(value)
    except ValueError:
        table = None  # ragged rows
    if table is None or table.dtype.kind not in "iu" or table.shape[1:] != (width,):
        raise ValueError(f"{where} must be a list of [{', '.join(['index'] * width)}] integers")
    return table.astype(np.int64)


def _cell_values(value: Any, where: str) -> np.ndarray:
    message = f"{where} must be a list of numbers, booleans or null"
    if not isinstance(value, list):
        raise ValueError(message)
    try:
        array = np.array(value)
        if array.dtype == object:  # numbers mixed with null, which stands for NaN
            array = np.array(value, dtype=object)
            array[np.equal(array, None)] = np.nan
            array = array.astype(np.float64)
    except (TypeError, ValueError):
        raise ValueError(message) from None
    if array.dtype.kind not in "biuf" or len(array) != len(value):
        raise ValueError(message)
    return array


def read_json_mesh(source: Any) -> Mesh:
    """Read a ``frod.mesh/1`` document back into a :class:`~mesher_core.Mesh`.

    Parameters
    ----------
    source : path, str, bytes, dict or file object
        A path to the file, the JSON text itself (a string starting with ``{`` or ``[``), its
        bytes, the parsed document, or an open file.

    Returns
    -------
    Mesh

    Raises
    ------
    ValueError
        If the document is not valid ``frod.mesh/1`` (the message says which field).
    """
    try:
        document = _load_document(source)
    except json.JSONDecodeError as error:
        raise ValueError(f"not a JSON document: {error}") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT_ID:
        raise ValueError(f'not a {FORMAT_ID} document: "format" must be "{FORMAT_ID}"')

    points_list = document.get("points")
    if not isinstance(points_list, list):
        raise ValueError("points must be a list of [x, y]")
    try:
        points = np.array(points_list, dtype=np.float64).reshape(-1, 2)
    except (TypeError, ValueError):
        raise ValueError("points must be a list of [x, y] numbers") from None
    triangles = _index_table(document.get("triangles"), 3, "triangles")

    boundaries = document.get("boundaries", {})
    if not isinstance(boundaries, dict):
        raise ValueError("boundaries must be an object")
    edges, kinds = {}, {}
    for name, boundary in boundaries.items():
        if not isinstance(boundary, dict) or not isinstance(boundary.get("kind"), str):
            raise ValueError(f'boundaries[{name!r}] must be {{"kind": str, "edges": [...]}}')
        kinds[name] = boundary["kind"]
        edges[name] = _index_table(boundary.get("edges"), 2, f"boundaries[{name!r}].edges")

    cell_data = document.get("cell_data", {})
    info = document.get("info", {})
    if not isinstance(cell_data, dict) or not isinstance(info, dict):
        raise ValueError("cell_data and info must be objects")
    cells = {name: _cell_values(values, f"cell_data[{name!r}]")
             for name, values in cell_data.items()}
    return Mesh(points=points, triangles=triangles, boundary_edges=edges, curve_kinds=kinds,
                cell_data=cells, info=info)
