"""How the atheris targets turn fuzzer bytes into loader input and geometry documents.

Kept apart from the targets (which need ``atheris``) so that the test suite can replay every
kept input (``tests/fuzz/regressions``) without the fuzzer installed. Every byte string decodes
to something: the decoders never raise.

``loader_source(data)``
    The first byte picks the form: raw bytes of JSON text (the service's path), the same text
    as ``str``, or a document built field by field from the bytes (curves on a coarse grid, so
    that collinear, touching and crossing segments are frequent).
``mesher_document(data)``
    A ``frod.geometry/1`` document made to be valid most of the time, so that the mesher runs:
    a star-shaped outer loop, star holes in separate sectors, wakes leaving a hole, optional
    layers and tolerance; every coordinate rounded to a dyadic grid, so that exactly collinear
    and co-circular points come up, then scaled by a power of two from 2^-20 to 2^20.
"""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["ByteReader", "loader_source", "mesher_document"]

FORMAT = "frod.geometry/1"
KINDS = ("wall", "farfield", "wake", "boundary")


class ByteReader:
    """Reads small integers off the front of a byte string; zeros once it runs dry."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.position = 0

    def byte(self) -> int:
        if self.position >= len(self.data):
            return 0
        value = self.data[self.position]
        self.position += 1
        return value

    def below(self, n: int) -> int:
        """An integer in ``[0, n)`` (n <= 65536)."""
        if n <= 256:
            return self.byte() % n
        return (self.byte() << 8 | self.byte()) % n

    def fraction(self) -> float:
        """A number in ``[0, 1]`` on a grid of 1/255."""
        return self.byte() / 255.0

    def rest(self) -> bytes:
        value = self.data[self.position:]
        self.position = len(self.data)
        return value


# --------------------------------------------------------------------------------------------
# Loader input
# --------------------------------------------------------------------------------------------

_ODD_NUMBERS = (0.0, -0.0, 1e-300, 1e100, 1.0000001e100, math.nan, math.inf, -math.inf,
                2.0 ** 53, 0.1, 1e-17)


def _number(reader: ByteReader) -> Any:
    choice = reader.below(16)
    if choice < 11:
        return reader.below(17) - 8  # a coarse grid: many degeneracies
    if choice < 13:
        return (reader.below(257) - 128) / 16.0
    if choice == 13:
        return _ODD_NUMBERS[reader.below(len(_ODD_NUMBERS))]
    if choice == 14:
        return [None, True, "1", [], {}][reader.below(5)]
    return 10 ** reader.below(400)


def _structured_document(reader: ByteReader) -> dict:
    curves = []
    for index in range(1 + reader.below(4)):
        kind = KINDS[reader.below(4)] if reader.below(8) else "unknown"
        curve: dict[str, Any] = {"name": f"c{index}" if reader.below(16) else "c0",
                                 "kind": kind,
                                 "points": [[_number(reader), _number(reader)]
                                            for _ in range(reader.below(9))]}
        closed = reader.below(4)
        if closed == 1:
            curve["closed"] = True
        elif closed == 2:
            curve["closed"] = False
        curves.append(curve)
    document: dict[str, Any] = {"format": FORMAT, "curves": curves}
    extra = reader.below(8)
    if extra == 1:
        document["layers"] = {"thickness": _number(reader), "max_aspect_ratio": _number(reader)}
    elif extra == 2:
        document["disconnect"] = [[f"c{reader.below(4)}", f"c{reader.below(4)}"]]
    elif extra == 3:
        document["tolerance"] = _number(reader)
    elif extra == 4:
        document["unknown"] = 1
    return document


def loader_source(data: bytes) -> Any:
    """What to hand ``load_geometry`` for fuzzer bytes ``data`` (bytes, str or a dict)."""
    reader = ByteReader(data)
    form = reader.below(3)
    if form == 0:
        return reader.rest()
    if form == 1:
        text = reader.rest().decode("utf-8", errors="replace")
        # A str that does not look like JSON is a file name: keep the fuzzer off the disk.
        return text if text.lstrip()[:1] in ("{", "[") else "[" + text
    return _structured_document(reader)


# --------------------------------------------------------------------------------------------
# Mesher input
# --------------------------------------------------------------------------------------------

_GRID = 1.0 / 256.0


def _snap(value: float) -> float:
    return round(value / _GRID) * _GRID


def _star(reader: ByteReader, cx: float, cy: float, radius: float,
          n: int) -> list[list[float]]:
    points: list[list[float]] = []
    equal = reader.below(4) == 0  # co-circular, up to the grid
    for k in range(n):
        angle = 2 * math.pi * (k + 0.7 * reader.fraction()) / n
        r = radius if equal else radius * (0.5 + 0.5 * reader.fraction())
        point = [_snap(cx + r * math.cos(angle)), _snap(cy + r * math.sin(angle))]
        if not points or point != points[-1]:
            points.append(point)
    return points


def mesher_document(data: bytes) -> dict:
    """A geometry document for fuzzer bytes ``data``; valid most of the time, not always."""
    reader = ByteReader(data)
    outer = _star(reader, 0.0, 0.0, 1.0, 5 + reader.below(40))
    curves: list[dict[str, Any]] = [{"name": "outer",
                                     "kind": ("farfield", "boundary", "wall")[reader.below(3)],
                                     "points": outer}]
    # Holes sit in separate sectors of the disc of radius 0.45, which every outer star holds.
    n_holes = reader.below(4)
    for k in range(n_holes):
        sector = 2 * math.pi * (k + 0.5) / max(n_holes, 1)
        distance = 0.0 if n_holes == 1 else 0.25
        cx, cy = _snap(distance * math.cos(sector)), _snap(distance * math.sin(sector))
        radius = 0.15 * (0.2 + 0.8 * reader.fraction())
        hole = _star(reader, cx, cy, radius, 3 + reader.below(30))
        kind = "wall" if reader.below(4) else "boundary"
        curves.append({"name": f"hole{k}", "kind": kind, "points": hole})
        if kind == "wall" and reader.below(3) == 0:
            # A wake from one of its nodes, radially out, ending inside its sector.
            sx, sy = hole[reader.below(len(hole))]
            ux, uy = sx - cx, sy - cy
            length = math.hypot(ux, uy) or 1.0
            steps = 1 + reader.below(6)
            reach = 0.05 + 0.02 * reader.below(4)
            wake = [[sx, sy]] + [[_snap(sx + reach * j / steps * ux / length),
                                  _snap(sy + reach * j / steps * uy / length)]
                                 for j in range(1, steps + 1)]
            curves.append({"name": f"wake{k}", "kind": "wake", "points": wake})
    if reader.below(4) == 0:
        curves[0]["points"] = [[reader.below(17) - 8 for _ in range(2)]
                               for _ in range(3 + reader.below(8))]  # anything goes
    scale = 2.0 ** (reader.below(41) - 20)
    for curve in curves:
        curve["points"] = [[scale * x, scale * y] for x, y in curve["points"]]
    document: dict[str, Any] = {"format": FORMAT, "curves": curves}
    if reader.below(4) == 0:
        document["layers"] = {"thickness": scale * (0.005 + 0.1 * reader.fraction()),
                              "max_aspect_ratio": float(1 + reader.below(1000))}
    if reader.below(2):
        document["tolerance"] = 0.5 + 0.5 * reader.fraction()
    if len(curves) > 1 and reader.below(4) == 0:
        document["disconnect"] = [["outer", curves[1]["name"]]]
    return document


def describe(document: Any) -> str:
    """One line of JSON for a report."""
    return json.dumps(document, separators=(",", ":"))
