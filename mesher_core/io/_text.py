"""Chunked, vectorised text formatting of numeric tables for the ASCII writers.

Formatting one Python string per number in a Python loop is what makes naive mesh
writers slow. Here each chunk of rows is formatted by a single ``%`` operation on a
template repeated once per row, so the per-number work happens in C; a 10^6-triangle
mesh formats in about a second per format. Floats use ``%r`` (shortest repr), which reads back
bit for bit.

Templates whose conversions are all ``%d`` and ``%r`` over integer and float columns go
through :mod:`mesher_core.io._text_cy` instead, which writes the rows in C without a Python
object per number (several times faster); anything else, or a build without the compiled
module, takes the ``%`` path. There the floats are formatted first, all at once, by orjson: its
shortest round-trip text is ten times faster than ``repr``'s and reads back bit for bit too,
but spells some numbers differently (``0.00001`` and ``2.5e-7`` for repr's ``1e-05`` and
``2.5e-07``).
"""

from __future__ import annotations

import re
from typing import BinaryIO, Sequence

import numpy as np
import orjson

try:
    from ._text_cy import format_rows as _format_rows_c
except ImportError:  # not built: the % path below does the same, slower
    _format_rows_c = None

__all__ = ["CHUNK_ROWS", "write_rows", "write_text"]

#: Rows formatted per chunk: big enough to amortise the per-chunk overhead, small
#: enough that a chunk's text stays a few megabytes.
CHUNK_ROWS = 1 << 15


def write_text(stream: BinaryIO, text: str) -> None:
    """Write ``text`` to the binary ``stream`` as UTF-8."""
    stream.write(text.encode("utf-8"))


def _python_rows(columns: Sequence[np.ndarray], start: int, stop: int) -> list:
    """Values of rows ``start:stop`` in row-major order, as Python ints and floats.

    ``tolist`` matters: ``%r`` of a NumPy scalar prints ``np.float64(...)``. Columns of
    one dtype are stacked directly; mixed int/float columns go through an object array
    so that tags stay ints and coordinates stay floats (stacking them in one float
    array would turn every ``%d`` tag into a float first).
    """
    blocks = [np.asarray(column[start:stop]).reshape(stop - start, -1) for column in columns]
    if len({block.dtype for block in blocks}) == 1:
        table = blocks[0] if len(blocks) == 1 else np.hstack(blocks)
    else:
        table = np.empty((stop - start, sum(block.shape[1] for block in blocks)), dtype=object)
        offset = 0
        for block in blocks:
            table[:, offset:offset + block.shape[1]] = block
            offset += block.shape[1]
    return table.ravel().tolist()


_CONVERSION = re.compile(r"%.")


def _compiled_plan(row_template: str, blocks: list[np.ndarray]):
    """How :func:`_format_rows_c` formats these columns with this template, or None when it
    cannot write exactly what ``%`` would (other conversions, other dtypes, a count mismatch).

    Returns ``(literals, kinds, index, ints, floats)``: the template split around its
    conversions, and per conversion whether it takes an integer (0) or a float (1) and from
    which column of the ``ints`` / ``floats`` tables.
    """
    if _format_rows_c is None:
        return None
    literals, conversions, position = [], [], 0
    for match in _CONVERSION.finditer(row_template):
        if match.group() == "%%":
            continue
        if match.group() not in ("%d", "%r"):
            return None
        literals.append(row_template[position:match.start()].replace("%%", "%"))
        conversions.append(match.group())
        position = match.end()
    literals.append(row_template[position:].replace("%%", "%"))
    sources = []  # (is float, block, component) of each value of a row
    for block in blocks:
        if block.dtype.kind == "f" and block.dtype.itemsize in (4, 8):
            is_float = True
        elif block.dtype.kind == "i" or (block.dtype.kind == "u" and block.dtype.itemsize < 8):
            # (Booleans stay with Python: ``%r`` of a bool is True/False.)
            is_float = False
        else:
            return None
        sources.extend((is_float, block, k) for k in range(block.shape[1]))
    if len(sources) != len(conversions):
        return None
    int_columns, float_columns, kinds, index = [], [], [], []
    for conversion, (is_float, block, k) in zip(conversions, sources):
        if is_float:
            if conversion != "%r":
                return None  # %d of a float truncates: leave it to Python
            kinds.append(1)
            index.append(len(float_columns))
            float_columns.append(block[:, k])
        else:
            kinds.append(0)  # %d and %r of an integer are the same text
            index.append(len(int_columns))
            int_columns.append(block[:, k])
    n_rows = blocks[0].shape[0]
    ints = (np.column_stack(int_columns).astype(np.int64, copy=False) if int_columns
            else np.zeros((n_rows, 0), dtype=np.int64))
    floats = (np.column_stack(float_columns).astype(np.float64, copy=False) if float_columns
              else np.zeros((n_rows, 0), dtype=np.float64))
    return ([text.encode("utf-8") for text in literals], np.array(kinds, dtype=np.int8),
            np.array(index, dtype=np.intp), np.ascontiguousarray(ints),
            np.ascontiguousarray(floats))


def write_rows(stream: BinaryIO, row_template: str, columns: Sequence[np.ndarray], *,
               last_row_template: str | None = None, replacements: Sequence[tuple[str, str]] = (),
               chunk_rows: int = CHUNK_ROWS) -> None:
    """Format a table row by row into ``stream``, one chunk of rows at a time.

    Parameters
    ----------
    stream : binary file object
        Receives the UTF-8 text.
    row_template : str
        ``%``-format of one row, e.g. ``"%d %r %r 0\\n"``; it consumes, in order, the
        values of every column of that row.
    columns : sequence of arrays
        Each of shape ``(n,)`` or ``(n, k)``, all with the same ``n``; a 2-D column
        supplies ``k`` consecutive values per row.
    last_row_template : str, optional
        Template of the final row (e.g. without the trailing comma of a JSON list).
    replacements : sequence of (old, new)
        Textual substitutions applied to each chunk, e.g. JSON's ``nan`` -> ``null``.
    chunk_rows : int
        Rows per chunk.
    """
    n_rows = len(columns[0]) if columns else 0
    if any(len(column) != n_rows for column in columns):
        raise ValueError("all columns must have the same number of rows")
    if n_rows == 0:
        return
    for start in range(0, n_rows, chunk_rows):
        stop = min(start + chunk_rows, n_rows)
        count = stop - start
        last = stop == n_rows and last_row_template is not None
        fast_rows = count - 1 if last else count
        plan = None
        if fast_rows > 0:
            blocks = [np.asarray(column[start:start + fast_rows]).reshape(fast_rows, -1)
                      for column in columns]
            plan = _compiled_plan(row_template, blocks)
        if plan is not None:
            floats = plan[4]
            float_text = (orjson.dumps(floats, option=orjson.OPT_SERIALIZE_NUMPY)
                          if floats.shape[1] else None)
            data = _format_rows_c(*plan, float_text)
            if last:
                data += (last_row_template % tuple(_python_rows(columns, stop - 1, stop))
                         ).encode("ascii")
            for old, new in replacements:
                data = data.replace(old.encode("ascii"), new.encode("ascii"))
            stream.write(data)
            continue
        if stop == n_rows and last_row_template is not None:
            template = row_template * (count - 1) + last_row_template
        else:
            template = row_template * count
        text = template % tuple(_python_rows(columns, start, stop))
        for old, new in replacements:
            text = text.replace(old, new)
        stream.write(text.encode("ascii"))
