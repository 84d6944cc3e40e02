"""A constrained Delaunay triangulation "program" decoded from fuzzer bytes, and its checks.

Used by the atheris target ``fuzz_cdt.py`` and by the test suite's replay of kept inputs
(``cdt-*`` files in ``tests/fuzz/regressions``), so it does not import atheris.

The bytes give points on a coarse integer grid (exactly collinear runs, co-circular sets and
duplicates come up all the time), scaled by a power of two and shifted (all exact in
doubles), then a sequence of operations on one :class:`Triangulation`: recover a segment,
classify, insert, remove or move a point, protect triangles. After each operation the kernel's
own structural check must pass; at the end every triangle must be counter-clockwise, every
recovered segment an edge, and every unconstrained edge between two unprotected triangles of
the fluid (outside ones are left as they are once classified) locally Delaunay, all decided
exactly on the integers. ``TriangulationError`` is accepted only where
the input allows it (all points collinear; a segment crossing or touching what is there, or
cutting a protected triangle); ``stuck`` or any other exception is a kernel bug.
"""

from __future__ import annotations

import math

import numpy as np

from inputs import ByteReader
from mesher_core import TriangulationError
from mesher_core.kernel._cdt_cy import Triangulation

__all__ = ["run_cdt_program"]

GRID = 24
ACCEPTED_SEGMENT_FAILURES = ("crosses", "touches", "blocked")


def _scale_and_offset(reader: ByteReader) -> tuple[int, int]:
    # 2**-30 .. 2**30, and an offset of up to 2**40 grid steps: still exact in doubles
    return reader.below(61) - 30, [0, 1, 1 << 20, 1 << 40, -(1 << 33)][reader.below(5)]


class _Exact:
    """Integer coordinates ``(x / 2**shift - offset)`` of the doubles in play."""

    def __init__(self, shift: int, offset: int) -> None:
        self.shift = shift
        self.offset = offset

    def to_double(self, i: int) -> float:
        return math.ldexp(float(i + self.offset), self.shift)

    def to_int(self, value: float) -> int:
        scaled = math.ldexp(value, -self.shift)
        if scaled != int(scaled):
            raise AssertionError(f"coordinate {value!r} left the grid")
        return int(scaled) - self.offset


def _orient(a, b, c) -> int:
    det = (a[0] - c[0]) * (b[1] - c[1]) - (a[1] - c[1]) * (b[0] - c[0])
    return (det > 0) - (det < 0)


def _incircle(a, b, c, d) -> int:
    rows = [(p[0] - d[0], p[1] - d[1]) for p in (a, b, c)]
    m = [(x, y, x * x + y * y) for x, y in rows]
    det = (m[0][0] * (m[1][1] * m[2][2] - m[2][1] * m[1][2])
           - m[0][1] * (m[1][0] * m[2][2] - m[2][0] * m[1][2])
           + m[0][2] * (m[1][0] * m[2][1] - m[2][0] * m[1][1]))
    return (det > 0) - (det < 0)


def run_cdt_program(data: bytes, trace=None) -> None:
    """Decode ``data``, run it, check everything; raises AssertionError (or the kernel's
    exception) on a finding, returns None otherwise. ``trace(text)``, when given, is told
    each step before it runs (to read a finding)."""
    say = trace or (lambda text: None)
    reader = ByteReader(data)
    exact = _Exact(*_scale_and_offset(reader))
    n = 3 + reader.below(120)
    grid = [(reader.below(GRID), reader.below(GRID)) for _ in range(n)]
    points = np.array([[exact.to_double(x), exact.to_double(y)] for x, y in grid])
    tri = Triangulation()
    say(f"points {grid} shift {exact.shift} offset {exact.offset}")
    try:
        ids = tri.insert_points(points, spatial_sort=bool(reader.below(2)))
    except TriangulationError as error:
        others = [p for p in grid if p != grid[0]]
        if "collinear" in str(error) and (
                not others or all(_orient(grid[0], others[0], p) == 0 for p in others)):
            return
        raise
    tri.check()
    segments: list[tuple[int, int]] = []
    removed: set[int] = set()
    classified = False
    for _ in range(reader.below(40)):
        op = reader.below(8)
        if op <= 2:
            a, b = int(ids[reader.below(n)]), int(ids[reader.below(n)])
            if a == b:
                continue
            say(f"segment {a}-{b}")
            if a in removed or b in removed:
                try:
                    tri.insert_segments([[a, b]], [0])
                except ValueError:
                    continue
                raise AssertionError(f"segment {a}-{b} to a removed vertex was accepted")
            try:
                tri.insert_segments([[a, b]], [reader.below(3)])
                segments.append((a, b))
            except TriangulationError as error:
                if getattr(error, "reason", None) not in ACCEPTED_SEGMENT_FAILURES:
                    raise
        elif op == 3 and not classified:
            say("classify")
            tri.classify()
            classified = True
        elif op == 4:
            x, y = reader.below(GRID), reader.below(GRID)
            say(f"insert ({x}, {y})")
            say(f"  -> {tri.insert_point(exact.to_double(x), exact.to_double(y))}")
        elif op == 5 and tri.n_vertices:
            v = reader.below(tri.n_vertices)
            say(f"remove {v}")
            done = tri.remove_point(v)
            say(f"  -> {done}")
            if done:
                removed.add(v)
        elif op == 6 and tri.n_vertices:
            v, x, y = reader.below(tri.n_vertices), reader.below(GRID), reader.below(GRID)
            say(f"move {v} to ({x}, {y})")
            say(f"  -> {tri.move_point(v, exact.to_double(x), exact.to_double(y))}")
        elif op == 7:
            slots = tri.triangle_ids(include_outside=True)
            if len(slots):
                slot = int(slots[reader.below(len(slots))])
                say(f"protect slot {slot} {tri.slot_vertices([slot]).tolist()}")
                tri.protect([slot])
        tri.check()
    _check_final(tri, exact, segments)


def _check_final(tri: Triangulation, exact: _Exact, segments: list[tuple[int, int]]) -> None:
    coords = [(exact.to_int(x), exact.to_int(y)) for x, y in tri.points()]
    slots = tri.triangle_ids(include_outside=True)
    triangles = tri.slot_vertices(slots)
    # the kernel keeps the Delaunay property only between unprotected triangles of the fluid
    frozen = (tri.flags(slots) & (2 | 4)) != 0
    for t in triangles.tolist():
        if _orient(*(coords[v] for v in t)) <= 0:
            raise AssertionError(f"triangle {t} is not counter-clockwise")
    constrained = {(int(a), int(b)) for a, b, _ in tri.constrained_edges().tolist()}
    for a, b in segments:
        if (min(a, b), max(a, b)) not in constrained:
            raise AssertionError(f"recovered segment {a}-{b} is no constrained edge")
    owner: dict[tuple[int, int], tuple[int, int]] = {}
    for k, t in enumerate(triangles.tolist()):
        for i in range(3):
            owner[(t[i], t[(i + 1) % 3])] = (k, t[(i + 2) % 3])
    for (a, b), (k, c) in owner.items():
        if (b, a) not in owner or a > b or (a, b) in constrained:
            continue
        j, d = owner[(b, a)]
        if frozen[k] or frozen[j]:
            continue
        if _incircle(coords[a], coords[b], coords[c], coords[d]) > 0:
            raise AssertionError(f"edge {a}-{b} is not locally Delaunay ({c} and {d})")
