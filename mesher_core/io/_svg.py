"""SVG preview pictures of a mesh, for pipelines, documents and the service's ``preview.svg``.

Layout of a picture ``width`` pixels wide::

    +---------------------------------------------+
    | nested <svg id="mesh">: the mesh, its        |
    | viewBox in world units (y up is drawn up)    |
    +---------------------------------------------+
    | legend: colour bins of the measure (share of |
    | cells in each), then the curves by name      |
    +---------------------------------------------+

The nested ``<svg id="mesh">`` has ``viewBox="x0 -y1 w h"``: the world rectangle
``[x0, x0 + w] x [y1 - h, y1]`` it shows, with y negated so that SVG's downward y axis
draws the world's upward one. A reader can therefore tell from the picture alone which part
of the plane it frames. Inside, coordinates are integers on a grid of a quarter pixel,
mapped to world units by one ``matrix`` transform: that keeps the file small (about 25
bytes per drawn triangle) without losing anything visible.

The picture stays bounded for big meshes: triangles outside the frame are dropped, and
triangles smaller than about a pixel and a half on screen are merged into the pixel their
centroid falls in, which is painted with the worst value among them (so one bad cell in a
crowd of good ones still shows). Everything else is drawn as a triangle, outlined when it
is big enough for its edges to be seen.

Colours are binned (nine bins per measure, good to bad); the page served by the service
(``service/static/measures.js``) uses the same bins and colours.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass
from numbers import Real
from pathlib import Path
from typing import BinaryIO, Sequence, Union
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from .._mesh import Mesh
from .._quality import _area_ratios, _neighbour_pairs, cell_quality
from ._common import check_writable
from ._formats import _write_atomically
from ._text import write_rows, write_text

__all__ = ["COLOR_MEASURES", "write_preview_svg"]

PathLike = Union[str, "os.PathLike[str]"]

#: Cell measures a preview can be coloured by.
COLOR_MEASURES = ("max_angle", "min_angle", "area_ratio", "aspect_ratio")

#: Grid units per pixel of the integer coordinates written inside the mesh panel.
_SUBPIXELS = 4
#: Triangles smaller than this (pixels, largest side of their bounding box) become pixels.
_PIXEL_CELL_SIZE = 1.5
#: Triangles at least this big (pixels) are outlined; smaller outlines would be a smear.
_OUTLINED_CELL_SIZE = 6.0
#: ... and at least this high (pixels) onto their longest side.
_OUTLINED_HEIGHT = 2.5
#: Share of the frame's larger side added on every side of a zoomed curve's bounding box.
_ZOOM_MARGIN = 0.15
_FULL_MARGIN = 0.02
#: Height of the mesh panel relative to its width is kept within these bounds.
_ASPECT_LIMITS = (0.3, 1.2)
_MIN_WIDTH, _MAX_WIDTH = 200, 8000

#: Bin colours from good to bad (hand-picked: pale blue for good cells, so outlines and curves
#: stay visible over them, through green and yellow to dark red for the worst).
_RAMP = ("#dcebf6", "#b4d5ec", "#86bddf", "#9fd39a", "#e2f09a", "#fddc84", "#fba85c",
         "#ee6040", "#b7202d")
#: Colours of the boundary curves, in curve order (repeating).
_CURVE_COLOURS = ("#c2185b", "#1565c0", "#2e7d32", "#ef6c00", "#6a1b9a", "#00838f", "#5d4037",
                  "#37474f")


@dataclass(frozen=True)
class _Scale:
    """How a measure is binned: ``edges`` ascending, bin ``i`` is ``[edges[i], edges[i+1])``
    (values beyond either end fall in the end bins)."""

    title: str
    edges: tuple[float, ...]
    higher_is_worse: bool

    def bins(self, values: np.ndarray) -> np.ndarray:
        inner = np.asarray(self.edges[1:-1], dtype=np.float64)
        # NaN (a degenerate cell) counts as the worst value.
        worst = np.inf if self.higher_is_worse else -np.inf
        return np.searchsorted(inner, np.where(np.isnan(values), worst, values), side="right")

    def colour(self, index: int) -> str:
        return _RAMP[index] if self.higher_is_worse else _RAMP[len(_RAMP) - 1 - index]


_SCALES = {
    "max_angle": _Scale("Maximum angle (degrees)",
                        (60, 70, 80, 90, 100, 110, 120, 135, 150, 180), True),
    "min_angle": _Scale("Minimum angle (degrees)",
                        (0, 10, 20, 25, 30, 35, 40, 45, 50, 60), False),
    "area_ratio": _Scale("Largest area ratio to a neighbour",
                         (1, 1.2, 1.4, 1.6, 2, 2.5, 3, 4, 6, math.inf), True),
    "aspect_ratio": _Scale("Aspect ratio (longest edge / height)",
                           (1, 1.5, 2, 3, 5, 10, 30, 100, 300, math.inf), True),
}


def _cell_values(mesh: Mesh, color_by: str) -> np.ndarray:
    """The measure ``color_by`` of every triangle."""
    if color_by != "area_ratio":
        return cell_quality(mesh)[color_by]
    # Per cell: the largest ratio over the edges it shares; 1 for a cell with no neighbour.
    first, second = _neighbour_pairs(mesh)
    ratios = _area_ratios(mesh.areas(), first, second)
    largest = np.ones(mesh.n_triangles)
    np.maximum.at(largest, first, ratios)
    np.maximum.at(largest, second, ratios)
    return largest


@dataclass(frozen=True)
class _Frame:
    """The world rectangle shown and its size in pixels."""

    x0: float
    y1: float
    world_width: float
    world_height: float
    width: int
    height: int

    @property
    def grid_step(self) -> float:
        """World length of one unit of the integer grid."""
        return self.world_width / (self.width * _SUBPIXELS)


def _bounding_box(points: np.ndarray) -> tuple[float, float, float, float]:
    low, high = points.min(axis=0), points.max(axis=0)
    return float(low[0]), float(low[1]), float(high[0]), float(high[1])


def _zoom_box(mesh: Mesh, zoom: str | Sequence[float] | None) -> tuple[tuple[float, ...], float]:
    """The world box to frame and the margin to add around it (share of its larger side)."""
    if zoom is None:
        return _bounding_box(mesh.points), _FULL_MARGIN
    if isinstance(zoom, str):
        if zoom not in mesh.boundary_edges:
            known = ", ".join(repr(name) for name in mesh.boundary_edges) or "none"
            raise ValueError(f"zoom: the mesh has no curve {zoom!r} (curves: {known})")
        edges = mesh.boundary_edges[zoom]
        if len(edges) == 0:
            raise ValueError(f"zoom: curve {zoom!r} has no edges")
        return _bounding_box(mesh.points[edges.ravel()]), _ZOOM_MARGIN
    box = tuple(zoom)
    if (len(box) != 4 or any(isinstance(v, bool) or not isinstance(v, Real) for v in box)
            or not all(math.isfinite(v) for v in box) or box[0] >= box[2] or box[1] >= box[3]):
        raise ValueError("zoom must be a curve name or a box (x0, y0, x1, y1) of finite "
                         f"numbers with x0 < x1 and y0 < y1, got {zoom!r}")
    return tuple(float(v) for v in box), 0.0


def _frame(box: tuple[float, ...], margin: float, width: int) -> _Frame:
    x0, y0, x1, y1 = box
    span = max(x1 - x0, y1 - y0) or 1.0
    x0, x1, y0, y1 = x0 - margin * span, x1 + margin * span, y0 - margin * span, y1 + margin * span
    world_width, world_height = (x1 - x0) or span, (y1 - y0) or span
    low, high = _ASPECT_LIMITS
    height = int(round(width * min(max(world_height / world_width, low), high)))
    # Widen the box in x or in y (about its centre) to the panel's proportions.
    if world_height / world_width > height / width:
        grown = world_height * width / height
        x0 -= (grown - world_width) / 2
        world_width = grown
    else:
        grown = world_width * height / width
        y1 += (grown - world_height) / 2
        world_height = grown
    return _Frame(x0, y1, world_width, world_height, width, height)


def _grid(frame: _Frame, points: np.ndarray) -> np.ndarray:
    """Points on the frame's grid (float; x right, y down from the frame's top left)."""
    step = frame.grid_step
    return np.column_stack([(points[:, 0] - frame.x0) / step, (frame.y1 - points[:, 1]) / step])


def _heights(corners: np.ndarray) -> np.ndarray:
    """Height of each triangle onto its longest side, in pixels (corners on the grid)."""
    first, second = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    twice_area = np.abs(first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0])
    third = corners[:, 2] - corners[:, 1]
    longest = np.sqrt(np.maximum(np.maximum((first ** 2).sum(axis=1), (second ** 2).sum(axis=1)),
                                 (third ** 2).sum(axis=1)))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(longest > 0, twice_area / longest, 0.0) / _SUBPIXELS


def _worst_per_pixel(keys: np.ndarray, bins: np.ndarray,
                     higher_is_worse: bool) -> tuple[np.ndarray, np.ndarray]:
    """Distinct pixel keys and the worst bin among the cells of each."""
    if len(keys) == 0:
        return keys, bins
    order = np.lexsort((bins if higher_is_worse else -bins, keys))
    keys, bins = keys[order], bins[order]
    last_of_pixel = np.flatnonzero(np.append(keys[1:] != keys[:-1], True))
    return keys[last_of_pixel], bins[last_of_pixel]


def _write_triangle_paths(stream: BinaryIO, corners: np.ndarray, bins: np.ndarray,
                          scale: _Scale, attributes: str) -> None:
    """One ``<path>`` per colour bin of the given triangles (integer grid corners)."""
    relative = np.concatenate([corners[:, 0], corners[:, 1] - corners[:, 0],
                               corners[:, 2] - corners[:, 1]], axis=1)
    for index in np.unique(bins).tolist():
        colour = scale.colour(index)
        write_text(stream, f'<path fill="{colour}" {attributes.format(colour=colour)} d="')
        write_rows(stream, "M%d %dl%d %dl%d %dz", [relative[bins == index]])
        write_text(stream, '"/>\n')


def _write_cells(stream: BinaryIO, mesh: Mesh, frame: _Frame, scale: _Scale,
                 values: np.ndarray) -> np.ndarray:
    """Draw the triangles; returns how many cells of the whole mesh fall in each bin."""
    bins = scale.bins(values) if mesh.n_triangles else np.zeros(0, dtype=np.int64)
    counts = np.bincount(bins, minlength=len(scale.edges) - 1)
    if not mesh.n_triangles:
        return counts
    grid = _grid(frame, mesh.points)[mesh.triangles]  # (M, 3, 2)
    low, high = grid.min(axis=1), grid.max(axis=1)
    panel = np.array([frame.width, frame.height], dtype=np.float64) * _SUBPIXELS
    visible = (high >= 0).all(axis=1) & (low <= panel).all(axis=1)
    size = (high - low).max(axis=1) / _SUBPIXELS
    pixel_cells = visible & (size < _PIXEL_CELL_SIZE)
    # Thin cells (stretched layers) are not outlined however long they are: their outlines
    # would merge into a black band.
    outlined = visible & (size >= _OUTLINED_CELL_SIZE) & (_heights(grid) >= _OUTLINED_HEIGHT)
    plain = visible & ~pixel_cells & ~outlined

    # A thin stroke of the fill colour closes the hairline seams anti-aliasing leaves
    # between neighbouring fills.
    seamless = 'stroke="{colour}" stroke-width="0.5" vector-effect="non-scaling-stroke"'
    outline = ('stroke="#202020" stroke-opacity="0.45" stroke-width="0.5" '
               'stroke-linejoin="round" vector-effect="non-scaling-stroke"')
    # A tiny cell paints the pixels of its centroid and of its corners: centroids alone
    # leave holes where cells are about a pixel big, and a shared corner pixel shows the
    # worst of the cells around it.
    tiny = grid[pixel_cells]
    samples = np.concatenate([tiny.mean(axis=1, keepdims=True), tiny], axis=1) / _SUBPIXELS
    pixel = np.floor(samples).astype(np.int64).reshape(-1, 2)
    sample_bins = np.repeat(bins[pixel_cells], 4)
    inside = ((pixel >= 0) & (pixel < [frame.width, frame.height])).all(axis=1)
    keys, worst = _worst_per_pixel(pixel[inside, 1] * frame.width + pixel[inside, 0],
                                   sample_bins[inside], scale.higher_is_worse)
    if len(keys):
        # Squares a little over a pixel, so neighbours overlap instead of leaving seams.
        origin = np.column_stack([keys % frame.width, keys // frame.width]) * _SUBPIXELS
        for index in np.unique(worst).tolist():
            write_text(stream, f'<path fill="{scale.colour(index)}" d="')
            write_rows(stream, "M%d %dh5v5h-5z", [origin[worst == index]])
            write_text(stream, '"/>\n')
    rounded = np.rint(grid).astype(np.int64)
    _write_triangle_paths(stream, rounded[plain].reshape(-1, 3, 2), bins[plain], scale,
                          seamless)
    _write_triangle_paths(stream, rounded[outlined].reshape(-1, 3, 2), bins[outlined], scale,
                          outline)
    return counts


def _curve_path(grid: np.ndarray, edges: np.ndarray) -> str:
    """Path data of a curve's edges, joined into polylines where they chain."""
    if len(edges) == 0:
        return ""
    starts = np.flatnonzero(np.append(True, edges[1:, 0] != edges[:-1, 1]))
    ends = np.append(starts[1:], len(edges))
    parts = []
    for start, end in zip(starts.tolist(), ends.tolist()):
        nodes = np.append(edges[start:end, 0], edges[end - 1, 1])
        xy = np.rint(grid[nodes]).astype(np.int64).tolist()
        parts.append("M" + "L".join(f"{x} {y}" for x, y in xy))
    return "".join(parts)


