"""The Frontal Delaunay Method: initial triangulation, background, frontal rows."""

from __future__ import annotations

import time
import warnings
from typing import Callable

import numpy as np

from ._baseline import boundary_edges
from ._exceptions import (LARGE_MESH_TRIANGLES, LargeMeshWarning, MeshingCancelled,
                          MeshLimitExceeded)
from ._geometry import Geometry
from ._initial import initial_triangulation
from ._mesh import Mesh
from .background import build_background
from .frontal import (CLOSE_ANGLE, FLAT_CORNER_CLEANUP_ANGLE, MAX_CLOSING_ROWS, FrontalRows,
                      relieve_obtuse_cells, remove_flat_corners, remove_spikes)
from .wedges import build_wedges

__all__ = ["frod_mesh", "FLIP_ANGLE", "MAX_ROWS", "MAX_RESTARTS", "SEAM_TIE_ANGLE",
           "SMOOTHING_SWEEPS"]

#: A guard, never reached on sane input: fronts advance one spacing per row.
MAX_ROWS = 100_000
#: Smoothing sweeps by default. Two take the cells over 90 degrees of naca0012-euler from
#: 1.9 % to 0.2 % and its largest angle from 117.8 to 101.8 (square-hole: 5.7 % to 0.3 %);
#: only corners of obtuse cells are visited: 20 ms on a mesh of 1.1 million triangles.
SMOOTHING_SWEEPS = 2
#: Restart rows for stalled fronts (``FrontalRows.prepare_restart``), each for all of them.
MAX_RESTARTS = 8
#: Degrees: at the end, an edge of a cell above the closing angle or at the layers' seam is
#: flipped where the two angles facing it sum to within this of 180 and the flip lowers the
#: larger of its two cells' largest angles. Four corners that near co-circular give either diagonal nearly the
#: same smallest angle (exactly the same when co-circular; a flip's gain is below the excess
#: of that sum over 180), so Delaunay is all but indifferent while the largest angles can be
#: 35 degrees apart. Where a layer steps down a row in a gap, the reopened outermost wedge
#: and the front node below it are such a quad (the node's altitude is about half the
#: wedge's width); a closing node put in and taken out again (flat on the wedge's face)
#: re-triangulated it to the diagonal that left 130 degrees at the step's corner.
SEAM_TIE_ANGLE = 5.0
#: Degrees: last of all, in a layered mesh, the edges around every cell above this angle are
#: flipped wherever that lowers the larger of the two cells' largest angles. Around the cells
#: above the closing angle only (120), this lowered 1 of the sweep's 132 layered runs; from
#: 110, 13; from 105, 16 (the worst cells of tight gaps and of cusped or clustered trailing
#: edges, by 1-21 degrees); from 90, 18, but visiting 3-5 times the corners (10-20 ms more
#: on 40,000 cells; from 105 the pass stays within the timing noise, a few milliseconds).
FLIP_ANGLE = 105.0
#: Degrees: before relief, in a layered mesh, the cells above this angle whose wide corner is
#: a free node and which have a layer column's top (a protected wedge's corner) lose a
#: free corner where the cells around it get better (their excess over the flat-corner angle,
#: 130) and no worse at their worst. The trailing edges' such cells are 158-165 degrees;
#: taking every such cell from 130 or 140 also took the 133-152 degree cells at blunt
#: bases' corners, which relief fixes better (a sweep run 7.4 degrees worse); from 155 the
#: sweep is unchanged.
WEDGE_FLAT_CORNER_ANGLE = 155.0


def smooth_isotropic_nodes(tri, first_free: int, sweeps: int) -> int:
    """Sweeps of smart Laplacian smoothing over the interior nodes with ids from
    ``first_free`` on: a node moves to its neighbours' centroid only where its cells get
    better (:meth:`Triangulation.smooth_nodes`). Boundary and constrained nodes never move, nor
    does any corner of a protected wedge: of the layers, only the top nodes of the reopened
    outermost row may (at a sharp trailing edge, where the wall's layer and the wake's meet,
    such a node left a 144-degree cell). Returns the number of moves."""
    return tri.smooth_nodes(first_free, sweeps)


