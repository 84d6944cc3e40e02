"""Cell quality, neighbour area ratios, the paper's bounds and the quality report.

Definitions used throughout (angles in degrees):

- *minimum / maximum angle* of a triangle: its smallest / largest interior angle;
- *aspect ratio*: the longest edge divided by the triangle's height onto that edge,
  ``L / (2 A / L) = L**2 / (2 A)``. It is ``2 / sqrt(3) ~ 1.1547`` for an equilateral
  triangle (the smallest possible value), 2 for a right isosceles triangle, and for a
  cell of a stretched layer (half of a thin quad of width ``w`` and height ``t``, long
  side along the wall) it is ``(w**2 + t**2) / (w t) ~ w / t``, the layer's stretching;
- *height* of a cell: twice its area over its longest edge (the height used above);
- *neighbour area ratio*: for two triangles sharing an edge, the larger area over the
  smaller one (>= 1).

All functions are pure functions of a :class:`~mesher_core.Mesh` and vectorised with
NumPy: on a 10^6-triangle mesh :func:`cell_quality` takes ~0.1 s and the full
:func:`quality` report ~1 s.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Any

import numpy as np

from ._mesh import Mesh

try:
    from .io._sort_cy import edge_order as _edge_order
except ImportError:  # not built: numpy's stable argsort gives the same order
    _edge_order = None

__all__ = ["cell_quality", "frod_bounds", "neighbour_area_ratios", "quality"]

#: Bin edges of the paper's histograms (figures 13-15).
MAX_ANGLE_BINS = np.arange(0.0, 180.0 + 5.0, 5.0)
MIN_ANGLE_BINS = np.arange(0.0, 60.0 + 2.5, 2.5)
AREA_RATIO_BINS = np.arange(1.0, 5.0 + 0.25, 0.25)

#: Measured angles may exceed the bounds by this much (degrees) before a cell counts as
#: violating them: the bounds are for an idealised placement, the mesher rounds.
ANGLE_SLACK = 0.5

#: At most this many violating cells are located (by centroid) in the certificate.
MAX_LISTED_VIOLATIONS = 50

#: A boundary face seen from the flattest corner of a cell above this angle (degrees), under
#: more than this angle, is reported as too coarse for the mesh around it: no node is ever
#: added on a boundary, so only the user can mend those cells, by giving the face more points.
COARSE_FACE_ANGLE = 135.0
#: ... when it is over this many times longer than the shortest face it meets.
COARSE_FACE_RATIO = 3.0
#: At most this many coarse faces are listed, flattest cell first, found from at most this
#: many flat cells, flattest first.
MAX_LISTED_FACES = 20
MAX_EXAMINED_CELLS = 4096
#: At most this many of the faces far longer than a face they meet (the worst jumps), and
#: this many of the longest faces, are examined.
MAX_EXAMINED_FACES = 1024


def _check_mesh(mesh: Mesh) -> None:
    if not isinstance(mesh, Mesh):
        raise TypeError(f"expected a Mesh, got {type(mesh).__name__}")


def _cell_measures(mesh: Mesh) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """:func:`cell_quality`'s arrays, and the height of every cell."""
    cells, heights, _ = _cell_measures_and_areas(mesh)
    return cells, heights