def _label_colour(background: str) -> str:
    """White on dark bins, near-black on light ones (by the background's luma)."""
    red, green, blue = (int(background[i:i + 2], 16) for i in (1, 3, 5))
    return "#fff" if 0.299 * red + 0.587 * green + 0.114 * blue < 140 else "#222"


def _format_edge(value: float) -> str:
    return "inf" if math.isinf(value) else f"{value:g}"


def _write_legend(stream: BinaryIO, mesh: Mesh, frame: _Frame, scale: _Scale,
                  counts: np.ndarray, colour_of: dict[str, str], top: int) -> None:
    total = max(int(counts.sum()), 1)
    bins = len(scale.edges) - 1
    box_width = min(64, (frame.width - 40) // bins)
    write_text(stream, f'<g id="legend" transform="translate(16 {top})">\n')
    summary = (f"{mesh.n_triangles} triangles, {mesh.n_points} nodes"
               + (f", engine {mesh.info['engine']}" if "engine" in mesh.info else ""))
    write_text(stream, f'<text x="0" y="14" font-weight="bold">{escape(scale.title)}</text>'
                       f'<text x="{bins * box_width}" y="14" text-anchor="end" fill="#555">'
                       f'{escape(summary)}</text>\n')
    for index in range(bins):
        x = index * box_width
        share = 100.0 * counts[index] / total
        share_text = "0" if counts[index] == 0 else "<1%" if share < 1 else f"{share:.0f}%"
        write_text(stream, f'<rect class="bin" x="{x}" y="22" width="{box_width}" height="16" '
                           f'fill="{scale.colour(index)}" stroke="#fff"/>'
                           f'<text x="{x + box_width / 2:g}" y="34" text-anchor="middle" '
                           f'font-size="10" fill="{_label_colour(scale.colour(index))}">'
                           f'{escape(share_text)}</text>'
                           f'<text x="{x}" y="52" font-size="10" text-anchor="middle">'
                           f'{_format_edge(scale.edges[index])}</text>\n')
    write_text(stream, f'<text x="{bins * box_width}" y="52" font-size="10" '
                       f'text-anchor="middle">{_format_edge(scale.edges[-1])}</text>\n')
    x, y = 0, 74
    for name, colour in colour_of.items():
        label = f"{name} ({mesh.curve_kinds[name]})"
        advance = 34 + 7 * len(label)
        if x and x + advance > frame.width - 32:
            x, y = 0, y + 20
        write_text(stream, f'<g class="curve" data-curve={quoteattr(name)}>'
                           f'<line x1="{x}" y1="{y - 4}" x2="{x + 24}" y2="{y - 4}" '
                           f'stroke="{colour}" stroke-width="3"/>'
                           f'<text x="{x + 30}" y="{y}">{escape(label)}</text></g>\n')
        x += advance
    write_text(stream, "</g>\n")


def _legend_height(mesh: Mesh, width: int) -> int:
    # Mirrors the wrapping of the curve names in _write_legend.
    x, lines = 0, 1
    for name in mesh.boundary_edges:
        advance = 34 + 7 * len(f"{name} ({mesh.curve_kinds[name]})")
        if x and x + advance > width - 32:
            x, lines = 0, lines + 1
        x += advance
    return 70 + 20 * lines


def _write_svg(mesh: Mesh, stream: BinaryIO, color_by: str,
               zoom: str | Sequence[float] | None, width: int) -> None:
    scale = _SCALES[color_by]
    box, margin = _zoom_box(mesh, zoom)
    frame = _frame(box, margin, width)
    legend_height = _legend_height(mesh, width)
    height = frame.height + legend_height
    step = frame.grid_step
    zoom_text = "" if zoom is None else zoom if isinstance(zoom, str) else ",".join(
        f"{float(v)!r}" for v in zoom)
    write_text(stream, '<?xml version="1.0" encoding="UTF-8"?>\n'
                       f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" '
                       f'height="{height}" viewBox="0 0 {width} {height}" '
                       f'font-family="DejaVu Sans, Arial, sans-serif" font-size="12" '
                       f'data-color-by="{color_by}" data-zoom={quoteattr(zoom_text)}>\n'
                       f'<title>Mesh coloured by {escape(scale.title.lower())}</title>\n'
                       f'<rect width="{width}" height="{height}" fill="#fff"/>\n')
    write_text(stream, f'<svg id="mesh" x="0" y="0" width="{frame.width}" '
                       f'height="{frame.height}" viewBox="{frame.x0!r} {-frame.y1!r} '
                       f'{frame.world_width!r} {frame.world_height!r}" '
                       'preserveAspectRatio="xMidYMid meet">\n'
                       f'<g transform="matrix({step!r} 0 0 {step!r} {frame.x0!r} '
                       f'{-frame.y1!r})">\n')
    counts = _write_cells(stream, mesh, frame, scale, _cell_values(mesh, color_by))
    grid = _grid(frame, mesh.points)
    colour_of = {name: _CURVE_COLOURS[i % len(_CURVE_COLOURS)]
                 for i, name in enumerate(mesh.boundary_edges)}
    for name, edges in mesh.boundary_edges.items():
        path = _curve_path(grid, edges)
        if not path:
            continue
        # A white halo under each curve keeps it legible over any cell colour.
        write_text(stream, f'<g class="curve" data-curve={quoteattr(name)} fill="none" '
                           'stroke-linejoin="round" stroke-linecap="round">'
                           f'<path stroke="#fff" stroke-width="4" '
                           f'vector-effect="non-scaling-stroke" d="{path}"/>'
                           f'<path stroke="{colour_of[name]}" stroke-width="2" '
                           f'vector-effect="non-scaling-stroke" d="{path}"/></g>\n')
    write_text(stream, "</g>\n</svg>\n")
    write_text(stream, f'<line x1="0" y1="{frame.height + 0.5}" x2="{width}" '
                       f'y2="{frame.height + 0.5}" stroke="#ccc"/>\n')
    _write_legend(stream, mesh, frame, scale, counts, colour_of, frame.height + 8)
    write_text(stream, "</svg>\n")


def write_preview_svg(mesh: Mesh, target: PathLike | BinaryIO, color_by: str = "max_angle",
                      zoom: str | Sequence[float] | None = None, width: int = 1200) -> None:
    """Draw a mesh as an SVG picture: cells coloured by a quality measure, curves by name.

    Parameters
    ----------
    mesh : Mesh
        The mesh to draw.
    target : str, os.PathLike or binary file object
        A path is written atomically; a file object must be opened in binary mode.
    color_by : {"max_angle", "min_angle", "area_ratio", "aspect_ratio"}
        The measure the cells are coloured by (see :func:`mesher_core.cell_quality`);
        ``area_ratio`` is a cell's largest area ratio to a neighbour.
    zoom : str or (x0, y0, x1, y1), optional
        A curve name, to frame that curve's bounding box with a margin of 15 % of its larger
        side (``"aerofoil"``), or a world box to frame exactly (a trailing edge region:
        ``(0.9, -0.05, 1.1, 0.05)``). Without it the whole mesh is framed.
    width : int
        Width of the picture in pixels (200 to 8000). The height follows from the framed
        region's proportions (0.3 to 1.2 times the width) plus the legend.

    Raises
    ------
    ValueError
        Unknown ``color_by``, a ``zoom`` naming no curve of the mesh or an invalid box,
        ``width`` out of range, or a mesh that cannot be written (non-finite coordinates,
        bad indices).
    TypeError
        ``mesh`` is not a Mesh, or ``target`` is not a path or binary file object.

    Notes
    -----
    The module docstring of :mod:`mesher_core.io._svg` describes the picture's layout.
    """
    check_writable(mesh)
    if color_by not in _SCALES:
        raise ValueError(f"color_by must be one of {', '.join(COLOR_MEASURES)}, got {color_by!r}")
    if isinstance(width, bool) or not isinstance(width, int) or not (
            _MIN_WIDTH <= width <= _MAX_WIDTH):
        raise ValueError(f"width must be an integer from {_MIN_WIDTH} to {_MAX_WIDTH}, "
                         f"got {width!r}")
    _zoom_box(mesh, zoom)  # validate before a path target is touched

    def writer(_: Mesh, stream: BinaryIO) -> None:
        _write_svg(mesh, stream, color_by, zoom, width)

    if isinstance(target, (str, os.PathLike)):
        _write_atomically(mesh, Path(target), writer)
        return
    if isinstance(target, io.TextIOBase):
        raise TypeError("target is a text stream: open the file in binary mode ('wb')")
    if not callable(getattr(target, "write", None)):
        raise TypeError(f"target must be a path or a binary file object, "
                        f"got {type(target).__name__}")
    writer(mesh, target)