def _layer_labels(tri, slots: np.ndarray, protected: np.ndarray, wedges,
                  outermost_corners: np.ndarray) -> np.ndarray:
    """The layer index of each final triangle (-1 outside the layers).

    A wedge slot still protected holds its wedge (protected triangles never change); a
    reopened one holds it while it has the same corners as before the reopening.
    ``slots`` is :meth:`Triangulation.triangle_ids`, in increasing order.
    """
    layer = np.full(len(slots), -1, dtype=np.int64)
    if len(wedges.slots) == 0:
        return layer
    # By slot: which wedge, if any (int32: slot ids of a mesh are far below 2**31, and the
    # array spans every slot ever made, twice the triangles)
    size = max(int(slots.max(initial=-1)), int(wedges.slots.max())) + 1
    record = np.full(size, -1, dtype=np.int32)
    record[wedges.slots] = np.arange(len(wedges.slots), dtype=np.int32)
    k = record[slots]
    wedge = (k >= 0) & (protected != 0)
    outermost = np.asarray(wedges.outermost, dtype=np.int64)
    if len(outermost):
        where = np.minimum(np.searchsorted(slots, outermost), max(len(slots) - 1, 0))
        live = (slots[where] == outermost) if len(slots) else np.zeros(len(outermost), bool)
        same = np.zeros(len(outermost), dtype=bool)
        same[live] = np.all(tri.slot_vertices(outermost[live]) == outermost_corners[live],
                            axis=1)
        wedge[where[same]] |= k[where[same]] >= 0
    layer[wedge] = wedges.layers[k[wedge]]
    return layer