def _cell_measures_and_areas(mesh: Mesh
                             ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """:func:`cell_quality`'s arrays, the height of every cell, and ``mesh.areas()``.

    Works on contiguous (M,) columns rather than (M, 3) blocks: reductions along a short
    last axis are several times slower in NumPy than element-wise ``minimum``/``maximum``.
    The signed areas are computed from the same columns with the very operations of
    :meth:`Mesh.areas` (``x2 - x0`` is ``-(x0 - x2)`` exactly), so they are bit for bit the same.
    """
    triangles = mesh.triangles
    x, y = mesh.points[:, 0], mesh.points[:, 1]
    x0, x1, x2 = (x[triangles[:, k]] for k in range(3))
    y0, y1, y2 = (y[triangles[:, k]] for k in range(3))
    # Edge k runs from corner k to corner k + 1.
    ex = (x1 - x0, x2 - x1, x0 - x2)
    ey = (y1 - y0, y2 - y1, y0 - y2)
    twice_area = np.abs(ex[0] * ey[1] - ey[0] * ex[1])
    # The angle at corner k lies between edge k and the reversed edge k - 1. atan2 of
    # (|cross|, dot) stays accurate near 0 and 180 degrees, where arccos of a
    # normalised dot product loses half its digits.
    angles = [np.degrees(np.arctan2(twice_area, -(ex[k] * ex[k - 1] + ey[k] * ey[k - 1])))
              for k in range(3)]
    squared = [ex[k] * ex[k] + ey[k] * ey[k] for k in range(3)]
    longest_squared = np.maximum(np.maximum(squared[0], squared[1]), squared[2])
    with np.errstate(divide="ignore", invalid="ignore"):
        aspect = np.where(twice_area > 0, longest_squared / twice_area, np.inf)
        heights = np.where(longest_squared > 0, twice_area / np.sqrt(longest_squared), 0.0)
    cells = {
        "min_angle": np.minimum(np.minimum(angles[0], angles[1]), angles[2]),
        "max_angle": np.maximum(np.maximum(angles[0], angles[1]), angles[2]),
        "aspect_ratio": aspect,
    }
    # Mesh.areas(): 0.5 * (d1x * d2y - d1y * d2x) with d1 = p1 - p0 and d2 = p2 - p0.
    areas = 0.5 * (ex[0] * -ey[2] - ey[0] * -ex[2])
    return cells, heights, areas


def cell_quality(mesh: Mesh) -> dict[str, np.ndarray]:
    """Minimum angle, maximum angle and aspect ratio of every triangle.

    Parameters
    ----------
    mesh : Mesh
        The mesh to measure.

    Returns
    -------
    dict of str to (M,) float64 array
        ``min_angle`` and ``max_angle`` in degrees, and ``aspect_ratio`` (longest edge
        over the height onto it; ``inf`` for a triangle of zero area). The order is the
        order of ``mesh.triangles``. Orientation is ignored: an inverted triangle has the
        same angles as its mirror image.
    """
    _check_mesh(mesh)
    cells, _ = _cell_measures(mesh)
    return cells


def _neighbour_pairs(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(first, second)`` of the two triangles on each interior edge.

    An edge shared by more than two triangles (invalid, but possible in a broken mesh)
    yields one pair per consecutive pair of its triangles.
    """
    triangles = mesh.triangles
    edges = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    low, high = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
    keys = low * max(mesh.n_points, 1) + high
    if _edge_order is not None and len(keys):
        order = _edge_order(low.astype(np.int64, copy=False), high.astype(np.int64, copy=False),
                            max(mesh.n_points, 1))
    else:
        order = np.argsort(keys, kind="stable")
    shared = keys[order[1:]] == keys[order[:-1]]
    return order[:-1][shared] // 3, order[1:][shared] // 3


def _area_ratios(areas: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    a1, a2 = np.abs(areas[first]), np.abs(areas[second])
    small, large = np.minimum(a1, a2), np.maximum(a1, a2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(small > 0, large / np.where(small > 0, small, 1.0), np.inf)


def neighbour_area_ratios(mesh: Mesh) -> np.ndarray:
    """Area ratio of the two triangles on every interior edge.

    Parameters
    ----------
    mesh : Mesh
        The mesh to measure.

    Returns
    -------
    (K,) float64 array
        ``max(A1, A2) / min(A1, A2)`` for each edge shared by two triangles (``inf``
        when one of them has zero area), in no particular order.
    """
    _check_mesh(mesh)
    first, second = _neighbour_pairs(mesh)
    return _area_ratios(mesh.areas(), first, second)


def frod_bounds(a: float) -> dict[str, float]:
    """The paper's quality bounds for spacing tolerance ``a`` (section 5).

    They hold for a Delaunay mesh built by the frontal rows with zero spacing gradient.
    With ``s = 1 + sqrt(1/a**2 - 1/4)``:

    - ``gamma = 2 atan(s - 1/(4s))``, the largest angle (also ``180 - 2 beta``);
    - ``beta = 2 atan(1/(2s))``, the smallest angle;
    - ``A = tan(gamma/2)**2`` and ``B = 2s/sqrt(3)``, neighbour area ratios in the
      paper's cases A and B.

    Parameters
    ----------
    a : float
        Spacing tolerance, ``0 < a <= 2`` (the method uses 0.5 to 1).

    Returns
    -------
    dict
        ``gamma`` and ``beta`` in degrees, ``A`` and ``B`` (dimensionless).
    """
    if isinstance(a, bool) or not isinstance(a, Real) or not math.isfinite(a):
        raise ValueError(f"spacing tolerance must be a finite number, got {a!r}")
    if not 0.0 < a <= 2.0:
        raise ValueError(f"spacing tolerance must satisfy 0 < a <= 2, got {a!r}")
    s = 1.0 + math.sqrt(1.0 / a**2 - 0.25)
    gamma = 2.0 * math.atan(s - 1.0 / (4.0 * s))
    beta = 2.0 * math.atan(1.0 / (2.0 * s))
    return {
        "gamma": math.degrees(gamma),
        "beta": math.degrees(beta),
        "A": math.tan(gamma / 2.0) ** 2,
        "B": 2.0 * s / math.sqrt(3.0),
    }


def _number(value: Any) -> float | None:
    """A JSON-safe float: ``None`` for NaN and infinities (strict JSON has neither)."""
    value = float(value)
    return value if math.isfinite(value) else None


def _extreme(values: np.ndarray, reducer) -> float | None:
    return _number(reducer(values)) if len(values) else None


def _share(mask: np.ndarray) -> float | None:
    return float(np.count_nonzero(mask)) / len(mask) if len(mask) else None


def _histogram(values: np.ndarray, edges: np.ndarray, *, overflow: bool = False) -> dict:
    """Counts in ``[edges[i], edges[i+1])``; the last bin is closed unless ``overflow``
    is set, in which case values ``>= edges[-1]`` are counted apart."""
    values = values[~np.isnan(values)]
    # The edges are evenly spaced and exact in binary (multiples of 5, 2.5 and 0.25), so
    # NumPy's uniform-bin path (no sort) counts exactly as with the explicit edges.
    bins, span = len(edges) - 1, (float(edges[0]), float(edges[-1]))
    if not np.array_equal(np.linspace(span[0], span[1], bins + 1), edges):
        bins, span = edges, None  # uneven edges: count against them explicitly
    if overflow:
        counts, _ = np.histogram(values[values < edges[-1]], bins=bins, range=span)
        extra = {"overflow": int(np.count_nonzero(values >= edges[-1]))}
    else:
        counts, _ = np.histogram(values, bins=bins, range=span)
        extra = {}
    return {"bin_edges": edges.tolist(), "counts": counts.tolist(), **extra}


def _centroids(mesh: Mesh, cells: np.ndarray) -> list[list[float]]:
    return mesh.points[mesh.triangles[cells]].mean(axis=1).tolist()


def _worst(cells: np.ndarray, badness: np.ndarray) -> np.ndarray:
    """The (at most) :data:`MAX_LISTED_VIOLATIONS` cells with the largest badness."""
    order = np.argsort(-badness, kind="stable")[:MAX_LISTED_VIOLATIONS]
    return cells[order]


def _certified_cells(mesh: Mesh) -> tuple[np.ndarray, dict[str, int]]:
    """Cells where the proofs apply, and how many cells each exclusion rule removes."""
    n_cells = mesh.n_triangles
    on_boundary = np.zeros(mesh.n_points, dtype=bool)
    for edges in mesh.boundary_edges.values():
        on_boundary[edges.ravel()] = True
    touches_boundary = (on_boundary[mesh.triangles].any(axis=1) if n_cells
                        else np.zeros(0, dtype=bool))
    protected = np.asarray(mesh.cell_data.get("protected", np.zeros(n_cells))) != 0
    in_layer = np.asarray(mesh.cell_data.get("layer", np.full(n_cells, -1))) >= 0
    certified = ~(touches_boundary | protected | in_layer)
    excluded = {
        "boundary": int(np.count_nonzero(touches_boundary)),
        "protected": int(np.count_nonzero(protected)),
        "layer": int(np.count_nonzero(in_layer)),
    }
    return certified, excluded


def _certificate(mesh: Mesh, tolerance: float, bounds: dict[str, float],
                 cells: dict[str, np.ndarray], first: np.ndarray, second: np.ndarray,
                 ratios: np.ndarray) -> dict:
    certified, excluded = _certified_cells(mesh)
    indices = np.flatnonzero(certified)
    max_angle = cells["max_angle"][indices]
    min_angle = cells["min_angle"][indices]
    pair_certified = certified[first] & certified[second]
    certified_ratios = ratios[pair_certified]

    over_gamma = max_angle > bounds["gamma"] + ANGLE_SLACK
    under_beta = min_angle < bounds["beta"] - ANGLE_SLACK
    gamma_cells = _worst(indices[over_gamma], max_angle[over_gamma])
    beta_cells = _worst(indices[under_beta], -min_angle[under_beta])
    return {
        "tolerance": float(tolerance),
        "bounds": bounds,
        "angle_slack": ANGLE_SLACK,
        "cells": int(len(indices)),
        "excluded": excluded,
        "measured": {
            "max_angle": _extreme(max_angle, np.max),
            "min_angle": _extreme(min_angle, np.min),
            "max_area_ratio": _extreme(certified_ratios, np.max),
        },
        "violations": {
            "gamma": int(np.count_nonzero(over_gamma)),
            "beta": int(np.count_nonzero(under_beta)),
            "area_ratio_A": int(np.count_nonzero(certified_ratios > bounds["A"])),
            "area_ratio_B": int(np.count_nonzero(certified_ratios > bounds["B"])),
        },
        "gamma_violations": _centroids(mesh, gamma_cells),
        "beta_violations": _centroids(mesh, beta_cells),
        "gamma_holds": not bool(over_gamma.any()),
    }


def _layers(mesh: Mesh, cells: dict[str, np.ndarray], heights: np.ndarray) -> dict | None:
    if "layer" not in mesh.cell_data:
        return None
    layer = np.asarray(mesh.cell_data["layer"]).astype(np.int64)
    in_layer = layer >= 0
    per_layer = []
    previous_height = None
    for index in np.unique(layer[in_layer]).tolist():
        members = layer == index
        aspect = cells["aspect_ratio"][members]
        height = float(np.median(heights[members]))
        growth = (height / previous_height
                  if previous_height is not None and previous_height > 0 else None)
        per_layer.append({
            "layer": int(index),
            "cells": int(np.count_nonzero(members)),
            "aspect_ratio_median": _number(np.median(aspect)),
            "aspect_ratio_min": _number(aspect.min()),
            "aspect_ratio_max": _number(aspect.max()),
            "height_median": _number(height),
            "growth_ratio": None if growth is None else _number(growth),
            "max_angle": _number(cells["max_angle"][members].max()),
        })
        previous_height = height
    coverage = layer_coverage(mesh, in_layer)
    return {
        "cells": int(np.count_nonzero(in_layer)),
        "max_angle": _extreme(cells["max_angle"][in_layer], np.max),
        "per_layer": per_layer,
        "curves_without_layer": _curves_without_layer(coverage),
        "curves_with_sparse_layers": curves_with_sparse_layers(coverage),
        "coverage": coverage,
    }


def layer_coverage(mesh: Mesh, in_layer: np.ndarray | None = None
                   ) -> dict[str, dict[str, Any]]:
    """Per wall and wake curve, how many of its faces are a side of a layer cell
    (``in_layer``: the layer cells, by default ``mesh.cell_data["layer"] >= 0``).

    The first cell height is the longest wall face over the maximum aspect ratio, and rows stop
    where a cell would be taller than wide: along faces several times finer than the longest
    (a finely discretised flap beside a coarse main element, a 20x spacing jump) no layer
    grows, as the paper's own three-element mesh shows. This says where, instead of leaving
    a mostly isotropic wall to pass for a layered one.
    """
    if in_layer is None:
        in_layer = np.asarray(mesh.cell_data["layer"]) >= 0
    n = np.int64(max(mesh.n_points, 1))
    layer_cells = mesh.triangles[in_layer].astype(np.int64)
    sides = np.concatenate([layer_cells[:, [0, 1]], layer_cells[:, [1, 2]],
                            layer_cells[:, [2, 0]]])
    side_keys = np.unique(sides.min(axis=1) * n + sides.max(axis=1))
    coverage = {}
    for name, kind in mesh.curve_kinds.items():
        edges = mesh.boundary_edges[name].astype(np.int64)
        if kind not in ("wall", "wake") or not len(edges):
            continue
        keys = edges.min(axis=1) * n + edges.max(axis=1)
        covered = int(np.count_nonzero(np.isin(keys, side_keys)))
        coverage[name] = {"faces": int(len(edges)), "faces_with_layer": covered,
                          "share": covered / len(edges)}
    return coverage


#: A wall or wake with layer cells on less than this share of its faces has sparse layers: the
#: report names it (``curves_with_sparse_layers``, ``frod mesh`` and the web report say so).
SPARSE_LAYER_SHARE = 0.5


def curves_with_sparse_layers(coverage: dict[str, dict[str, Any]], *,
                              including_bare: bool = False) -> list[str]:
    """Wall and wake curves whose share of faces with a layer cell is below
    :data:`SPARSE_LAYER_SHARE` (from :func:`layer_coverage`), in coverage order; those with none
    at all (already in ``curves_without_layer``) only with ``including_bare``."""
    return [name for name, cover in coverage.items()
            if cover["share"] < SPARSE_LAYER_SHARE
            and (including_bare or cover["faces_with_layer"] > 0)]


def _curves_without_layer(coverage: dict[str, dict[str, Any]]) -> list[str]:
    """Wall and wake curves none of whose faces carries a layer cell (from
    :func:`layer_coverage`): bodies too coarse for layers (strings split at every convex corner
    of a square of four faces, and a run of one or two faces between corners grows no quad),
    which would otherwise pass for a layered mesh."""
    return sorted(name for name, cover in coverage.items() if cover["faces_with_layer"] == 0)


def _seen_angle(apex: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (degrees) under which points ``apex`` see the segments ``a``-``b`` (broadcast)."""
    u, w = a - apex, b - apex
    return np.degrees(np.arctan2(np.abs(u[..., 0] * w[..., 1] - u[..., 1] * w[..., 0]),
                                 (u * w).sum(axis=-1)))


def _coarse_faces(mesh: Mesh, max_angle: np.ndarray) -> dict:
    """Boundary faces under which the mesh is flat: faces several times longer than a face
    they meet, or among the longest, seen from the flattest corner of a cell above
    :data:`COARSE_FACE_ANGLE` under more than that angle. The cell on such a face, or the
    fan of cells its end nodes must span along it (no node may lie on the face), cannot be
    better while the face is whole."""
    none = {"angle": COARSE_FACE_ANGLE, "count": 0, "faces": []}
    flat = np.flatnonzero(max_angle > COARSE_FACE_ANGLE)
    if not len(flat) or not mesh.boundary_edges:
        return none
    names = list(mesh.boundary_edges)
    curve_faces = [mesh.boundary_edges[name] for name in names]
    faces = np.concatenate(curve_faces)
    length = np.hypot(*(mesh.points[faces[:, 1]] - mesh.points[faces[:, 0]]).T)
    owner = np.concatenate([np.full(len(e), i) for i, e in enumerate(curve_faces)])
    index = np.concatenate([np.arange(len(e)) for e in curve_faces])
    # The shortest boundary face at each node: a long face is one far longer than a face it
    # meets, on its own curve or on the next curve of a chain.
    shortest = np.full(mesh.n_points, np.inf)
    np.minimum.at(shortest, faces[:, 0], length)
    np.minimum.at(shortest, faces[:, 1], length)
    beside = np.minimum(shortest[faces[:, 0]], shortest[faces[:, 1]])
    long = np.flatnonzero(length > COARSE_FACE_RATIO * beside)
    if len(long) > MAX_EXAMINED_FACES:  # a curve whose spacing alternates: the worst jumps
        long = long[np.argsort(-(length[long] / beside[long]), kind="stable")]
        long = long[:MAX_EXAMINED_FACES]
    # and the longest faces, whatever their neighbours (a far field of four faces)
    long = np.union1d(long, np.argsort(-length, kind="stable")[:MAX_EXAMINED_FACES])
    flat = flat[np.argsort(-max_angle[flat], kind="stable")][:MAX_EXAMINED_CELLS]
    corners = mesh.points[mesh.triangles[flat]]
    at_corner = np.column_stack([_seen_angle(corners[:, k], corners[:, (k + 1) % 3],
                                             corners[:, (k + 2) % 3]) for k in range(3)])
    apex = corners[np.arange(len(flat)), at_corner.argmax(axis=1)]
    a = mesh.points[faces[long, 0]]
    b = mesh.points[faces[long, 1]]
    worst = np.zeros(len(long))
    for start in range(0, len(apex), 256):
        seen = _seen_angle(apex[start:start + 256, None, :], a[None], b[None])
        cell_angle = np.where(seen > COARSE_FACE_ANGLE,
                              max_angle[flat[start:start + 256], None], 0.0)
        worst = np.maximum(worst, cell_angle.max(axis=0))
    found = [{"curve": names[owner[f]], "segment": int(index[f]), "length": float(length[f]),
              "shortest_face_beside": float(beside[f]), "cell_max_angle": float(worst[j])}
             for j, f in enumerate(long) if worst[j] > 0]
    found.sort(key=lambda f: -f["cell_max_angle"])
    return {"angle": COARSE_FACE_ANGLE, "count": len(found), "faces": found[:MAX_LISTED_FACES]}


def quality(mesh: Mesh, tolerance: float = 0.6) -> dict:
    """Quality report of a mesh, with the paper's certificate.

    Parameters
    ----------
    mesh : Mesh
        The mesh to measure.
    tolerance : float
        The spacing tolerance ``a`` the mesh was built with; it sets the bounds of the
        certificate (see :func:`frod_bounds`).

    Returns
    -------
    dict
        Strict JSON-serialisable (NaN and infinities become ``None``); angles in degrees,
        shares are fractions in [0, 1]:

        ``counts``
            ``nodes``, ``triangles``, ``boundary_edges``, ``interior_edges`` (edges with
            two triangles), ``inverted_triangles`` (area <= 0).
        ``angles``
            ``min`` and ``max`` over the mesh, ``max_angle_p99`` (99th percentile of the
            cells' maximum angles), ``share_max_angle_over_90`` and ``..._over_120``.
        ``aspect_ratio``
            ``min``, ``median`` and ``max`` of the cells' aspect ratios.
        ``area_ratio``
            ``max``, ``median`` and ``share_over_2`` of the neighbour area ratios.
        ``histograms``
            ``max_angle`` (0-180, 5 degree bins), ``min_angle`` (0-60, 2.5 degree bins)
            and ``area_ratio`` (1-5, bins of 0.25, plus ``overflow`` for ratios >= 5),
            each ``{"bin_edges": [...], "counts": [...]}`` (the paper's figures 13-15).
        ``certificate``
            The bounds (``gamma``, ``beta``, ``A``, ``B``) beside the values measured over
            the cells where the proofs apply: triangles touching no boundary node, not
            ``protected`` and not in a stretched layer (``excluded`` counts each rule
            alone; they overlap). ``violations`` counts cells with a maximum angle above
            ``gamma + angle_slack`` or a minimum angle below ``beta - angle_slack``, and
            neighbour pairs (both certified) with an area ratio above ``A`` or ``B``;
            ``gamma_violations`` / ``beta_violations`` list the centroids ``[x, y]`` of at
            most 50 such cells, worst first; ``gamma_holds`` is true when none exceeds
            ``gamma``.
        ``layers``
            ``None`` unless ``mesh.cell_data`` has ``layer``. Otherwise ``cells`` (all
            layer cells), ``max_angle`` over them, and ``per_layer``: for each layer index
            present, in increasing order, ``cells``, ``aspect_ratio_median/_min/_max``,
            ``height_median`` (height = twice the area over the longest edge),
            ``growth_ratio`` (this layer's median height over the previous present
            layer's; ``None`` for the first) and ``max_angle``; ``curves_without_layer``
            names the wall and wake curves with no layer cell on any face (too coarse for
            layers: the method reverts to isotropy at every convex corner); ``coverage``
            gives, per wall and wake curve, ``faces``, ``faces_with_layer`` (faces that are
            a side of a layer cell) and their ``share``: faces much finer than the longest
            wall face grow no layer (the first cell would be taller than wide).
        ``coarse_faces``
            Boundary faces too coarse for the mesh around them, which only more points on
            the face can mend (the mesher adds none on a boundary): faces over
            :data:`COARSE_FACE_RATIO` times longer than the shortest face they meet, or
            among the :data:`MAX_EXAMINED_FACES` longest, seen
            from the flattest corner of a cell above ``angle`` (:data:`COARSE_FACE_ANGLE`)
            under more than that angle. ``count``, and ``faces``, at most
            :data:`MAX_LISTED_FACES`, flattest first: ``curve``, ``segment`` (face k joins
            the curve's points k and k + 1), ``length``, ``shortest_face_beside`` and
            ``cell_max_angle`` (the flattest such cell's largest angle).
    """
    _check_mesh(mesh)
    bounds = frod_bounds(tolerance)  # validates the tolerance before any work
    cells, heights, areas = _cell_measures_and_areas(mesh)
    first, second = _neighbour_pairs(mesh)
    ratios = _area_ratios(areas, first, second)
    max_angle, min_angle, aspect = cells["max_angle"], cells["min_angle"], cells["aspect_ratio"]

    return {
        "counts": {
            "nodes": mesh.n_points,
            "triangles": mesh.n_triangles,
            "boundary_edges": int(sum(len(e) for e in mesh.boundary_edges.values())),
            "interior_edges": int(len(ratios)),
            "inverted_triangles": int(np.count_nonzero(areas <= 0)),
        },
        "angles": {
            "min": _extreme(min_angle, np.min),
            "max": _extreme(max_angle, np.max),
            "max_angle_p99": _extreme(max_angle, lambda v: np.percentile(v, 99)),
            "share_max_angle_over_90": _share(max_angle > 90.0),
            "share_max_angle_over_120": _share(max_angle > 120.0),
        },
        "aspect_ratio": {
            "min": _extreme(aspect, np.min),
            "median": _extreme(aspect, np.median),
            "max": _extreme(aspect, np.max),
        },
        "area_ratio": {
            "max": _extreme(ratios, np.max),
            "median": _extreme(ratios, np.median),
            "share_over_2": _share(ratios > 2.0),
        },
        "histograms": {
            "max_angle": _histogram(max_angle, MAX_ANGLE_BINS),
            "min_angle": _histogram(min_angle, MIN_ANGLE_BINS),
            "area_ratio": _histogram(ratios, AREA_RATIO_BINS, overflow=True),
        },
        "certificate": _certificate(mesh, tolerance, bounds, cells, first, second, ratios),
        "layers": _layers(mesh, cells, heights),
        "coarse_faces": _coarse_faces(mesh, max_angle),
    }
