"""The files the service serves are written through the compiled table formatter
(``mesher_core.io._text_cy``: ``%d``/``%r`` rows in C, floats as orjson spells them, non-finite
ones by CPython's repr conversion): they must say exactly what the writers' pure Python ``%``
formatting says, for every text format. Text outside the numbers is byte for byte the same,
and each number that is spelled differently (``0.00001`` for ``1e-05``) is the same double.
"""

from __future__ import annotations

import io
import re
import struct

import numpy as np
import orjson
import pytest

import mesher_core
from mesher_core.io import _text, mesh_to_bytes
from service_conftest_helpers import shared_geometries

text_cy = pytest.importorskip("mesher_core.io._text_cy")

TEXT_FORMATS = ["msh41", "msh22", "vtu", "vtk", "json", "su2"]


@pytest.fixture(scope="module")
def meshes():
    found = []
    for name, document in sorted(shared_geometries().items()):
        geometry = mesher_core.load_geometry(document)
        try:
            found.append((name, mesher_core.generate(geometry)))
        except mesher_core.MesherError:
            continue
    if not found:
        pytest.skip("no shared geometry meshes")
    return found


def _python_formatting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_text, "_format_rows_c", None)


_SEPARATORS = re.compile(rb"([\s,\[\]<>=\"]+)")


def _bits(token: bytes) -> bytes | None:
    try:
        return struct.pack("<d", float(token))
    except ValueError:
        return None


def assert_same_text_and_numbers(compiled: bytes, python: bytes, where: object) -> None:
    """Same bytes but for the spelling of numbers; each such number is the same double."""
    if compiled == python:
        return
    ours, theirs = _SEPARATORS.split(compiled), _SEPARATORS.split(python)
    assert len(ours) == len(theirs), where
    for a, b in zip(ours, theirs):
        if a != b:
            assert _bits(a) is not None and _bits(a) == _bits(b), (where, a, b)


@pytest.mark.parametrize("fmt", TEXT_FORMATS)
def test_compiled_formatting_writes_the_same_numbers_as_python(fmt, meshes, monkeypatch):
    compiled = {name: mesh_to_bytes(mesh, fmt) for name, mesh in meshes}
    _python_formatting(monkeypatch)
    for name, mesh in meshes:
        assert_same_text_and_numbers(compiled[name], mesh_to_bytes(mesh, fmt), (name, fmt))


def test_special_values_and_mixed_columns_match_python(monkeypatch):
    values = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, 1e16, 1e-5, 123456789.0,
                       -2.5e-300, 1.7976931348623157e308, 0.1, 1 / 3])
    tags = np.arange(len(values), dtype=np.int32) - 3
    flags = np.arange(len(values)) % 2 == 0
    cases = [("%d %r %r 0\n", [tags, np.c_[values, values[::-1]]]),
             ("[%r,%d]", [np.float32([0.1, -2.5, 3e38, 1e-45, 7.0] * 3)[:len(values)], tags]),
             ("%r %r\n", [flags, tags])]  # booleans stay with Python (True/False)
    for template, columns in cases:
        buffer_fast = io.BytesIO()
        _text.write_rows(buffer_fast, template, columns, replacements=(("nan", "null"),))
        with monkeypatch.context() as patch:
            _python_formatting(patch)
            buffer_slow = io.BytesIO()
            _text.write_rows(buffer_slow, template, columns, replacements=(("nan", "null"),))
        assert_same_text_and_numbers(buffer_fast.getvalue(), buffer_slow.getvalue(), template)


def test_compiled_rows_read_back_a_million_random_doubles_bit_for_bit():
    rng = np.random.default_rng(20261212)
    bits = rng.integers(0, 2**63, 300_000, dtype=np.uint64) * 2 + rng.integers(0, 2, 300_000,
                                                                                 dtype=np.uint64)
    values = bits.view(np.float64)
    values = np.concatenate([values[np.isfinite(values)], rng.random(300_000),
                             rng.standard_normal(300_000) * 20,
                             np.round(rng.random(100_000), 6)])
    args = ([b"", b"\n"], np.array([1], np.int8), np.array([0], np.intp),
            np.zeros((len(values), 0), np.int64), values[:, None])
    fast = text_cy.format_rows(*args, orjson.dumps(values[:, None],
                                                   option=orjson.OPT_SERIALIZE_NUMPY))
    read = np.array([float(token) for token in fast.split(b"\n")[:-1]])
    assert read.tobytes() == values.tobytes()
    # Without orjson's text the compiled rows spell each float exactly as repr does.
    text = text_cy.format_rows(*args)
    assert text.decode("ascii").split("\n")[:-1] == [repr(v) for v in values.tolist()]
