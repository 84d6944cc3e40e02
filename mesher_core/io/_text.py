"""Chunked, vectorised text formatting of numeric tables for the ASCII writers.

Formatting one Python string per number in a Python loop is what makes naive mesh
writers slow. Here each chunk of rows is formatted by a single ``%`` operation on a
template repeated once per row, so the per-number work happens in C; a 10^6-triangle
mesh formats in about a second per format. Floats use ``%r`` (shortest repr), which reads back
bit for bit.
"""

from __future__ import annotations

from typing import BinaryIO, Sequence

import numpy as np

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
        if stop == n_rows and last_row_template is not None:
            template = row_template * (count - 1) + last_row_template
        else:
            template = row_template * count
        text = template % tuple(_python_rows(columns, start, stop))
        for old, new in replacements:
            text = text.replace(old, new)
        stream.write(text.encode("ascii"))
