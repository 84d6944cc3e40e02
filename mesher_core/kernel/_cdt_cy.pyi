"""Typing stub of the constrained Delaunay triangulation kernel (Python-visible API only).

Vertex ids are indices into :meth:`Triangulation.points`; triangle ids are slot numbers, valid
until the next insertion or removal. The C-level API for other Cython modules is ``_cdt_cy.pxd``.
"""

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

class Triangulation:
    """A constrained Delaunay triangulation of points in the plane."""

    def __init__(self) -> None: ...
    @property
    def n_vertices(self) -> int:
        """Vertex slots in use, including duplicates' and removed vertices' slots."""
    def insert_points(self, points: ArrayLike, spatial_sort: bool = True) -> NDArray[np.int64]:
        """Insert (N, 2) finite points; ``ids[i]`` is the vertex of point i (or of its first copy).

        Raises ``TriangulationError`` when the first batch is all collinear (no triangle exists)
        or a point cannot be inserted.
        """
    def insert_segments(self, segments: ArrayLike, curve_ids: ArrayLike) -> None:
        """Recover (S, 2) segments of vertex ids, each carrying its non-negative curve id.

        Raises ``TriangulationError`` with ``segment``, ``reason`` (``"crosses"``, ``"touches"``,
        ``"blocked"``, ``"stuck"``) and ``other`` (crossed curve id or touched vertex);
        ``ValueError`` for an id that is no vertex of the triangulation (out of range, removed,
        or the slot of a duplicate point).
        """
    def classify(self, loop_curves: Sequence[bool] | NDArray[np.bool_] | None = None) -> None:
        """Flag triangles outside the fluid by even-odd nesting of the curves marked True."""
    def insert_point(self, x: float, y: float) -> int:
        """The new vertex id, or -1 duplicate, -2 outside, -3 on a constrained edge, -4 in a
        protected triangle."""
    def remove_point(self, v: int) -> bool:
        """Remove an interior, unconstrained vertex with an unprotected fan; True if removed.
        A refused removal leaves a Delaunay triangulation with v still in it."""
    def insert_each(self, points: ArrayLike) -> NDArray[np.int64]:
        """Insert points one by one in order; new vertex ids or negative codes."""
    def move_point(self, v: int, x: float, y: float) -> bool:
        """Move an interior unconstrained vertex, keeping its id; False if refused."""
    def vertex_neighbours(self, v: int) -> NDArray[np.int64]:
        """Vertices joined to v, counter-clockwise (-1 for the vertex at infinity)."""
    def star_excess(self, v: int, vertices: ArrayLike,
                    limit: float) -> tuple[float, float, float]:
        """Largest angle and sum of squared excesses over limit of the cells around vertices,
        and the smallest angle around v; (inf, inf, 0.0) when either has no cells."""
    def smooth_nodes(self, first_free: int, sweeps: int, limit: float = 90.0,
                     min_angle_kept: float = 20.0, worst_kept: float = 100.0) -> int:
        """Smart Laplacian sweeps over the free nodes from first_free on; the moves made."""
    def remove_flat_corners(self, limit: float, first_free: int,
                            keep_worst: bool = False, at_wedges_above: float = 0.0) -> int:
        """Remove the removable corners (ids >= first_free) of cells above limit degrees,
        worst first, where the cells around their neighbours get better; how many. With
        at_wedges_above > 0, only cells above it with such a wide corner and a protected
        triangle's corner."""
    def quad_triangles(self, quads: ArrayLike) -> NDArray[np.int64]:
        """(Q, 2) slots of the triangles made only of each quad's 4 vertices (-1: missing)."""
    def slot_vertices(self, triangle_ids: ArrayLike) -> NDArray[np.int64]:
        """(n, 3) vertex ids of triangle slots."""
    def reopen(self, triangles: ArrayLike, max_angle: float = 180.0) -> None:
        """Unprotect triangle slots and flip them to locally Delaunay, leaving out flips that
        would make an angle above ``max_angle`` degrees where the pair had none."""
    def flip_ties(self, vertices: ArrayLike, tie_angle: float) -> int:
        """Flip edges of obtuse triangles around the vertices (and those the flips make) whose
        quads are within ``tie_angle`` degrees of co-circular where that lowers the largest
        angle; the flips."""
    def unprotect(self, triangles: ArrayLike) -> None:
        """Clear the protected flag of triangle slots."""
    def protect(self, triangles: ArrayLike) -> None:
        """Mark triangles (ids from :meth:`triangle_ids`): no later operation may change them."""
    def compacted(self, triangle_ids: ArrayLike, n_keep: int
                  ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Points and triangles of the slots without unused vertex ids (ids < n_keep kept)."""
    def points(self) -> NDArray[np.float64]:
        """(n_vertices, 2) copy of the vertex coordinates."""
    def triangle_ids(self, include_outside: bool = False) -> NDArray[np.int64]:
        """Slot ids of the live finite triangles, inside the fluid only unless asked."""
    def triangles(self, include_outside: bool = False) -> NDArray[np.int64]:
        """(M, 3) counter-clockwise vertex ids, in the order of :meth:`triangle_ids`."""
    def ray_reach(self, faces: ArrayLike, directions: ArrayLike,
                  max_lengths: ArrayLike) -> NDArray[np.float64]:
        """Per edge (a, b) and unit direction: how far from its midpoint, on that side, until a
        constrained edge or the hull (at most the maximum); NaN if (a, b) is no edge."""
    def constrained_edges(self) -> NDArray[np.int64]:
        """(E, 3) rows (a, b, curve id) with a < b, one per constrained edge."""
    def flags(self, triangle_ids: ArrayLike) -> NDArray[np.uint8]:
        """Flag bits per triangle id: 2 protected, 4 outside."""
    def check(self) -> bool:
        """True, or raise ``TriangulationError`` on structural corruption."""

def hilbert_order(points: ArrayLike, bits: int = 16) -> NDArray[np.int64]:
    """Permutation sorting (N, 2) points along a Hilbert curve over their bounding box."""
def hilbert_keys(points: ArrayLike, bits: int = 16) -> NDArray[np.uint64]:
    """Each point's index along a Hilbert curve of 2**bits cells a side over the bounding box."""
def brio_order(points: ArrayLike, bits: int = 16) -> NDArray[np.int64]:
    """Biased randomised insertion order: fixed-seed random rounds growing eightfold, each
    sorted along a Hilbert curve (what ``insert_points(spatial_sort=True)`` uses)."""
