"""Read and validate ``frod.geometry/1`` documents.

A geometry document lists the boundary curves of a 2-D flow domain (walls, far field, wakes,
other boundaries), optionally the stretched layers of a Navier-Stokes mesh, pairs of curves the
background mesh must not connect, and the spacing tolerance. :func:`load_geometry` enforces
every rule of the format description (``geometry-format.md``) and reports the first broken one
as a :class:`~mesher_core.GeometryError` that names the curve, the point index and the RFC 6901
JSON pointer of the offending value.

Topology is decided exactly: crossings are found by a sweep line over exact orientation
predicates, in O(n log n) for n segments, and loops are nested by exact even-odd ray casting.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import _crossings_cy
from ._exceptions import GeometryError

__all__ = [
    "BoundaryGraph",
    "CURVE_KINDS",
    "Curve",
    "DEFAULT_TOLERANCE",
    "FORMAT",
    "Geometry",
    "LAYER_LAWS",
    "Layers",
    "Loop",
    "load_geometry",
]

FORMAT = "frod.geometry/1"
CURVE_KINDS = ("wall", "farfield", "wake", "boundary")
LAYER_LAWS = ("exact", "supercircle")
DEFAULT_TOLERANCE = 0.6
TOLERANCE_RANGE = (0.5, 1.0)
MAX_NAME_LENGTH = 64
# Exact predicates evaluate products of up to four coordinate differences; beyond this
# magnitude they could overflow, so such coordinates are refused like non-finite ones.
COORDINATE_LIMIT = 1e100
# ... and below this one (other than 0) they could underflow to zero and lose their sign:
# such a coordinate is read as 0 when its curve spans at least FLUSH_EXTENT (it moves the
# point by less than 1e-20 of the curve's size: rounding noise such as exp(-40 x**2) of a
# bump); a curve smaller than that is refused, to be rescaled.
COORDINATE_FLOOR = 1e-40
FLUSH_EXTENT = 1e-20

#: Two distinct boundary nodes closer than this share of the longest boundary face at either
#: are refused as one point written twice (see ``_check_near_points``). Rounding noise is
#: 1e-16..1e-10 of that; the thinnest real trailing edges and gaps are above 1e-4 of it.
NEAR_POINT_SHARE = 1e-6
#: How many places apart, in a grid cell's y order, a near pair is looked for.
NEAR_POINT_NEIGHBOURS = 3

_NAME_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")
_TOP_FIELDS = ("format", "curves", "layers", "disconnect", "tolerance")
_CURVE_FIELDS = ("name", "kind", "closed", "points")
_LAYER_FIELDS = ("thickness", "max_aspect_ratio", "law")

GeometrySource = str | bytes | bytearray | memoryview | os.PathLike | Mapping


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _cyclic_next(items: np.ndarray) -> np.ndarray:
    """``items`` shifted by one along the first axis, the first item moving last."""
    return np.concatenate((items[1:], items[:1]))


# --------------------------------------------------------------------------------------------
# Data model
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Curve:
    """One boundary curve.

    Parameters
    ----------
    name : str
        Unique name; also the name of the curve's physical group in every mesh output.
    kind : str
        One of :data:`CURVE_KINDS`: ``wall``, ``farfield``, ``wake`` or ``boundary``.
    closed : bool
        Whether the last point connects back to the first.
    points : (n, 2) float64 array
        The curve's nodes in order, read-only. A closed curve does not repeat its first point.
    """

    name: str
    kind: str
    closed: bool
    points: np.ndarray

    @property
    def n_segments(self) -> int:
        """Number of segments: ``n`` for a closed curve of ``n`` points, ``n - 1`` if open."""
        n = int(self.points.shape[0])
        return n if self.closed else n - 1


@dataclass(frozen=True)
class Layers:
    """Stretched (Navier-Stokes) layers grown along ``wall`` and ``wake`` curves.

    Parameters
    ----------
    thickness : float
        Thickness of the stretched layer, in the units of the points, > 0.
    max_aspect_ratio : float
        Aspect ratio at the wall, >= 1; it decays to 1 at the layer's edge.
    law : str
        How the aspect ratio decays through the layer: ``"exact"`` (default) or ``"supercircle"``.
    """

    thickness: float
    max_aspect_ratio: float
    law: str = "exact"


@dataclass(frozen=True, eq=False)
class BoundaryGraph:
    """The boundary curves as one graph of unique nodes and segments.

    Parameters
    ----------
    points : (P, 2) float64 array
        Unique boundary nodes, numbered curve by curve in document order. Points of different
        curves that are exactly equal (shared chain ends, a wake's first point on its wall) are
        one node.
    segments : (S, 2) int64 array
        Node pairs of every segment, curve by curve, each in its curve's direction.
    segment_curve : (S,) int64 array
        Index into :attr:`Geometry.curves` of each segment's curve.
    curve_nodes : tuple of int64 arrays
        Per curve, its node indices in order; a closed curve does not repeat its first node.
    loop_segment : (S,) bool array
        True for segments that bound the fluid, i.e. every segment not on a ``wake``.

    All arrays are read-only.
    """

    points: np.ndarray
    segments: np.ndarray
    segment_curve: np.ndarray
    curve_nodes: tuple[np.ndarray, ...]
    loop_segment: np.ndarray


@dataclass(frozen=True, eq=False)
class Loop:
    """A closed loop of the boundary: one closed curve, or open curves chained end to end.

    Parameters
    ----------
    curves : tuple of int
        Indices into :attr:`Geometry.curves`, in the order the loop runs through them.
    flipped : tuple of bool
        For each of ``curves``, whether the loop runs through it against its direction.
    nodes : (n,) int64 array
        Boundary-graph node indices around the loop, without repeating the first.
    signed_area : float
        Area enclosed, positive when ``nodes`` run counter-clockwise.
    depth : int
        Number of other loops that contain this one: 0 for the outermost loop, 1 for a hole in
        it, 2 for an island in a hole, and so on. The fluid lies inside even-depth loops and
        outside odd-depth ones.
    """

    curves: tuple[int, ...]
    flipped: tuple[bool, ...]
    nodes: np.ndarray
    signed_area: float
    depth: int

    @property
    def area(self) -> float:
        """Unsigned enclosed area."""
        return abs(self.signed_area)


@dataclass(frozen=True, eq=False)
class Geometry:
    """A validated ``frod.geometry/1`` document; build it with :func:`load_geometry`.

    Parameters
    ----------
    curves : tuple of Curve
        The boundary curves in document order.
    layers : Layers or None
        Stretched layers, or None for an isotropic (Euler) mesh.
    disconnect : tuple of (str, str)
        Pairs of curve names the background mesh must not connect directly.
    tolerance : float
        The spacing tolerance ``a`` of the Frontal Delaunay Method, in [0.5, 1].

    Derived structures (:meth:`boundary_graph`, :meth:`loops`) are computed once and cached.
    They assume a valid geometry: construct instances through :func:`load_geometry`.
    """

    curves: tuple[Curve, ...]
    layers: Layers | None = None
    disconnect: tuple[tuple[str, str], ...] = ()
    tolerance: float = DEFAULT_TOLERANCE

    def curve(self, name: str) -> Curve:
        """The curve called ``name``.

        Raises
        ------
        KeyError
            If no curve has that name.
        """
        for curve in self.curves:
            if curve.name == name:
                return curve
        raise KeyError(name)

    def curve_index(self, name: str) -> int:
        """Index in :attr:`curves` of the curve called ``name`` (KeyError if none)."""
        for index, curve in enumerate(self.curves):
            if curve.name == name:
                return index
        raise KeyError(name)

    def boundary_graph(self) -> BoundaryGraph:
        """The boundary as a graph of unique nodes and directed segments (cached)."""
        cached = self.__dict__.get("_boundary_graph")
        if cached is None:
            cached = _build_boundary_graph(self.curves)
            object.__setattr__(self, "_boundary_graph", cached)
        return cached

    def loops(self) -> tuple[Loop, ...]:
        """The closed loops bounding the fluid, in the order of their first curve (cached)."""
        cached = self.__dict__.get("_loops")
        if cached is None:
            graph = self.boundary_graph()
            cached = _nest_loops(graph, _chain_loops(self.curves, graph))
            object.__setattr__(self, "_loops", cached)
        return cached

    def nesting_depth(self) -> dict[str, int]:
        """For each curve that bounds the fluid, the depth of its loop (see :class:`Loop`)."""
        return {self.curves[index].name: loop.depth
                for loop in self.loops() for index in loop.curves}

    def fluid_area(self) -> float:
        """Area of the fluid: even-depth loops count positively, odd-depth ones negatively.

        Exact, then rounded once: the shoelace products of all loops are split into error-free
        pairs of doubles (:func:`_shoelace_terms`) and summed exactly (:func:`_exact_sum`), so the result is
        the double nearest the true area whatever the coordinates' spread.
        """
        points = self.boundary_graph().points
        terms = []
        for loop in self.loops():
            # +|A| for the fluid's side of an even-depth loop, -|A| for an odd-depth one
            outward = (loop.depth % 2 == 0) == (loop.signed_area > 0)
            loop_terms = _shoelace_terms(points[loop.nodes])
            terms.append(loop_terms if outward else -loop_terms)
        if not terms:
            return 0.0
        return 0.5 * _exact_sum(np.concatenate(terms))

    def to_dict(self) -> dict[str, Any]:
        """The geometry as a ``frod.geometry/1`` document (plain JSON-serialisable values).

        ``load_geometry(geometry.to_dict())`` gives back an equivalent geometry.
        """
        document: dict[str, Any] = {
            "format": FORMAT,
            "curves": [{"name": c.name, "kind": c.kind, "closed": bool(c.closed),
                        "points": c.points.tolist()} for c in self.curves],
        }
        if self.layers is not None:
            document["layers"] = {"thickness": float(self.layers.thickness),
                                  "max_aspect_ratio": float(self.layers.max_aspect_ratio),
                                  "law": self.layers.law}
        if self.disconnect:
            document["disconnect"] = [[a, b] for a, b in self.disconnect]
        document["tolerance"] = float(self.tolerance)
        return document


# --------------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------------

def load_geometry(source: GeometrySource) -> Geometry:
    """Read and validate a ``frod.geometry/1`` document.

    Parameters
    ----------
    source : str, bytes, os.PathLike or Mapping
        A path to a JSON file (``str`` or path-like), the JSON text itself (``str`` or
        ``bytes``), or an already parsed document (a mapping; ``points`` may also be an
        ``(n, 2)`` numpy array there). A ``str`` whose first non-blank character is ``{`` or
        ``[`` is taken as JSON text, any other ``str`` as a path.

    Returns
    -------
    Geometry
        The validated geometry. Its boundary graph and loops are already computed.

    Raises
    ------
    GeometryError
        At the first rule of the format the document breaks, with ``pointer`` (RFC 6901),
        ``curve`` and ``point`` locating it.
    TypeError
        If ``source`` is none of the accepted types.

    Examples
    --------
    >>> g = load_geometry('{"format": "frod.geometry/1", "curves": [{"name": "box", '
    ...                   '"kind": "farfield", "points": [[0, 0], [1, 0], [1, 1], [0, 1]]}]}')
    >>> g.curves[0].points.shape, g.fluid_area()
    ((4, 2), 1.0)
    """
    document = _parse_source(source)
    geometry = _read_document(document)
    _check_topology(geometry)
    return geometry


# --------------------------------------------------------------------------------------------
# Parsing the source
# --------------------------------------------------------------------------------------------

class _JsonObject(dict):
    """A JSON object that remembers keys given more than once (json keeps only the last)."""

    repeated: tuple = ()

    @classmethod
    def from_pairs(cls, pairs: list) -> "_JsonObject":
        obj = cls(pairs)
        if len(obj) != len(pairs):
            seen: set = set()
            repeated = []
            for key, _ in pairs:
                if key in seen:
                    repeated.append(key)
                seen.add(key)
            obj.repeated = tuple(repeated)
        return obj


def _parse_source(source: GeometrySource) -> Any:
    if isinstance(source, Mapping):
        return source
    if isinstance(source, (bytes, bytearray, memoryview)):
        return _parse_json(bytes(source))
    if isinstance(source, os.PathLike):
        return _parse_json(_read_file(Path(source)))
    if isinstance(source, str):
        if source.lstrip()[:1] in ("{", "["):
            return _parse_json(source)
        return _parse_json(_read_file(Path(source)))
    raise TypeError(f"load_geometry expects a path, JSON text or a mapping, "
                    f"not {type(source).__name__}")


def _read_file(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except (OSError, ValueError) as error:
        reason = getattr(error, "strerror", None) or str(error)
        raise GeometryError(f"cannot read geometry file {_short(str(path))}: {reason}") from None


def _parse_json(text: str | bytes) -> Any:
    try:
        # NaN and Infinity literals parse to floats here and are refused, with their location,
        # by the coordinate checks; rejecting them while parsing would lose the location.
        return json.loads(text, object_pairs_hook=_JsonObject.from_pairs)
    except json.JSONDecodeError as error:
        raise GeometryError(f"invalid JSON: {error.msg} at line {error.lineno}, "
                            f"column {error.colno}") from None
    except UnicodeDecodeError as error:
        raise GeometryError(f"invalid JSON: not UTF-8 text ({error.reason} at byte "
                            f"{error.start})") from None
    except RecursionError:
        raise GeometryError("invalid JSON: nested too deeply") from None


# --------------------------------------------------------------------------------------------
# Field-by-field validation
# --------------------------------------------------------------------------------------------

def _pointer(*parts: object) -> str:
    """RFC 6901 pointer from path parts (``~`` and ``/`` escaped in keys)."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def _short(value: object, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _is_number(value: object) -> bool:
    if type(value) is float or type(value) is int:
        return True
    return (isinstance(value, numbers.Real)
            and not isinstance(value, (bool, np.bool_)))


def _as_float(value: object) -> float:
    """The value as a float; an integer too large for a double becomes infinity."""
    try:
        return float(value)  # type: ignore[arg-type]
    except OverflowError:
        return math.inf


def _read_document(document: Any) -> Geometry:
    if not isinstance(document, Mapping):
        raise GeometryError("a geometry document must be a JSON object")
    _check_fields(document, _TOP_FIELDS, ())
    for required in ("format", "curves"):
        if required not in document:
            raise GeometryError(f"missing required field {required!r}",
                                pointer=_pointer(required))
    if not isinstance(document["format"], str) or document["format"] != FORMAT:
        raise GeometryError(f"format must be {FORMAT!r}, got {_short(document['format'])}",
                            pointer="/format")
    curves = _read_curves(document["curves"])
    names = {curve.name for curve in curves}
    layers = _read_layers(document.get("layers"))
    disconnect = _read_disconnect(document.get("disconnect", []), names)
    tolerance = _read_tolerance(document.get("tolerance", DEFAULT_TOLERANCE))
    return Geometry(curves=curves, layers=layers, disconnect=disconnect,
                    tolerance=tolerance)


def _check_fields(obj: Mapping, allowed: Sequence[str], where: tuple,
                  curve: str | None = None) -> None:
    repeated = getattr(obj, "repeated", ())
    if repeated:
        raise GeometryError(f"field {repeated[0]!r} is given twice",
                            pointer=_pointer(*where, repeated[0]), curve=curve)
    for key in obj:
        if key not in allowed:
            raise GeometryError(f"unknown field {_short(key)}",
                                pointer=_pointer(*where, key), curve=curve)


# Curves: names, kinds, points.

def _read_curves(raw: Any) -> tuple[Curve, ...]:
    if not isinstance(raw, (list, tuple)):
        raise GeometryError("curves must be a list of curve objects", pointer="/curves")
    curves = []
    seen: set[str] = set()
    for index, item in enumerate(raw):
        curve = _read_curve(item, index)
        if curve.name in seen:
            raise GeometryError(f"duplicate curve name {curve.name!r}",
                                pointer=_pointer("curves", index, "name"), curve=curve.name)
        seen.add(curve.name)
        curves.append(curve)
    return tuple(curves)


def _read_curve(item: Any, index: int) -> Curve:
    where = ("curves", index)
    if not isinstance(item, Mapping):
        raise GeometryError("a curve must be a JSON object", pointer=_pointer(*where))
    name = item.get("name")
    label = name if isinstance(name, str) and _valid_name(name) else None
    _check_fields(item, _CURVE_FIELDS, where, label)
    for required in ("name", "kind", "points"):
        if required not in item:
            raise GeometryError(f"missing required field {required!r}",
                                pointer=_pointer(*where, required), curve=label)
    if not isinstance(name, str):
        raise GeometryError(f"name must be a string, got {_short(name)}",
                            pointer=_pointer(*where, "name"))
    if len(name) > MAX_NAME_LENGTH:
        raise GeometryError(f"name {_short(name)} is longer than {MAX_NAME_LENGTH} "
                            f"characters", pointer=_pointer(*where, "name"))
    if label is None:
        raise GeometryError(f"invalid name {_short(name)}: use letters, digits, '_', '.' "
                            f"and '-', starting with a letter or '_'",
                            pointer=_pointer(*where, "name"))
    kind = item["kind"]
    if not isinstance(kind, str) or kind not in CURVE_KINDS:
        raise GeometryError(f"unknown kind {_short(kind)}: expected one of "
                            f"{', '.join(CURVE_KINDS)}", pointer=_pointer(*where, "kind"),
                            curve=name)
    closed = item.get("closed", kind != "wake")
    if not isinstance(closed, (bool, np.bool_)):
        raise GeometryError(f"closed must be true or false, got {_short(closed)}",
                            pointer=_pointer(*where, "closed"), curve=name)
    closed = bool(closed)
    if closed and kind == "wake":
        raise GeometryError("a wake must be an open curve (closed: false)",
                            pointer=_pointer(*where, "closed"), curve=name)
    points = _read_points(item["points"], where, name)
    if closed and len(points) >= 2 and np.array_equal(points[0], points[-1]):
        points = points[:-1]
    minimum = 3 if closed else 2
    if len(points) < minimum:
        raise GeometryError(f"{'a closed' if closed else 'an open'} curve needs at least "
                            f"{minimum} points, got {len(points)}",
                            pointer=_pointer(*where, "points"), curve=name)
    _check_segment_lengths(points, closed, where, name)
    return Curve(name=name, kind=kind, closed=closed, points=_read_only(points))


# Layers, disconnect, tolerance.

def _read_layers(raw: Any) -> Layers | None:
    if raw is None:
        return None
    if not isinstance(raw, Mapping):
        raise GeometryError("layers must be an object or null", pointer="/layers")
    _check_fields(raw, _LAYER_FIELDS, ("layers",))
    for required in ("thickness", "max_aspect_ratio"):
        if required not in raw:
            raise GeometryError(f"missing required field {required!r}",
                                pointer=_pointer("layers", required))
    thickness = _finite_number(raw["thickness"], "layers.thickness", "/layers/thickness")
    if not thickness > 0.0:
        raise GeometryError(f"layers.thickness must be > 0, got {thickness!r}",
                            pointer="/layers/thickness")
    ratio = _finite_number(raw["max_aspect_ratio"], "layers.max_aspect_ratio",
                           "/layers/max_aspect_ratio")
    if not ratio >= 1.0:
        raise GeometryError(f"layers.max_aspect_ratio must be >= 1, got {ratio!r}",
                            pointer="/layers/max_aspect_ratio")
    law = raw.get("law", LAYER_LAWS[0])
    if not isinstance(law, str) or law not in LAYER_LAWS:
        raise GeometryError(f"unknown layers.law {_short(law)}: expected "
                            f"{' or '.join(map(repr, LAYER_LAWS))}", pointer="/layers/law")
    return Layers(thickness=thickness, max_aspect_ratio=ratio, law=law)


def _read_disconnect(raw: Any, names: set[str]) -> tuple[tuple[str, str], ...]:
    if not isinstance(raw, (list, tuple)):
        raise GeometryError("disconnect must be a list of [name, name] pairs",
                            pointer="/disconnect")
    pairs = []
    for index, pair in enumerate(raw):
        where = ("disconnect", index)
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise GeometryError("a disconnect entry must be a pair of curve names",
                                pointer=_pointer(*where))
        for position, name in enumerate(pair):
            if not isinstance(name, str):
                raise GeometryError(f"a disconnect entry must name curves, got "
                                    f"{_short(name)}", pointer=_pointer(*where, position))
            if name not in names:
                # no `curve`: that field names a curve of the document, and this one is not
                raise GeometryError(f"disconnect names unknown curve {_short(name)}",
                                    pointer=_pointer(*where, position))
        if pair[0] == pair[1]:
            raise GeometryError(f"disconnect pairs curve {pair[0]!r} with itself",
                                pointer=_pointer(*where), curve=pair[0])
        pairs.append((pair[0], pair[1]))
    return tuple(pairs)


def _read_tolerance(raw: Any) -> float:
    low, high = TOLERANCE_RANGE
    tolerance = _finite_number(raw, "tolerance", "/tolerance")
    if not low <= tolerance <= high:
        raise GeometryError(f"tolerance must be in [{low}, {high}], got {tolerance!r}",
                            pointer="/tolerance")
    return tolerance


def _valid_name(name: str) -> bool:
    return len(name) <= MAX_NAME_LENGTH and _NAME_PATTERN.fullmatch(name) is not None


def _finite_number(value: Any, label: str, pointer: str) -> float:
    if not _is_number(value):
        raise GeometryError(f"{label} must be a number, got {_short(value)}", pointer=pointer)
    number = _as_float(value)
    if not math.isfinite(number):
        raise GeometryError(f"{label} must be finite, got {_short(value)}", pointer=pointer)
    return number


def _read_points(raw: Any, where: tuple, name: str) -> np.ndarray:
    """The points of a curve as a fresh (n, 2) float64 array, each value checked."""
    pointer = _pointer(*where, "points")
    if isinstance(raw, np.ndarray):
        if raw.ndim != 2 or raw.shape[1] != 2 or raw.dtype.kind not in "iuf":
            raise GeometryError("points must be an (n, 2) array of numbers", pointer=pointer,
                                curve=name)
        points = raw.astype(np.float64, copy=True)
    elif isinstance(raw, (list, tuple)):
        for index, point in enumerate(raw):
            # Fast path for what json produces; anything else gets the exact diagnosis.
            if type(point) is list and len(point) == 2:
                x, y = point
                if (type(x) is float or type(x) is int) and (type(y) is float or type(y) is int):
                    continue
            _diagnose_point(point, where, index, name)
        try:
            points = np.array(raw, dtype=np.float64).reshape(-1, 2)
        except OverflowError:  # an integer beyond the double range, reported as not finite
            points = np.array([[_as_float(v) for v in p] for p in raw],
                              dtype=np.float64).reshape(-1, 2)
    else:
        raise GeometryError("points must be a list of [x, y] pairs", pointer=pointer,
                            curve=name)
    # Normalise -0.0 to 0.0 so that equal coordinates are equal bit for bit.
    points += 0.0
    magnitude = np.abs(points)
    tiny = (magnitude > 0) & (magnitude < COORDINATE_FLOOR)
    if tiny.any() and magnitude.max() >= FLUSH_EXTENT and np.isfinite(magnitude).all():
        points[tiny] = 0.0
        magnitude[tiny] = 0.0
        tiny[:] = False
    bad = ~(magnitude <= COORDINATE_LIMIT) | tiny
    if bad.any():
        index, axis = (int(i) for i in np.argwhere(bad)[0])
        value = points[index, axis]
        if not math.isfinite(value):
            detail = "coordinate is not finite"
        elif abs(value) > COORDINATE_LIMIT:
            detail = f"coordinate {float(value)!r} exceeds the limit {COORDINATE_LIMIT:g}"
        else:
            detail = (f"coordinate {float(value)!r} is below {COORDINATE_FLOOR:g} in magnitude "
                      f"and the curve spans less than {FLUSH_EXTENT:g} (rescale the geometry)")
        raise GeometryError(detail, pointer=_pointer(*where, "points", index, axis),
                            curve=name, point=index)
    return points


def _diagnose_point(point: Any, where: tuple, index: int, name: str) -> None:
    pointer = _pointer(*where, "points", index)
    if not isinstance(point, (list, tuple, np.ndarray)) or len(point) != 2:
        raise GeometryError(f"a point must be a pair [x, y], got {_short(point)}",
                            pointer=pointer, curve=name, point=index)
    for axis, value in enumerate(point):
        if not _is_number(value):
            raise GeometryError(f"coordinate must be a number, got {_short(value)}",
                                pointer=f"{pointer}/{axis}", curve=name, point=index)


def _check_segment_lengths(points: np.ndarray, closed: bool, where: tuple, name: str) -> None:
    following = _cyclic_next(points) if closed else points[1:]
    leading = points if closed else points[:-1]
    repeats = np.flatnonzero(np.all(leading == following, axis=1))
    if repeats.size:
        # Segment k runs from point k to point k + 1, or from the last point back to point 0.
        first = int(repeats[0])
        index, original = (first + 1, first) if first + 1 < len(points) else (first, 0)
        raise GeometryError(f"zero-length segment: point {index} repeats point {original}",
                            pointer=_pointer(*where, "points", index), curve=name, point=index)


# --------------------------------------------------------------------------------------------
# Boundary graph, loops and topology
# --------------------------------------------------------------------------------------------

def _build_boundary_graph(curves: Sequence[Curve]) -> BoundaryGraph:
    counts = [len(c.points) for c in curves]
    offsets = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
    if curves:
        everything = np.concatenate([c.points for c in curves]).reshape(-1, 2) + 0.0
    else:
        everything = np.empty((0, 2))
    node_of_point, points = _merge_equal_points(everything)
    segments, segment_curve, curve_nodes = [], [], []
    for index, curve in enumerate(curves):
        nodes = node_of_point[offsets[index]:offsets[index + 1]]
        following = _cyclic_next(nodes) if curve.closed else nodes[1:]
        segments.append(np.column_stack((nodes[:curve.n_segments], following)))
        segment_curve.append(np.full(curve.n_segments, index, dtype=np.int64))
        curve_nodes.append(_read_only(nodes.copy()))
    segments_array = (np.concatenate(segments).astype(np.int64) if segments
                      else np.empty((0, 2), dtype=np.int64))
    segment_curve_array = (np.concatenate(segment_curve) if segment_curve
                           else np.empty(0, dtype=np.int64))
    is_wake = np.array([c.kind == "wake" for c in curves], dtype=bool)
    loop_segment = ~is_wake[segment_curve_array] if curves else np.empty(0, dtype=bool)
    return BoundaryGraph(points=_read_only(points),
                         segments=_read_only(segments_array),
                         segment_curve=_read_only(segment_curve_array),
                         curve_nodes=tuple(curve_nodes),
                         loop_segment=_read_only(np.ascontiguousarray(loop_segment)))


def _merge_equal_points(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Node index of every point (equal points share one) and the nodes' coordinates.

    Nodes are numbered in the order their first point appears, which keeps the numbering curve
    by curve in document order.
    """
    n = len(points)
    if n == 0:
        return np.empty(0, dtype=np.int64), np.empty((0, 2))
    order = np.lexsort((points[:, 1], points[:, 0]))  # stable: equal points keep their order
    ranked = points[order]
    starts_group = np.ones(n, dtype=bool)
    starts_group[1:] = np.any(ranked[1:] != ranked[:-1], axis=1)
    group_of_ranked = np.cumsum(starts_group) - 1
    first_point_of_group = order[starts_group]
    node_of_group = np.empty(len(first_point_of_group), dtype=np.int64)
    node_of_group[np.argsort(first_point_of_group, kind="stable")] = np.arange(
        len(first_point_of_group))
    node_of_point = np.empty(n, dtype=np.int64)
    node_of_point[order] = node_of_group[group_of_ranked]
    nodes = np.empty((len(first_point_of_group), 2))
    nodes[node_of_group] = points[first_point_of_group]
    return node_of_point, nodes


def _chain_loops(curves: Sequence[Curve], graph: BoundaryGraph) -> list[tuple]:
    """Closed curves and chains of open curves, as (curve indices, flipped flags, nodes),
    in the order of each loop's first curve.

    Assumes every end of an open non-wake curve meets exactly one other such end, which
    :func:`_check_shared_nodes` guarantees for a loaded geometry.
    """
    loops = []
    ends: dict[int, list[tuple[int, bool]]] = {}  # node -> [(curve, is its last point)]
    for index, curve in enumerate(curves):
        if curve.kind == "wake":
            continue
        nodes = graph.curve_nodes[index]
        if curve.closed:
            loops.append(((index,), (False,), nodes))
        else:
            ends.setdefault(int(nodes[0]), []).append((index, False))
            ends.setdefault(int(nodes[-1]), []).append((index, True))
    visited: set[int] = set()
    for index, curve in enumerate(curves):
        if curve.kind == "wake" or curve.closed or index in visited:
            continue
        members, flags, pieces = [], [], []
        current, backwards = index, False
        while current not in visited:
            visited.add(current)
            nodes = graph.curve_nodes[current]
            run = nodes[::-1] if backwards else nodes
            members.append(current)
            flags.append(backwards)
            pieces.append(run[:-1])  # the last node is the next curve's first
            exit_node = int(run[-1])
            exit_end = (current, not backwards)
            partners = [e for e in ends.get(exit_node, []) if e != exit_end]
            if not partners:
                break
            current, at_last = partners[0]
            backwards = at_last
        loops.append((tuple(members), tuple(flags), np.concatenate(pieces)))
    loops.sort(key=lambda loop: loop[0][0])
    return loops


def _nest_loops(graph: BoundaryGraph, chained: list[tuple]) -> tuple[Loop, ...]:
    if not chained:
        return ()
    points = graph.points
    loop_nodes = [nodes for _, _, nodes in chained]
    # A loop's first node lies on no other loop (loops share no nodes and do not touch), so it
    # tells which loops contain the whole loop.
    depth = _count_enclosing_loops(points, loop_nodes, points[[n[0] for n in loop_nodes]],
                                   np.arange(len(loop_nodes)))
    return tuple(Loop(curves=members, flipped=flags, nodes=_read_only(nodes.copy()),
                      signed_area=_signed_area(points[nodes]), depth=int(d))
                 for (members, flags, nodes), d in zip(chained, depth))


def _count_enclosing_loops(points: np.ndarray, loop_nodes: Sequence[np.ndarray],
                           queries: np.ndarray, left_out: np.ndarray) -> np.ndarray:
    """For each query point, how many loops (but the one ``left_out``, or -1) contain it."""
    segments = np.concatenate([np.column_stack((n, _cyclic_next(n))) for n in loop_nodes])
    offsets = np.concatenate(([0], np.cumsum([len(n) for n in loop_nodes]))).astype(np.int64)
    # Column by column: NumPy reduces an (n, 2) array along axis 0 about 20 times slower.
    boxes = np.array([(points[n, 0].min(), points[n, 1].min(), points[n, 0].max(),
                       points[n, 1].max()) for n in loop_nodes], dtype=np.float64)
    return _crossings_cy.containment_depth(points, segments, offsets, boxes,
                                           np.asarray(queries, dtype=np.float64).reshape(-1, 2),
                                           np.asarray(left_out, dtype=np.int64))


# Veltkamp's splitter 2**27 + 1: a double splits into two halves of 26 significant bits each,
# whose pairwise products are exact doubles (Dekker's two-product).
_SPLITTER = 134217729.0


def _split(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = _SPLITTER * a
    high = c - (c - a)
    return high, a - high


def _two_product(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p, e)`` with ``p = fl(a * b)`` and ``p + e == a * b`` exactly (Dekker).

    Exact for the loader's coordinates (magnitudes in [1e-40, 1e100]: no product or split
    overflows or leaves the normal range); numpy never fuses these multiplies and adds.
    """
    p = a * b
    a_high, a_low = _split(a)
    b_high, b_low = _split(b)
    e = a_low * b_low - (((p - a_high * b_high) - a_low * b_high) - a_high * b_low)
    return p, e


def _shoelace_terms(polygon: np.ndarray) -> np.ndarray:
    """Doubles whose exact sum is twice the signed area of ``polygon`` ((n, 2), closed
    implicitly): each shoelace product ``x_i y_{i+1}`` and ``x_{i+1} y_i`` as an error-free
    pair. O(n) and vectorised."""
    x, y = polygon[:, 0], polygon[:, 1]
    left, left_error = _two_product(x, _cyclic_next(y))
    right, right_error = _two_product(_cyclic_next(x), y)
    return np.concatenate((left, left_error, -right, -right_error))


def _exact_sum(terms: np.ndarray) -> float:
    """The double nearest the exact sum of ``terms`` (finite doubles), like ``math.fsum`` but
    vectorised: ~10x faster on millions of terms.

    Error-free extraction (Rump, Ogita and Oishi, "Accurate floating-point summation", 2008):
    with ``sigma = 2**k`` and every ``|t| <= sigma / (2 N)``, ``q = (sigma + t) - sigma`` is
    ``t`` rounded to a multiple of ``2**(k - 53)``, ``t - q`` is exact, and the ``N`` values
    ``q`` add up exactly in any order (every partial sum is a multiple of ``2**(k - 53)``
    below ``sigma``). Each round keeps the exact sum of the extracted parts and goes on with
    the remainders, ~29 bits smaller for 4e6 terms; remainders are exact pieces of the terms,
    so after finitely many rounds (a few for coordinates of one scale) none is left.
    ``math.fsum`` of the rounds' sums is then correctly rounded.
    """
    parts: list[float] = []
    rest = np.asarray(terms, dtype=np.float64).ravel()
    while True:
        rest = rest[rest != 0.0]
        if len(rest) <= 256:
            parts.extend(rest.tolist())
            break
        exponent = math.frexp(float(np.max(np.abs(rest))))[1]   # every |t| < 2**exponent
        sigma = math.ldexp(1.0, exponent + (len(rest) - 1).bit_length() + 1)
        extracted = (sigma + rest) - sigma
        parts.append(float(np.sum(extracted)))
        rest = rest - extracted
    return math.fsum(parts)


def _signed_area(polygon: np.ndarray) -> float:
    """The polygon's signed area, exact then rounded once (the correctly rounded sum of the
    exact terms of :func:`_shoelace_terms`; halving it is exact)."""
    return 0.5 * _exact_sum(_shoelace_terms(np.asarray(polygon, dtype=np.float64)))


def _check_topology(geometry: Geometry) -> None:
    """Enforce the rules that involve several segments: sharing, crossings, loops, nesting."""
    curves = geometry.curves
    graph = geometry.boundary_graph()
    _check_near_points(curves, graph)
    _check_shared_nodes(curves, graph)
    _check_crossings(curves, graph)
    loops = geometry.loops()
    _check_domain(curves, loops)
    _check_wakes(curves, graph, loops)


def _point_pointer(curve_index: int, point: int) -> str:
    return _pointer("curves", curve_index, "points", point)


def _check_near_points(curves: Sequence[Curve], graph: BoundaryGraph) -> None:
    """Distinct nodes closer than :data:`NEAR_POINT_SHARE` of the longest face at either.

    Such a pair is almost always one point written twice with rounding in between: a wake
    whose start was computed apart from its trailing edge (1e-17 off it), chained ends or a
    closing point that differ in the last bit. Compared exactly, they pass as distinct, and
    the mesh gets two nodes where one was meant, with cells of no area between them; no
    spacing the mesher could honour is that fine.
    """
    points, segments = graph.points, graph.segments
    if len(points) < 2 or len(segments) == 0:
        return
    face = np.hypot(*(points[segments[:, 1]] - points[segments[:, 0]]).T)
    longest = np.zeros(len(points))
    np.maximum.at(longest, segments[:, 0], face)
    np.maximum.at(longest, segments[:, 1], face)
    reach = NEAR_POINT_SHARE * float(longest.max())
    # Any pair within `reach` shares an x-cell of width 2 reach in one of two staggered grids;
    # within a cell, sorted by y, the pair is at most a few places apart. Both grids are
    # sorted as one array (grid, cell, y): a node's entry in grid g is node + g n.
    n = len(points)
    cell = np.floor(np.concatenate((points[:, 0], points[:, 0] + reach)) / (2.0 * reach))
    grid = np.repeat((0, 1), n)
    y = np.concatenate((points[:, 1], points[:, 1]))
    order = np.lexsort((y, cell, grid))
    pairs = []
    for step in range(1, NEAR_POINT_NEIGHBOURS + 1):
        a, b = order[:-step], order[step:]
        close = (grid[a] == grid[b]) & (cell[a] == cell[b]) & (np.abs(y[b] - y[a]) <= reach)
        pairs.append(np.column_stack((a[close] % n, b[close] % n)))
    pairs = np.concatenate(pairs)
    if not len(pairs):
        return
    gap = np.hypot(*(points[pairs[:, 1]] - points[pairs[:, 0]]).T)
    near = gap < NEAR_POINT_SHARE * np.minimum(longest[pairs[:, 0]], longest[pairs[:, 1]])
    if not near.any():
        return
    pairs, gap = np.sort(pairs[near], axis=1), gap[near]
    # Nodes are numbered by their first point in document order: report the pair whose later
    # node comes first, at that node's first point.
    k = int(np.lexsort((pairs[:, 0], pairs[:, 1]))[0])
    earlier, later = (_first_point_of_node(curves, graph, int(v)) for v in pairs[k])
    a, b = curves[earlier[0]].name, curves[later[0]].name
    u, v = pairs[k]
    if np.any(np.all(segments == (u, v), axis=1) | np.all(segments == (v, u), axis=1)):
        beside = min(longest[u], longest[v])
        detail = (f"curve {b!r} has a face {gap[k]:.2g} long (points {earlier[1]} to "
                  f"{later[1]}) beside faces of {beside:.2g}: one point written twice? Give "
                  f"both the same coordinates or leave one out")
    else:
        whom = "itself" if earlier[0] == later[0] else f"curve {a!r}"
        detail = (f"curve {b!r} nearly touches {whom}: point {later[1]} is {gap[k]:.2g} from "
                  f"point {earlier[1]}{'' if earlier[0] == later[0] else f' of {a!r}'}; a shared "
                  f"point needs the same coordinates")
    raise GeometryError(detail, pointer=_point_pointer(*later), curve=b, point=later[1])


def _first_point_of_node(curves: Sequence[Curve], graph: BoundaryGraph,
                         node: int) -> tuple[int, int]:
    """(curve index, point index) of the first point in document order that is ``node``."""
    for index, nodes in enumerate(graph.curve_nodes):
        hits = np.flatnonzero(nodes == node)
        if hits.size:
            return index, int(hits[0])
    raise ValueError(f"node {node} is on no curve")


def _check_shared_nodes(curves: Sequence[Curve], graph: BoundaryGraph) -> None:
    """Nodes may be shared only by chained curve ends, or by a wake's start and its wall."""
    if not curves:
        return
    owners = np.concatenate([np.full(len(c.points), i) for i, c in enumerate(curves)])
    positions = np.concatenate([np.arange(len(c.points)) for c in curves])
    node_of_point = np.concatenate(graph.curve_nodes)
    count = np.bincount(node_of_point, minlength=len(graph.points))
    on_loop_curve = np.concatenate([np.full(len(c.points), c.kind != "wake") for c in curves])
    loop_uses = np.bincount(node_of_point[on_loop_curve], minlength=len(graph.points))
    shared_points = np.flatnonzero(count[node_of_point] > 1)
    by_node: dict[int, list[tuple[int, int]]] = {}
    for p in shared_points:  # in document order
        by_node.setdefault(int(node_of_point[p]), []).append((int(owners[p]), int(positions[p])))
    # Report the problem met first in document order: nodes by where they become shared.
    for occurrences in sorted(by_node.values(), key=lambda occ: occ[1]):
        _check_one_shared_node(curves, occurrences)
    for index, curve in enumerate(curves):
        if curve.kind == "wake" or curve.closed:
            continue
        nodes = graph.curve_nodes[index]
        for position in (0, len(nodes) - 1):
            if loop_uses[nodes[position]] == 1:
                raise GeometryError(
                    f"open curve {curve.name!r} does not chain into a closed loop: its "
                    f"{'first' if position == 0 else 'last'} point meets no other curve's end",
                    pointer=_point_pointer(index, position), curve=curve.name, point=position)


def _check_one_shared_node(curves: Sequence[Curve], occurrences: list[tuple[int, int]]) -> None:
    def is_open_end(curve_index: int, position: int) -> bool:
        curve = curves[curve_index]
        return (not curve.closed and curve.kind != "wake"
                and position in (0, len(curve.points) - 1))

    def fail(detail: str, at: tuple[int, int]) -> None:
        raise GeometryError(detail, pointer=_point_pointer(*at), curve=curves[at[0]].name,
                            point=at[1])

    def touch(first: tuple[int, int], later: tuple[int, int]) -> None:
        a, b = curves[first[0]].name, curves[later[0]].name
        if first[0] == later[0]:
            fail(f"curve {b!r} touches itself: point {later[1]} repeats point {first[1]}", later)
        fail(f"curve {b!r} touches curve {a!r} (point {later[1]} of {b!r} is point "
             f"{first[1]} of {a!r})", later)

    wake_starts = [o for o in occurrences if curves[o[0]].kind == "wake" and o[1] == 0]
    others = [o for o in occurrences if o not in wake_starts]
    for occurrence in occurrences:
        if curves[occurrence[0]].kind == "wake" and occurrence[1] != 0:
            earlier = occurrences[0] if occurrences[0] != occurrence else occurrences[1]
            touch(earlier, occurrence)
    if len(wake_starts) > 1:
        first, later = wake_starts[0], wake_starts[1]
        fail(f"wake {curves[later[0]].name!r} starts on the same node as wake "
             f"{curves[first[0]].name!r}", later)
    if len(others) > 2:
        fail(f"three curves meet at point {others[2][1]} of {curves[others[2][0]].name!r}; "
             f"only two curve ends may be chained at a node", others[2])
    if len(others) == 2 and not (is_open_end(*others[0]) and is_open_end(*others[1])):
        touch(others[0], others[1])
    if wake_starts and not any(curves[c].kind == "wall" for c, _ in others):
        wake, host = wake_starts[0], others[0]
        fail(f"wake {curves[wake[0]].name!r} starts on a node of {curves[host[0]].kind} "
             f"curve {curves[host[0]].name!r}; a wake may start only on a wall node", wake)


def _check_crossings(curves: Sequence[Curve], graph: BoundaryGraph) -> None:
    s, t, kind = _crossings_cy.first_conflict(graph.points, graph.segments)
    if s < 0:
        return
    # Name the later segment first: it belongs to the curve that came to spoil the others.
    later, earlier = max(s, t), min(s, t)
    first_segment = np.concatenate(([0], np.cumsum([c.n_segments for c in curves])))
    ci, cj = int(graph.segment_curve[later]), int(graph.segment_curve[earlier])
    k, m = later - int(first_segment[ci]), earlier - int(first_segment[cj])
    verb = _crossings_cy.CONFLICT_NAMES[kind]
    name, other = curves[ci].name, curves[cj].name
    if ci == cj:
        detail = f"curve {name!r} {verb} itself (segments {m} and {k})"
    else:
        detail = (f"curve {name!r} {verb} curve {other!r} "
                  f"(segment {k} of {name!r}, segment {m} of {other!r})")
    raise GeometryError(detail, pointer=_point_pointer(ci, k), curve=name, point=k)


def _check_domain(curves: Sequence[Curve], loops: tuple[Loop, ...]) -> None:
    if not loops:
        raise GeometryError("no enclosing loop: the domain needs a closed curve or a chain of "
                            "open curves around the fluid", pointer="/curves")
    outermost = [loop for loop in loops if loop.depth == 0]
    if len(outermost) > 1:
        enclosing = max(outermost, key=lambda loop: loop.area)
        stray = next(loop for loop in outermost if loop is not enclosing)
        index = stray.curves[0]
        raise GeometryError(f"curve {curves[index].name!r} lies outside the loop of "
                            f"{curves[enclosing.curves[0]].name!r}: all curves must lie inside "
                            f"one outermost loop", pointer=_pointer("curves", index),
                            curve=curves[index].name)


def _check_wakes(curves: Sequence[Curve], graph: BoundaryGraph, loops: tuple[Loop, ...]) -> None:
    wakes = [i for i, c in enumerate(curves) if c.kind == "wake"]
    if not wakes:
        return
    uses = np.bincount(np.concatenate(graph.curve_nodes), minlength=len(graph.points))
    # A wake crosses no loop, so any of its points off the walls tells where all of it lies;
    # for a wake starting on a wall, point 1 also tells which side of the wall it leaves to.
    probes = [1 if uses[graph.curve_nodes[i][0]] > 1 else 0 for i in wakes]
    depth = _count_enclosing_loops(graph.points, [loop.nodes for loop in loops],
                                   np.array([curves[i].points[p] for i, p in zip(wakes, probes)]),
                                   np.full(len(wakes), -1))
    for index, probe, d in zip(wakes, probes, depth):
        if d % 2 == 0:
            raise GeometryError(f"wake {curves[index].name!r} lies outside the fluid",
                                pointer=_point_pointer(index, probe), curve=curves[index].name,
                                point=probe)