def frod_mesh(geometry: Geometry, *, progress: Callable | None = None,
              should_cancel: Callable[[], bool] | None = None,
              max_triangles: int | None = None, spacing_exponent: float = 1.0,
              smoothing_sweeps: int = SMOOTHING_SWEEPS) -> Mesh:
    """Mesh ``geometry`` with FroD; see :func:`mesher_core.generate`.

    ``smoothing_sweeps`` (default :data:`SMOOTHING_SWEEPS`; 0: off) sweeps of smart
    Laplacian smoothing move isotropic interior nodes towards their neighbours' centroid where
    a cell of theirs is obtuse and the move makes their cells better (algorithm page, known
    pitfalls: the peak of ~90 degree cells that same-row merges and meeting fronts leave).
    """
    from ._engine import Progress  # the engine module defines the public progress record

    stage_seconds: dict[str, float] = {}
    lap_start = time.perf_counter()

    def lap(stage: str) -> None:
        """Charge the time since the last lap to ``stage`` (mesh.info["stage_seconds"])."""
        nonlocal lap_start
        now = time.perf_counter()
        stage_seconds[stage] = stage_seconds.get(stage, 0.0) + now - lap_start
        lap_start = now

    background = build_background(geometry, exponent=spacing_exponent)
    lap("background")
    # a lower bound (the mean spacing of each background triangle overstates h): when even
    # that is over budget, fail now instead of after the first rows
    estimate = background.estimated_triangles()
    if max_triangles is not None and estimate > max_triangles:
        raise MeshLimitExceeded(f"the mesh would need about {estimate:.3g} triangles, more "
                                f"than the limit of {max_triangles}")
    if max_triangles is None and estimate > LARGE_MESH_TRIANGLES:
        warnings.warn(f"the boundary spacing asks for at least {estimate:.3g} triangles; "
                      f"coarser boundary points make fewer, and a max_triangles budget stops "
                      f"such a mesh at once", LargeMeshWarning, stacklevel=3)
    # The mesh starts from its own copy of the initial triangulation: the background keeps
    # its repair and rim nodes, which are spacing samples, not mesh nodes.
    tri, graph = initial_triangulation(geometry)
    lap("initial triangulation")
    if progress is not None:
        progress(Progress("background", nodes=tri.n_vertices))
    wedges = None
    if geometry.layers is not None:
        wedges = build_wedges(tri, geometry, graph, background.spacing, max_triangles)
        lap("wedges")
        if progress is not None:
            progress(Progress("wedges", rows=wedges.rows, nodes=tri.n_vertices))
    n_before_rows = tri.n_vertices
    frontal = [curve.kind != "farfield" for curve in geometry.curves]
    if not any(frontal):
        # a domain bounded by far fields only: its far field has to start the fronts
        frontal = [True] * len(frontal)
    # the frontal rows may leave flatter cells on the wedges that are reopened later only
    rows = FrontalRows(tri, background.spacing, geometry.tolerance, frontal,
                       None if wedges is None else wedges.outermost)

    def row(closing: bool, rescan: bool = False) -> int:
        """One row, between a cancel check and the budget check and progress report."""
        if should_cancel is not None and should_cancel():
            raise MeshingCancelled(f"cancelled after {rows.rows} frontal rows")
        inserted = rows.row(closing, rescan)
        if max_triangles is not None and 2 * tri.n_vertices > max_triangles:
            raise MeshLimitExceeded(
                f"the mesh would exceed the limit of {max_triangles} triangles "
                f"(about {2 * tri.n_vertices} after {rows.rows} rows)")
        if progress is not None:
            progress(Progress("isotropic", rows=rows.rows, nodes=tri.n_vertices,
                              triangles=2 * tri.n_vertices))
        return inserted

    def close() -> None:
        """Closing rows: refine the cells the fronts left above the closing angle."""
        for k in range(MAX_CLOSING_ROWS):
            if row(True, rescan=k == 0) == 0:
                return

    def advance() -> None:
        while rows.rows < MAX_ROWS and row(False) > 0:
            pass

    advance()
    # Fronts that stalled in front of a region they never reached start again from its edge.
    restarts = 0
    while restarts < MAX_RESTARTS and rows.prepare_restart() > 0:
        restarts += 1
        if row(False) == 0:
            break
        advance()
    lap("frontal rows")
    close()
    lap("closing rows")
    if wedges is not None:
        # The fronts started from the layer's protected edge; now the seam may flip to Delaunay.
        outermost_corners = tri.slot_vertices(wedges.outermost)
        # ... but not by a flip that makes a cell above the closing angle out of two that were
        # not: where a layer steps down a row, such a flip put a front node opposite the
        # taller column's side, one row high (130 degrees at its corner), and neither closing
        # rows (the circumcentre lies flat against the layer's face) nor relief (its corners
        # are wedge nodes) could take it back.
        tri.reopen(wedges.outermost, CLOSE_ANGLE)
        # From now on the wedge faces towards the isotropic mesh are final: a closing node
        # that would see one under more than the closing angle makes a cell nothing refines.
        rows.layers_sealed()
        lap("seam reopened")
        # Cells squeezed against a layer's edge (layers of close bodies, steps where a layer
        # thins) have their circumcentre inside the layer: now it may take a closing node,
        # which gives up the reopened wedges around it.
        close()
        lap("closing rows")
    early_flat_corners = 0
    if wedges is not None:
        # A free front node crowded against a layer column's top (a trailing edge's, under a
        # coarse wake) makes a cell of 160 degrees whose circumcentre lies in the layer or
        # across the wake, so closing rows refuse it and relief's moves cannot open it.
        # Removing that node re-triangulates from its neighbours; only such cells: on a
        # blunt base the flat cells lean on a boundary face, and removing their corners
        # before relief left worse cells there.
        early_flat_corners = remove_flat_corners(tri, n_before_rows, keep_worst=True,
                                                 at_wedges_above=WEDGE_FLAT_CORNER_ANGLE)
    obtuse = rows.obtuse_triangles()
    # their corners keep their ids through the passes below (slots do not): the tie flips at
    # the end look around them, instead of scanning the mesh again
    obtuse_corners = np.unique(tri.slot_vertices(obtuse))
    relieved = relieve_obtuse_cells(tri, obtuse, n_before_rows, CLOSE_ANGLE)
    # Spikes come from the reopened seam (an isotropic mesh had none in a sweep of 59
    # geometries), and counting every node's cells costs 1 % of a large mesh's time.
    spikes = 0
    if wedges is not None:
        spikes = remove_spikes(tri, tri.triangles(), graph.points.shape[0])
    # Flat cells come from both kinds of mesh (between layers, at spacing jumps); finding
    # them is one pass of the kernel over the cells, a few milliseconds per million. Before
    # the smoothing: it never makes a node's worst cell worse, so it keeps what this fixed.
    flat_corners = early_flat_corners + remove_flat_corners(tri, graph.points.shape[0])
    # The worst first, then the milder ones, guarded so that none grows a worse cell (the
    # first pass may trade mild cells for a better worst one).
    flat_corners += remove_flat_corners(tri, graph.points.shape[0], FLAT_CORNER_CLEANUP_ANGLE,
                                        keep_worst=True)
    lap("relief")
    smoothed = smooth_isotropic_nodes(tri, graph.points.shape[0], smoothing_sweeps)
    # Last: every re-triangulation before (relief's trial moves, removals, smoothing) breaks
    # Delaunay ties its own way, around the cells the closing rows could not refine. Only
    # layered meshes have had such ties left over. The seam's nodes are looked around too:
    # where a layer steps up a row, the taller column's side, the lower one's top and a front
    # node that sees the step's diagonal under about 90 degrees are near co-circular, and
    # Delaunay, by a degree or two, kept the diagonal that left 111-112 degrees at the side's
    # top (clustered cusped trailing edges at AR 1000, whose columns step up one row each from
    # the corner); under the closing angle, no closing row or relief looks at such a cell.
    tie_flips = 0
    if wedges is not None:
        tie_flips = tri.flip_ties(np.union1d(obtuse_corners, outermost_corners.ravel()),
                                  SEAM_TIE_ANGLE)
        # Then, around the cells still above FLIP_ANGLE, any flip that lowers the larger of
        # its two cells' largest angles (a tie band of 180 degrees takes every convex quad):
        # the closing rows leave cells below the closing angle alone, and what they left
        # above it is neither Delaunay-refinable (the circumcentre lies in a layer or across
        # a wall) nor movable (wedge corners); a flip is the one repair that can only lower
        # the mesh's largest angle. Protected wedges, constraints and boundary nodes stay.
        tie_flips += tri.flip_ties(
            np.unique(tri.slot_vertices(rows.obtuse_triangles(FLIP_ANGLE))), 180.0)
    if smoothing_sweeps:
        lap("smoothing")
    # Read again even when nothing was removed: a refused removal put its node back into
    # other slots.
    slots = tri.triangle_ids()
    protected = (tri.flags(slots) & 2).astype(np.int8)
    if wedges is not None:
        layer = _layer_labels(tri, slots, protected, wedges, outermost_corners)
    # Without the vertex slots no triangle uses (removed wedge nodes); the boundary nodes,
    # which come first, keep their ids.
    points, triangles = tri.compacted(slots, graph.points.shape[0])
    if max_triangles is not None and len(triangles) > max_triangles:
        raise MeshLimitExceeded(f"the mesh has {len(triangles)} triangles, more than the "
                                f"limit of {max_triangles}")
    lap("output")
    return Mesh(
        points=points,
        triangles=triangles,
        boundary_edges=boundary_edges(geometry),
        curve_kinds={c.name: c.kind for c in geometry.curves},
        cell_data=({"protected": protected} if wedges is None else
                   {"protected": protected, "layer": layer}),
        info={"engine": "frod", "tolerance": geometry.tolerance, "rows": rows.rows,
              "nodes_inserted": rows.nodes, "discarded": rows.discarded, "merged": rows.merged,
              "splits": rows.splits, "insert_failures": rows.failed,
              "closing_rows": rows.closing_rows, "restarts": restarts,
              "smoothing_moves": smoothed, "tie_flips": tie_flips,
              "relief_moves": relieved, "spikes_removed": spikes,
              "flat_corners_removed": flat_corners,
              "repair_nodes": background.repair_nodes,
              "liaison_nodes": background.liaison_nodes,
              "face_nodes": background.face_nodes,
              "unrepaired_liaisons": background.unrepaired,
              "stage_seconds": stage_seconds,
              **({} if wedges is None else {
                  "layers": {"law": wedges.law.law, "K": wedges.law.n_layers,
                             "q": wedges.law.growth, "first_height": wedges.law.first_height,
                             "longest_wall_face": wedges.law.longest_face,
                             "rows": wedges.rows, "nodes": wedges.nodes,
                             "strings": wedges.strings}})},
    )
