"""Reading a submitted geometry body: strict JSON, refused early when it is too big to be one.

:func:`parse_geometry_body` turns the bytes of ``POST /v1/mesh-jobs`` into a JSON object or
raises the :class:`~service.problems.Problem` that answers them. Its order is chosen so that a
hostile body costs little: bodies with more points (or JSON values) than the server takes are
counted and refused on their bytes, before a parser builds millions of Python objects for them;
``NaN``/``Infinity`` are refused while parsing; nesting too deep for the parser ends it at once.
"""

from __future__ import annotations

import json
import re
from typing import Any

import orjson

from .problems import Problem

__all__ = ["count_points", "parse_geometry_body"]

# A JSON array of two numbers: in a frod.geometry/1 document only points look like this (curve
# names cannot hold brackets), so counting them counts the points without parsing.
_POINT = re.compile(rb"\[\s*-?\d[\d.eE+-]*\s*,\s*-?\d[\d.eE+-]*\s*\]")
# A geometry's JSON values are about three per point (the pair and its two numbers), plus a few
# per curve; this many commas per allowed point, plus some room, is far more than any has.
_COMMAS_PER_POINT = 3
_COMMA_SLACK = 10_000


def _reject_constant(name: str) -> float:
    # Python's json module takes NaN and Infinity; JSON (RFC 8259) does not.
    raise ValueError(f"{name} is not a JSON value")


def count_points(document: dict[str, Any]) -> int:
    """Number of boundary points in a parsed geometry document (0 where it has no curves)."""
    curves = document.get("curves")
    if not isinstance(curves, list):
        return 0
    return sum(len(c["points"]) for c in curves
               if isinstance(c, dict) and isinstance(c.get("points"), list))


def _too_large(max_points: int, detail: str, **extensions: Any) -> Problem:
    return Problem(422, "geometry-too-large", detail, title="Geometry too large",
                   max_points=max_points, **extensions)


def _brackets_balance(body: bytes) -> bool:
    """Whether ``body`` closes as many arrays and objects as it opens (strings not excepted:
    this only tells a deep document from a truncated one)."""
    return (body.count(b"[") == body.count(b"]")) and (body.count(b"{") == body.count(b"}"))


def _parse_refused_body(body: bytes) -> Any:
    """Parse with json a body orjson refused: the document, or the Problem that says why."""
    try:
        return json.loads(body, parse_constant=_reject_constant)
    except RecursionError as exc:
        if _brackets_balance(body):
            raise Problem(422, "json-too-deep", "The body nests arrays or objects deeper than "
                          "this server reads; a geometry needs four levels.",
                          title="JSON nested too deeply") from None
        raise Problem(400, "malformed-json", "The body is not valid JSON: it opens arrays or "
                      "objects it never closes.", title="Malformed JSON") from exc
    except (UnicodeDecodeError, ValueError) as exc:
        raise Problem(400, "malformed-json", f"The body is not valid JSON: {exc}.",
                      title="Malformed JSON") from exc


def parse_geometry_body(body: bytes, *, max_points: int) -> dict[str, Any]:
    """The JSON object of a geometry submission.

    Parameters
    ----------
    body : bytes
        The request body (already within the size limit).
    max_points : int
        Most boundary points a geometry may have (``FROD_MAX_POINTS``).

    Returns
    -------
    dict
        The parsed document; the mesher's loader still has to validate it.

    Raises
    ------
    Problem
        400 ``malformed-json`` (not JSON, or ``NaN``/``Infinity``), 422 ``json-too-deep``
        (well-formed but nested deeper than the parser goes), 422 ``geometry-too-large`` (more
        points than ``max_points``, or more JSON values than such a geometry can have) and 422
        ``geometry-invalid`` (not a JSON object).
    """
    points = len(_POINT.findall(body))
    if points > max_points:
        raise _too_large(max_points, f"The geometry has {points} points; this server takes at "
                         f"most {max_points}.", points=points)
    values = body.count(b",") + 1
    if values > _COMMAS_PER_POINT * max_points + _COMMA_SLACK:
        raise _too_large(max_points, f"The body holds about {values} JSON values, more than a "
                         f"geometry of at most {max_points} points can have.")
    try:
        # orjson reads a valid document three times faster than json; what it refuses is read
        # again by json, whose errors name the fault (and which keeps the diagnosis of a
        # number beyond the double range to the mesher's loader, which names its point).
        document = orjson.loads(body)
    except orjson.JSONDecodeError:
        document = _parse_refused_body(body)
    if not isinstance(document, dict):
        raise Problem(422, "geometry-invalid", "The body must be a JSON object, a "
                      "frod.geometry/1 document.", title="Invalid geometry", pointer="",
                      curve=None, point=None, errors=[{"pointer": "", "curve": None,
                                                       "point": None,
                                                       "detail": "not a JSON object"}])
    points = count_points(document)
    if points > max_points:
        raise _too_large(max_points, f"The geometry has {points} points; this server takes at "
                         f"most {max_points}.", points=points)
    return document
