# cython: language_level=3
"""Isotropic frontal rows of the Frontal Delaunay Method (paper section 3.3).

One row: find the frontal edges (an edge between a bad triangle and a good one, or a bad
triangle's wall/wake/boundary face), build one new node per edge, test its spacing against the
old nodes (Delaunay neighbours) and the row's other new nodes (a multi-level hash grid), then
insert the row's accepted nodes by Bowyer-Watson. Only triangles around the nodes inserted by
a row can hold the next row's frontal edges, so each row only looks there.
"""

from libc.stdlib cimport malloc, realloc, free
from libc.string cimport memset
from libc.math cimport sqrt, floor, frexp, ldexp, isfinite, INFINITY, cos, M_PI
import numpy as np
cimport numpy as cnp

from mesher_core.kernel._cdt_cy cimport (
    Triangulation, INF, T_DEAD, T_OUTSIDE, T_PROTECTED, INSERT_NO_MEMORY)
from mesher_core.background._spacing_cy cimport SpacingField

cnp.import_array()

# ---------------------------------------------------------------- the method's constants
#: A triangle is good when its shortest edge is at least this share of its longest.
GOOD_RATIO = 0.65
#: ... and its longest edge is at most this many local spacings (our addition: without it a
#: large but well-shaped triangle of the initial triangulation would count as finished).
GOOD_SIZE = 1.5
#: A frontal edge (not a boundary face) longer than this many spacings is split at its midpoint.
SPLIT_FACTOR = 2.0
#: A fluid triangle with an edge longer than this many spacings (none of them a boundary or
#: wedge face) is one the fronts never reached: where fronts met, the cells left are smaller.
#: Fronts stalled in front of such triangles restart (``FrontalRows.prepare_restart``).
UNMESHED_FACTOR = 4.0
#: New triangles are clipped to edge ratios within GOOD_RATIO * CLIP_MARGIN, safely good.
CLIP_MARGIN = 1.05
#: Spacing searches among old nodes give up (and discard the node) past this many triangles.
MAX_SEARCH = 4096
#: A new node must also stay this share of its spacing radius a h away from boundary faces:
#: a node that passes the node test but nearly touches a wall (thin trailing edges) would
#: make a sliver with that wall face.
BOUNDARY_CLEARANCE = 0.5
#: ... and no new node may see a boundary face under an angle above this (degrees): the cell it
#: would make on the face (which is never split) would be that flat, and closing rows, which
#: refine cells above CLOSE_ANGLE, cannot refine it (its circumcentre lies across the face).
#: 150 until boundary nodes kept their own spacing in the background: with the fronts forced
#: along coarse faces at a fraction of their length, a stricter angle refused too many nodes.
BOUNDARY_FLAT_ANGLE = 120.0
#: ... and the same for the face of a protected wedge towards the isotropic mesh: looser, as the
#: outermost wedge rows are reopened before the last closing rows, which can then refine
#: the cell (120 here made a cell between the flap's and the main element's layers 141 degrees).
#: Only those wedges: the face of a wedge kept for good (a column's side, a corner fan below
#: its last triangle) gets the boundary faces' limit, as no closing row refines across it.
#: Once they are reopened (``FrontalRows.layers_sealed``), the closing angle applies instead.
LAYER_FLAT_ANGLE = 150.0
#: ... except for a wedge's face longer than this many spacing radii a h of the node looking at
#: it: above a wake face far coarser than the trailing edge beside it, the layer's top edge is
#: such a face, and the flat cell on it has its circumcentre across the wake.
LONG_LAYER_FACE = 3.0

#: Closing rows put a node at the circumcentre of a cell above the closing angle only when
#: the circumradius is at least this share of the spacing radius a h (cells squeezed between
#: layers have circumradii of 0.4 a h; no finer refinement than that is wanted).
CLOSE_MIN_RADIUS = 0.25

#: Closing rows refine every cell whose largest angle exceeds the smaller of gamma(a) and this
#: (degrees): below a = 0.8 the bound is looser than what the rows make almost everywhere.
CLOSE_ANGLE = 120.0

#: Closing rows run until none inserts a node, at most this many at a time: circumcentres of
#: obtuse cells can make new obtuse cells, with no proof that this ends.
MAX_CLOSING_ROWS = 12

CONSTANTS = {"CLOSE_ANGLE": CLOSE_ANGLE, "CLOSE_MIN_RADIUS": CLOSE_MIN_RADIUS,
             "MAX_CLOSING_ROWS": MAX_CLOSING_ROWS,
             "GOOD_RATIO": GOOD_RATIO, "GOOD_SIZE": GOOD_SIZE, "SPLIT_FACTOR": SPLIT_FACTOR,
             "UNMESHED_FACTOR": UNMESHED_FACTOR,
             "CLIP_MARGIN": CLIP_MARGIN, "MAX_SEARCH": MAX_SEARCH,
             "BOUNDARY_CLEARANCE": BOUNDARY_CLEARANCE, "BOUNDARY_FLAT_ANGLE": BOUNDARY_FLAT_ANGLE,
             "LAYER_FLAT_ANGLE": LAYER_FLAT_ANGLE, "LONG_LAYER_FACE": LONG_LAYER_FACE}

cdef double C_GOOD_RATIO2 = GOOD_RATIO * GOOD_RATIO
cdef double C_GOOD_SIZE = GOOD_SIZE
cdef double C_SPLIT = SPLIT_FACTOR
cdef double C_UNMESHED = UNMESHED_FACTOR
cdef double C_CLIP = GOOD_RATIO * CLIP_MARGIN
cdef double TWO_OVER_SQRT3 = 1.1547005383792515
cdef int C_MAX_SEARCH = MAX_SEARCH
cdef double C_CLEARANCE2 = BOUNDARY_CLEARANCE * BOUNDARY_CLEARANCE
cdef double C_CLOSE_MIN = CLOSE_MIN_RADIUS
cdef double C_COS_FLAT = cos(BOUNDARY_FLAT_ANGLE * M_PI / 180.0)
cdef double C_COS_LAYER_FLAT = cos(LAYER_FLAT_ANGLE * M_PI / 180.0)
cdef double C_LONG_LAYER_FACE2 = LONG_LAYER_FACE * LONG_LAYER_FACE


cdef inline int nxt(int i) noexcept nogil:
    return 1 if i == 0 else (2 if i == 1 else 0)

cdef inline int prv(int i) noexcept nogil:
    return 2 if i == 0 else (0 if i == 1 else 1)


cdef inline double seg_dist2(double px, double py, double ax, double ay,
                             double bx, double by) noexcept nogil:
    cdef double dx = bx - ax, dy = by - ay, t, qx, qy
    cdef double l2 = dx * dx + dy * dy
    t = 0.0 if l2 == 0.0 else ((px - ax) * dx + (py - ay) * dy) / l2
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    qx = ax + t * dx - px
    qy = ay + t * dy - py
    return qx * qx + qy * qy


cdef inline double _dist2(const double* xy, int a, int b) noexcept nogil:
    cdef double dx = xy[2 * a] - xy[2 * b], dy = xy[2 * a + 1] - xy[2 * b + 1]
    return dx * dx + dy * dy


cdef inline int corner_of(const int* tv, int t, int v) noexcept nogil:
    """Which corner (0..2) of triangle t is vertex v (walks round v's fan use it)."""
    return 0 if tv[3 * t] == v else (1 if tv[3 * t + 1] == v else 2)


cdef inline bint wider_than(const double* xy, double px, double py, int a, int b,
                            double cos_limit) noexcept nogil:
    """Whether vertices a and b are seen from P under an angle whose cosine is below
    ``cos_limit`` (an angle wider than the limit)."""
    cdef double ux = xy[2 * a] - px, uy = xy[2 * a + 1] - py
    cdef double vx = xy[2 * b] - px, vy = xy[2 * b + 1] - py
    cdef double dot = ux * vx + uy * vy
    # every limit used is 90 degrees or more: an acute angle needs no square root (most of
    # a mesh's corners; scanning a million cells for obtuse ones took 12 ms with it)
    if cos_limit <= 0.0 and dot >= 0.0:
        return False
    return dot < cos_limit * sqrt((ux * ux + uy * uy) * (vx * vx + vy * vy))


cdef class FrontalRows:
    """Runs isotropic frontal rows on a classified constrained triangulation.

    Parameters
    ----------
    tri : Triangulation
        The mesh being built (classified; outside triangles are never touched).
    spacing : SpacingField
        The background spacing ``h``.
    tolerance : float
        The spacing tolerance ``a``: no two nodes closer than ``a h``.
    frontal_curves : sequence of bool
        Per curve id: whether the curve's faces start fronts (False for far fields).
    reopened : array_like of int, optional
        The protected wedge slots that are reopened once the rows are done
        (``WedgeLayers.outermost``): only their faces get ``LAYER_FLAT_ANGLE``.
    """

    cdef Triangulation tri
    cdef SpacingField spacing
    cdef double a
    cdef unsigned char* frontal_curve
    # per triangle slot below n_reopens: whether the wedge there is reopened after the rows
    # (protected slots never change, so the mark stays with its wedge)
    cdef unsigned char* reopens
    cdef Py_ssize_t n_reopens
    cdef int n_curve_slots
    cdef int* cand
    cdef int n_cand
    cdef int cand_cap
    cdef unsigned int* estamp
    cdef int estamp_cap
    # spacing at every mesh vertex, so that goodness needs no background walk
    cdef double* vh
    # the background triangle holding every mesh vertex (-1 unknown): spacing look-ups near a
    # vertex start their walk there instead of wherever the last look-up ended
    cdef int* vbg
    cdef int vh_cap
    # goodness cache per triangle slot, valid while the slot holds the same three vertices
    cdef int* good_key
    cdef unsigned char* good_value
    cdef unsigned int stamp
    # the row's new nodes
    cdef double* nx_
    cdef double* ny_
    cdef double* nr_
    cdef int* nhint
    cdef int* nbg               # the background triangle holding the node
    cdef int* nvertex           # an end of the node's frontal edge: vtri[] of it is always live
    cdef unsigned char* nstate     # 0 alive, 1 merged away, 2 merged into (re-check old nodes)
    cdef int n_new
    cdef int new_cap
    # multi-level hash grid of the row's new nodes
    cdef long long* hkey
    cdef int* hhead
    cdef int* hnext
    cdef int hcap
    cdef int* hfilled           # the occupied slots, so a new row clears only those
    cdef int n_filled
    cdef unsigned long long levels_lo
    cdef unsigned long long levels_hi
    cdef int level_min          # range of the grid levels in use this row
    cdef int level_max
    cdef int* inserted
    cdef int n_inserted
    cdef int ins_cap
    # bad triangles whose node was merged away this row: the next row tries them again
    cdef int* retry
    cdef int n_retry
    cdef int retry_cap
    cdef public long rows, nodes, discarded, merged, splits, failed, closing_rows
    cdef bint closing
    cdef bint restarting        # the next row is a restart row (prepare_restart)
    cdef double cos_gamma
    cdef double cos_layer_flat  # flat_cos of a wedge face (see ``layers_sealed``)

    def __cinit__(self, Triangulation tri, SpacingField spacing, double tolerance, frontal_curves,
                  reopened=None):
        cdef Py_ssize_t i
        cdef const cnp.int64_t[::1] later
        flags = np.asarray(frontal_curves, dtype=bool)
        self.tri = tri
        self.spacing = spacing
        self.a = tolerance
        self.n_curve_slots = flags.shape[0] + 1
        self.frontal_curve = <unsigned char*>malloc(self.n_curve_slots)
        self.reopens = NULL
        self.n_reopens = 0
        self.cand = NULL
        self.estamp = NULL
        self.good_key = NULL
        self.vh = NULL
        self.vbg = NULL
        self.vh_cap = 0
        self.good_value = NULL
        self.nx_ = self.ny_ = self.nr_ = NULL
        self.nhint = NULL
        self.nbg = NULL
        self.nvertex = NULL
        self.nstate = NULL
        self.hkey = NULL
        self.hhead = NULL
        self.hnext = NULL
        self.hfilled = NULL
        self.n_filled = 0
        self.inserted = NULL
        self.retry = NULL
        self.n_retry = self.retry_cap = 0
        self.n_cand = self.cand_cap = self.estamp_cap = self.n_new = self.new_cap = 0
        self.hcap = self.n_inserted = self.ins_cap = 0
        self.stamp = 0
        self.rows = self.nodes = self.discarded = self.merged = self.splits = self.failed = 0
        self.closing_rows = 0
        self.closing = False
        # cos of the paper's max-angle bound gamma(a) = 2 atan(s - 1/(4s)), s = 1 + sqrt(1/a^2 - 1/4)
        s_ = 1.0 + sqrt(1.0 / (tolerance * tolerance) - 0.25)
        self.cos_gamma = np.cos(min(2.0 * np.arctan(s_ - 1.0 / (4.0 * s_)),
                                    np.radians(CLOSE_ANGLE)))
        self.cos_layer_flat = C_COS_LAYER_FLAT
        if self.frontal_curve == NULL:
            raise MemoryError()
        if reopened is not None and len(reopened):
            later = np.ascontiguousarray(reopened, dtype=np.int64)
            self.n_reopens = int(np.max(later)) + 1
            self.reopens = <unsigned char*>malloc(self.n_reopens)
            if self.reopens == NULL:
                raise MemoryError()
            memset(self.reopens, 0, self.n_reopens)
            for i in range(later.shape[0]):
                if later[i] >= 0:
                    self.reopens[later[i]] = 1
        self.frontal_curve[0] = 0
        for i in range(flags.shape[0]):
            self.frontal_curve[i + 1] = 1 if flags[i] else 0
        if self.reserve_vh(tri.nv) != 0:
            raise MemoryError()
        for i in range(tri.nv):
            self.vh[i] = -1.0      # looked up when first needed (most wedge nodes never are)
            self.vbg[i] = -1
        self._seed_all()

    cdef int reserve_vh(self, int n) noexcept nogil:
        cdef int cap = 1024 if self.vh_cap == 0 else self.vh_cap
        cdef void* p
        if n <= self.vh_cap:
            return 0
        while cap < n:
            cap *= 2
        p = realloc(self.vh, cap * sizeof(double))
        if p == NULL:
            return -1
        self.vh = <double*>p
        p = realloc(self.vbg, cap * sizeof(int))
        if p == NULL:
            return -1
        self.vbg = <int*>p
        self.vh_cap = cap
        return 0

    def __dealloc__(self):
        free(self.frontal_curve); free(self.reopens); free(self.cand); free(self.estamp)
        free(self.good_key); free(self.good_value); free(self.vh); free(self.vbg)
        free(self.nx_); free(self.ny_); free(self.nr_); free(self.nhint); free(self.nbg); free(self.nstate)
        free(self.nvertex)
        free(self.hkey); free(self.hhead); free(self.hnext); free(self.hfilled); free(self.inserted)
        free(self.retry)

    cdef int push_candidate(self, int t) noexcept nogil:
        cdef void* p
        cdef int cap
        if self.n_cand >= self.cand_cap:
            cap = 1024 if self.cand_cap == 0 else 2 * self.cand_cap
            p = realloc(self.cand, cap * sizeof(int))
            if p == NULL:
                return -1
            self.cand = <int*>p
            self.cand_cap = cap
        self.cand[self.n_cand] = t
        self.n_cand += 1
        return 0

    def _seed_all(self):
        cdef int t
        for t in range(self.tri.nt):
            if not (self.tri.tf[t] & (T_DEAD | T_OUTSIDE)) and not self.tri.is_ghost(t):
                if self.push_candidate(t) != 0:
                    raise MemoryError()

    # ------------------------------------------------------------ classification

    cdef bint fluid(self, int t) noexcept nogil:
        return not (self.tri.tf[t] & (T_DEAD | T_OUTSIDE)) and not self.tri.is_ghost(t)

    cdef inline double node_h(self, int v) noexcept nogil:
        if self.vh[v] < 0.0:
            self.walk_from(v)
            self.vh[v] = self.spacing.at(self.tri.xy[2 * v], self.tri.xy[2 * v + 1])
            self.vbg[v] = self.spacing.hint
        return self.vh[v]

    cdef inline void walk_from(self, int v) noexcept nogil:
        """Start the next spacing look-up at vertex v's background triangle, when known."""
        if self.vbg[v] >= 0:
            self.spacing.hint = self.vbg[v]

    cdef bint good(self, int t) noexcept nogil:
        """Well shaped and not larger than the local spacing; protected wedges count as good."""
        cdef int a = self.tri.tv[3 * t], b = self.tri.tv[3 * t + 1], c = self.tri.tv[3 * t + 2]
        cdef double l0, l1, l2, mn, mx, h
        cdef bint result
        if self.tri.tf[t] & T_PROTECTED:
            return True
        if (self.good_key[3 * t] == a and self.good_key[3 * t + 1] == b
                and self.good_key[3 * t + 2] == c):
            return self.good_value[t]
        l0 = _dist2(self.tri.xy, b, c)
        l1 = _dist2(self.tri.xy, c, a)
        l2 = _dist2(self.tri.xy, a, b)
        mn = min(l0, min(l1, l2))
        mx = max(l0, max(l1, l2))
        if mn < C_GOOD_RATIO2 * mx:
            result = False
        else:
            # h at the centroid of a linear field: the mean of the corners' h
            h = (self.node_h(a) + self.node_h(b) + self.node_h(c)) / 3.0
            result = mx <= C_GOOD_SIZE * C_GOOD_SIZE * h * h
        self.good_key[3 * t] = a
        self.good_key[3 * t + 1] = b
        self.good_key[3 * t + 2] = c
        self.good_value[t] = result
        return result

    # ------------------------------------------------------------ one row

    cdef int reserve_stamps(self) noexcept nogil:
        cdef int n = 3 * self.tri.nt_cap, k
        cdef void* p
        if n > self.estamp_cap:
            p = realloc(self.estamp, n * sizeof(unsigned int))
            if p == NULL:
                return -1
            self.estamp = <unsigned int*>p
            memset(&self.estamp[self.estamp_cap], 0, (n - self.estamp_cap) * sizeof(unsigned int))
            p = realloc(self.good_key, n * sizeof(int))
            if p == NULL:
                return -1
            self.good_key = <int*>p
            for k in range(self.estamp_cap, n):
                self.good_key[k] = -2
            p = realloc(self.good_value, n // 3 + 1)
            if p == NULL:
                return -1
            self.good_value = <unsigned char*>p
            self.estamp_cap = n
        return 0

    cdef void consider(self, int t) noexcept nogil:
        cdef int i, e, code, n
        cdef bint tg
        if not self.fluid(t) or (self.tri.tf[t] & T_PROTECTED):
            return
        if self.closing:
            # Cells above gamma are never well shaped: no spacing lookup is needed to tell.
            self.close_obtuse(t)
            return
        if self.restarting:
            self.restart_from(t)
            return
        tg = self.good(t)
        for i in range(3):
            e = 3 * t + i
            code = self.tri.tn[e]
            n = code // 3
            if tg:
                if self.tri.tc[e] == 0 and self.fluid(n) and not self.good(n):
                    self.front_edge(n, code % 3)
            elif self.tri.tc[e] != 0:
                if self.tri.tc[e] < self.n_curve_slots and self.frontal_curve[self.tri.tc[e]]:
                    self.front_edge(t, i)
            elif self.fluid(n) and self.good(n):
                self.front_edge(t, i)

    cdef int obtuse_corner(self, int t) noexcept nogil:
        """The corner (0..2) of t whose angle exceeds the closing angle, or -1."""
        return self.corner_wider_than(t, self.cos_gamma)

    cdef int corner_wider_than(self, int t, double cos_limit) noexcept nogil:
        """The first corner (0..2) of t whose angle's cosine is below ``cos_limit``, or -1."""
        cdef int k, a
        for k in range(3):
            a = self.tri.tv[3 * t + k]
            if wider_than(self.tri.xy, self.tri.xy[2 * a], self.tri.xy[2 * a + 1],
                          self.tri.tv[3 * t + nxt(k)], self.tri.tv[3 * t + prv(k)],
                          cos_limit):
                return k
        return -1

    cdef void close_obtuse(self, int t) noexcept nogil:
        """Closing rows: a triangle whose largest angle exceeds the closing angle
        (``min(gamma(a), CLOSE_ANGLE)``) gets a node at its circumcentre, whether or not a
        good triangle lies across its faces (fronts that met can leave such cells).

        Such a cell survives the rows because its nodes sit slightly closer than ``a h``
        (``h`` varies between the rows that placed them), so no node passes the spacing test
        inside its empty circumcircle. Its circumcentre is at distance ``R`` from its corners
        and no nearer to any other node, so it is tested with the radius ``min(a h, R)``;
        cells with ``R`` below ``CLOSE_MIN_RADIUS * a h`` are left alone, so no closing node
        comes nearer than that to another.
        """
        cdef int k = self.obtuse_corner(t), a, b, c
        cdef double cx, cy, R, r
        if k < 0 or self.estamp[3 * t] == self.stamp:
            return
        self.estamp[3 * t] = self.stamp
        a = self.tri.tv[3 * t + k]
        b = self.tri.tv[3 * t + nxt(k)]
        c = self.tri.tv[3 * t + prv(k)]
        self.tri.circumcentre(t, &cx, &cy)
        R = sqrt((self.tri.xy[2 * a] - cx) ** 2 + (self.tri.xy[2 * a + 1] - cy) ** 2)
        if not (isfinite(cx) and isfinite(cy) and isfinite(R)):
            self.failed += 1
            return
        self.walk_from(b)
        r = self.a * self.spacing.at(cx, cy)
        if not (isfinite(r) and r > 0.0) or R < C_CLOSE_MIN * r:
            return
        self.add_candidate_radius(cx, cy, min(r, R * (1.0 - 1e-9)), t, b, c)

    cdef void front_edge(self, int t, int i) noexcept nogil:
        """Build the new node of the frontal edge opposite vertex i of the bad triangle t."""
        cdef int A, B
        cdef double ax, ay, bx, by, dx, dy, l, mx, my, nx, ny, hm, dn, denom, alt, rho, px, py
        cdef double cap
        if self.estamp[3 * t + i] == self.stamp:
            return
        self.estamp[3 * t + i] = self.stamp
        A = self.tri.tv[3 * t + nxt(i)]
        B = self.tri.tv[3 * t + prv(i)]
        ax = self.tri.xy[2 * A]
        ay = self.tri.xy[2 * A + 1]
        bx = self.tri.xy[2 * B]
        by = self.tri.xy[2 * B + 1]
        dx = bx - ax
        dy = by - ay
        l = sqrt(dx * dx + dy * dy)
        mx = 0.5 * (ax + bx)
        my = 0.5 * (ay + by)
        nx = -dy / l
        ny = dx / l
        # The background is the boundary's own triangulation: beside a junction of fine and
        # coarse faces (a trailing edge whose wake starts coarser) its slivers interpolate h
        # from far corners, many times the h of the face's own ends. h may grow only at the
        # gradient limit away from those ends, as the background promises elsewhere; without
        # this cap the candidate of a fine face was refused every row (too close to its own
        # face for the inflated radius), and the face ended under a needle. (The ends' h
        # first: a look-up sets the gradient the altitude below uses.)
        cap = 0.5 * (self.node_h(A) + self.node_h(B) + self.spacing.gradient_limit * l)
        self.walk_from(A)
        hm = self.spacing.at(mx, my)
        if hm > cap:
            hm = cap
        if not self.hard_edge(t, i) and l > C_SPLIT * hm:
            self.splits += 1
            self.add_candidate(mx, my, t, A, B)
            return
        # Altitude of an equilateral triangle of side h, corrected for the spacing gradient
        # along the normal (the paper's l = h_M / (2/sqrt(3) - n.grad h / 2)).
        dn = nx * self.spacing.grad_x + ny * self.spacing.grad_y
        denom = TWO_OVER_SQRT3 - 0.5 * dn
        if denom < 0.5:
            denom = 0.5
        alt = hm / denom
        rho = sqrt(alt * alt + 0.25 * l * l)
        # clip so that the new triangle (A, B, P) is itself good
        if rho < C_CLIP * l:
            rho = C_CLIP * l
        elif rho * C_CLIP > l and rho > l / C_CLIP:
            rho = l / C_CLIP
        alt = sqrt(rho * rho - 0.25 * l * l)
        px = mx + alt * nx
        py = my + alt * ny
        self.add_candidate_capped(px, py, hm + self.spacing.gradient_limit * alt, t, A, B)

    cdef inline bint hard_edge(self, int t, int k) noexcept nogil:
        """A boundary face, or the face of a protected wedge towards the unprotected mesh."""
        cdef int n = self.tri.tn[3 * t + k] // 3
        return self.tri.tc[3 * t + k] != 0 or ((self.tri.tf[t] ^ self.tri.tf[n]) & T_PROTECTED)

    cdef inline double flat_cos(self, int t, int k, double r) noexcept nogil:
        """Cosine of the flattest angle a node of spacing radius r may see the hard edge k of
        t under."""
        # the protected one of the edge's two triangles (a hard edge that is no boundary face
        # has exactly one)
        cdef int wedge = t if self.tri.tf[t] & T_PROTECTED else self.tri.tn[3 * t + k] // 3
        if self.tri.tc[3 * t + k] != 0:
            return C_COS_FLAT
        # a wedge kept for good: no closing row can refine the flat cell on it later, as on
        # a boundary face
        if wedge >= self.n_reopens or not self.reopens[wedge]:
            return C_COS_FLAT
        if _dist2(self.tri.xy, self.tri.tv[3 * t + nxt(k)],
                  self.tri.tv[3 * t + prv(k)]) > C_LONG_LAYER_FACE2 * r * r:
            return C_COS_FLAT
        return self.cos_layer_flat

    cdef bint near_boundary_face(self, double px, double py, double r, int t) noexcept nogil:
        cdef int k, a, b
        for k in range(3):
            if not self.hard_edge(t, k):
                continue
            a = self.tri.tv[3 * t + nxt(k)]
            b = self.tri.tv[3 * t + prv(k)]
            if a == INF or b == INF:
                continue
            if seg_dist2(px, py, self.tri.xy[2 * a], self.tri.xy[2 * a + 1], self.tri.xy[2 * b],
                         self.tri.xy[2 * b + 1]) < C_CLEARANCE2 * r * r:
                return True
            # A face far longer than the local h (a coarse face beside fine ones) cannot be
            # split: a node that would see it under a flat angle makes it a flat cell.
            if wider_than(self.tri.xy, px, py, a, b, self.flat_cos(t, k, r)):
                return True
        return False

    cdef bint flat_on_boundary(self, int v) noexcept nogil:
        """Whether the new vertex v sees a hard edge of its fan under an angle above
        ``BOUNDARY_FLAT_ANGLE`` (a boundary face) or ``LAYER_FLAT_ANGLE`` (a wedge's face; see
        ``flat_cos``). The spacing test looks at the faces near v only as far as its radius
        reaches; a coarse face farther off can still end up opposite v."""
        cdef int t0 = self.tri.vtri[v], t = t0, j, guard = 0
        cdef double r = self.a * self.node_h(v)
        while True:
            j = corner_of(self.tri.tv, t, v)
            if self.hard_edge(t, j) and wider_than(
                    self.tri.xy, self.tri.xy[2 * v], self.tri.xy[2 * v + 1],
                    self.tri.tv[3 * t + nxt(j)], self.tri.tv[3 * t + prv(j)],
                    self.flat_cos(t, j, r)):
                return True
            t = self.tri.tn[3 * t + nxt(j)] // 3
            guard += 1
            if t == t0 or guard > 1000:
                return False

    cdef bint near_old_node(self, double px, double py, double r, int start, int skip_a,
                            int skip_b) noexcept nogil:
        """Is any mesh node other than skip_a, skip_b within r of P? Searches the triangles
        that meet the disc."""
        cdef int n_stack = 1, count = 0, t, k, v, n, a, b
        cdef double r2 = r * r, dx, dy
        cdef unsigned int mark
        self.tri.epoch += 2
        mark = self.tri.epoch
        if self.tri.reserve_int(&self.tri.stack, &self.tri.stack_cap, 64) != 0:
            return True
        self.tri.stack[0] = start
        self.tri.tmark[start] = mark
        while n_stack > 0:
            n_stack -= 1
            t = self.tri.stack[n_stack]
            count += 1
            if count > C_MAX_SEARCH:
                return True
            if self.near_boundary_face(px, py, r, t):
                return True
            for k in range(3):
                v = self.tri.tv[3 * t + k]
                if v == INF or v == skip_a or v == skip_b:
                    continue
                dx = self.tri.xy[2 * v] - px
                dy = self.tri.xy[2 * v + 1] - py
                if dx * dx + dy * dy < r2:
                    return True
            for k in range(3):
                n = self.tri.tn[3 * t + k] // 3
                if self.tri.tmark[n] == mark or self.tri.is_ghost(n):
                    continue
                a = self.tri.tv[3 * t + nxt(k)]
                b = self.tri.tv[3 * t + prv(k)]
                if seg_dist2(px, py, self.tri.xy[2 * a], self.tri.xy[2 * a + 1],
                             self.tri.xy[2 * b], self.tri.xy[2 * b + 1]) < r2:
                    self.tri.tmark[n] = mark
                    if self.tri.reserve_int(&self.tri.stack, &self.tri.stack_cap, n_stack + 1) != 0:
                        return True
                    self.tri.stack[n_stack] = n
                    n_stack += 1
        return False

    cdef bint spacing_ok(self, double px, double py, double r, int hint, int skip_a, int skip_b,
                         int* where) noexcept nogil:
        """Spacing test of P against the old nodes other than the ends of its frontal edge
        (the paper's "remaining nodes"; at a = 1 the ends are at exactly a h)."""
        cdef int t = self.tri.locate(px, py, hint), a
        cdef double cx, cy, R2, d
        where[0] = t
        if self.tri.dup_vertex >= 0 or self.tri.is_ghost(t) or (self.tri.tf[t] & (T_OUTSIDE | T_PROTECTED)):
            return False
        # The disc inside the (empty) circumcircle of the containing triangle: no search needed.
        self.tri.circumcentre(t, &cx, &cy)
        a = self.tri.tv[3 * t]
        R2 = (self.tri.xy[2 * a] - cx) ** 2 + (self.tri.xy[2 * a + 1] - cy) ** 2
        d = sqrt((px - cx) ** 2 + (py - cy) ** 2) + r
        if d * d <= R2:
            return not self.near_boundary_face(px, py, r, t)
        return not self.near_old_node(px, py, r, t, skip_a, skip_b)

    cdef inline long long cell_key_int(self, int level, long long ix, long long iy) noexcept nogil:
        return (((<long long>(level + 64)) << 56) ^ ((ix & 0xFFFFFFF) << 28) ^ (iy & 0xFFFFFFF))

    cdef int hash_slot(self, long long key) noexcept nogil:
        cdef unsigned long long h = <unsigned long long>key * 0x9E3779B97F4A7C15ULL
        cdef int mask = self.hcap - 1
        cdef int s = <int>((h >> 32) & mask)
        while self.hkey[s] != -1 and self.hkey[s] != key:
            s = (s + 1) & mask
        return s

    cdef int grid_resize(self, int cap) noexcept nogil:
        """A fresh, empty table of ``cap`` slots (a power of two)."""
        cdef int k
        free(self.hkey)
        free(self.hhead)
        free(self.hfilled)
        self.hkey = <long long*>malloc(cap * sizeof(long long))
        self.hhead = <int*>malloc(cap * sizeof(int))
        self.hfilled = <int*>malloc((cap // 2 + 1) * sizeof(int))
        if self.hkey == NULL or self.hhead == NULL or self.hfilled == NULL:
            self.hcap = 0
            return -1
        for k in range(cap):
            self.hkey[k] = -1
        self.hcap = cap
        self.n_filled = 0
        return 0

    cdef void grid_clear(self) noexcept nogil:
        cdef int k
        for k in range(self.n_filled):
            self.hkey[self.hfilled[k]] = -1
        self.n_filled = 0

    cdef int find_conflict(self, double px, double py, double r) noexcept nogil:
        """Index of a row node Q with |PQ| < min(r_P, r_Q), or -1.

        Q sits in the grid level whose cell size 2**level is the first power of two >= r_Q, so
        the search reach min(r_P, 2**level) spans at most three cells per axis and level.
        """
        cdef int level, s, q
        cdef double size, reach, lim, dx, dy
        cdef long long ix, iy, jx, jy, iy0, key
        for level in range(self.level_min, self.level_max + 1):
            if level < 0:
                if not ((self.levels_lo >> (<unsigned long long>(-level - 1))) & 1):
                    continue
            elif not ((self.levels_hi >> (<unsigned long long>level)) & 1):
                continue
            size = ldexp(1.0, level)
            reach = r if r < size else size
            ix = <long long>floor((px - reach) / size)
            jx = <long long>floor((px + reach) / size)
            iy0 = <long long>floor((py - reach) / size)
            jy = <long long>floor((py + reach) / size)
            while ix <= jx:
                iy = iy0
                while iy <= jy:
                    key = self.cell_key_int(level, ix, iy)
                    s = self.hash_slot(key)
                    if self.hkey[s] == key:
                        q = self.hhead[s]
                        while q >= 0:
                            if self.nstate[q] != 1:
                                dx = self.nx_[q] - px
                                dy = self.ny_[q] - py
                                lim = r if r < self.nr_[q] else self.nr_[q]
                                if dx * dx + dy * dy < lim * lim:
                                    return q
                            q = self.hnext[q]
                    iy += 1
                ix += 1
        return -1

    cdef int grid_add(self, int q) noexcept nogil:
        """Put row node q into its grid level; the table doubles when half full."""
        cdef int exp2, level, s, k
        cdef double size
        cdef long long key
        frexp(self.nr_[q], &exp2)
        level = exp2          # 2**level >= r
        if level < -64:
            level = -64
        if level > 63:
            level = 63
        size = ldexp(1.0, level)
        key = self.cell_key_int(level, <long long>floor(self.nx_[q] / size),
                                <long long>floor(self.ny_[q] / size))
        s = self.hash_slot(key)
        if self.hkey[s] != key:
            if 2 * (self.n_filled + 1) > self.hcap:
                if self.grid_resize(2 * self.hcap) != 0:
                    return -1
                for k in range(q):
                    if self.grid_add(k) != 0:
                        return -1
                s = self.hash_slot(key)
            self.hkey[s] = key
            self.hhead[s] = -1
            self.hfilled[self.n_filled] = s
            self.n_filled += 1
        self.hnext[q] = self.hhead[s]
        self.hhead[s] = q
        if level < 0:
            self.levels_lo |= (1ULL << (<unsigned long long>(-level - 1)))
        else:
            self.levels_hi |= (1ULL << (<unsigned long long>level))
        if level < self.level_min:
            self.level_min = level
        if level > self.level_max:
            self.level_max = level
        return 0

    cdef int reserve_new(self, int n) noexcept nogil:
        cdef int cap
        if n <= self.new_cap:
            return 0
        cap = 1024
        while cap < n:
            cap *= 2
        self.nx_ = <double*>realloc(self.nx_, cap * sizeof(double))
        self.ny_ = <double*>realloc(self.ny_, cap * sizeof(double))
        self.nr_ = <double*>realloc(self.nr_, cap * sizeof(double))
        self.nhint = <int*>realloc(self.nhint, cap * sizeof(int))
        self.nbg = <int*>realloc(self.nbg, cap * sizeof(int))
        self.nvertex = <int*>realloc(self.nvertex, cap * sizeof(int))
        self.nstate = <unsigned char*>realloc(self.nstate, cap)
        self.hnext = <int*>realloc(self.hnext, cap * sizeof(int))
        if (self.nx_ == NULL or self.ny_ == NULL or self.nr_ == NULL or self.nhint == NULL or self.nbg == NULL
                or self.nvertex == NULL
                or self.nstate == NULL or self.hnext == NULL):
            return -1
        self.new_cap = cap
        return 0

    cdef void add_candidate(self, double px, double py, int hint, int A, int B) noexcept nogil:
        self.add_candidate_capped(px, py, INFINITY, hint, A, B)

    cdef void add_candidate_capped(self, double px, double py, double h_cap, int hint, int A,
                                   int B) noexcept nogil:
        """Spacing-test P with radius a h(P), h no more than ``h_cap`` (the h of its frontal
        face grown at the gradient limit over the altitude)."""
        cdef double r
        if not (isfinite(px) and isfinite(py)):
            # round-off on a degenerate sliver of the initial triangulation
            self.failed += 1
            return
        r = self.a * min(self.spacing.at(px, py), h_cap)
        if not (isfinite(r) and r > 0.0):
            self.failed += 1
            return
        self.add_candidate_radius(px, py, r, hint, A, B)

    cdef void add_candidate_radius(self, double px, double py, double r, int hint, int A,
                                   int B) noexcept nogil:
        """Spacing-test P with radius r, then keep it, merge it into a row node, or drop it."""
        cdef int where, q
        if not self.spacing_ok(px, py, r, hint, A, B, &where):
            self.discarded += 1
            return
        q = self.find_conflict(px, py, r)
        if q >= 0 and self.closing:
            # two obtuse neighbours: their circumcentres' midpoint would fit neither cell;
            # the next closing row looks at this cell again
            self.discarded += 1
            self.push_retry(hint)
            return
        if q >= 0:
            # Two new nodes of the same row too close: merge them at their midpoint; the merged
            # node is re-checked against the old nodes before insertion.
            self.nx_[q] = 0.5 * (self.nx_[q] + px)
            self.ny_[q] = 0.5 * (self.ny_[q] + py)
            self.nstate[q] = 2
            self.merged += 1
            self.push_retry(hint)
            return
        if self.reserve_new(self.n_new + 1) != 0:
            self.failed += 1
            return
        q = self.n_new
        self.n_new += 1
        self.nx_[q] = px
        self.ny_[q] = py
        self.nr_[q] = r
        self.nhint[q] = where
        self.nbg[q] = self.spacing.hint       # left by the look-up of h at P
        self.nvertex[q] = A
        self.nstate[q] = 0
        if self.grid_add(q) != 0:
            self.failed += 1
            self.nstate[q] = 1

    cdef void push_retry(self, int t) noexcept nogil:
        cdef void* p
        cdef int cap
        if self.n_retry >= self.retry_cap:
            cap = 256 if self.retry_cap == 0 else 2 * self.retry_cap
            p = realloc(self.retry, cap * sizeof(int))
            if p == NULL:
                return
            self.retry = <int*>p
            self.retry_cap = cap
        self.retry[self.n_retry] = t
        self.n_retry += 1

    cdef int fan_candidates(self) noexcept nogil:
        """The next row's candidates: triangles around the nodes this row inserted."""
        cdef int k, v, t0, t, j, guard
        self.n_cand = 0
        self.tri.epoch += 2
        for k in range(self.n_inserted):
            v = self.inserted[k]
            t0 = self.tri.vtri[v]
            t = t0
            guard = 0
            while True:
                if self.tri.tmark[t] != self.tri.epoch:
                    self.tri.tmark[t] = self.tri.epoch
                    if self.push_candidate(t) != 0:
                        return -1
                j = corner_of(self.tri.tv, t, v)
                t = self.tri.tn[3 * t + nxt(j)] // 3
                guard += 1
                if t == t0 or guard > 1000:
                    break
        for k in range(self.n_retry):
            t = self.retry[k]
            if t < self.tri.nt and self.tri.tmark[t] != self.tri.epoch:
                self.tri.tmark[t] = self.tri.epoch
                if self.push_candidate(t) != 0:
                    return -1
        self.n_retry = 0
        return 0

    cdef bint unmeshed(self, int t) noexcept nogil:
        """A fluid triangle the fronts never reached: unprotected, away from boundary and
        wedge faces, with no corner above the closing angle and an edge longer than
        UNMESHED_FACTOR local spacings (where fronts met, the cells left are smaller)."""
        cdef int a = self.tri.tv[3 * t], b = self.tri.tv[3 * t + 1], c = self.tri.tv[3 * t + 2]
        cdef double mx, h
        if (not self.fluid(t) or (self.tri.tf[t] & T_PROTECTED) or self.hard_edge(t, 0)
                or self.hard_edge(t, 1) or self.hard_edge(t, 2)):
            return False
        mx = max(_dist2(self.tri.xy, b, c), max(_dist2(self.tri.xy, c, a),
                                                  _dist2(self.tri.xy, a, b)))
        h = (self.node_h(a) + self.node_h(b) + self.node_h(c)) / 3.0
        # An obtuse cell that large is a flat one squeezed against a coarse face, for the
        # closing rows and relief; what the fronts never reached are the initial needles.
        return mx > C_UNMESHED * C_UNMESHED * h * h and self.obtuse_corner(t) < 0

    cdef void restart_from(self, int t) noexcept nogil:
        """The frontal edges of an unmeshed triangle in a restart row: its edges towards
        triangles the fronts did reach, whether those are good or not."""
        cdef int i, n
        for i in range(3):
            n = self.tri.tn[3 * t + i] // 3
            if (self.tri.tc[3 * t + i] == 0 and self.fluid(n)
                    and not (self.tri.tf[n] & T_PROTECTED) and not self.unmeshed(n)):
                self.front_edge(t, i)

    def prepare_restart(self):
        """Prepare a restart row for stalled fronts; returns how many unmeshed triangles
        (``unmeshed``) border the mesh, 0 when the fronts did not stall.

        A front stalls where a triangle of the last row is a little too large or a little
        short of the good edge ratio, and has no room for another node at ``a h`` from its
        corners: the candidates of its frontal edges are refused row after row, and its edge
        towards the region beyond is never frontal, since only a good triangle's edges are.
        (Coarse bodies with layers: the initial needles stayed everywhere past a few rows.) In
        the restart row, every edge between an unmeshed triangle and the mesh is frontal.
        """
        cdef int t, found = 0
        with nogil:
            self.n_cand = 0
            self.n_retry = 0
            for t in range(self.tri.nt):
                if not self.unmeshed(t):
                    continue
                if self.push_candidate(t) != 0:
                    found = -1
                    break
                found += 1
        if found < 0:
            raise MemoryError("frontal rows ran out of memory")
        self.restarting = found > 0
        return found

    def layers_sealed(self):
        """Tell the rows that the outermost wedges have been reopened: the wedge faces now
        towards the isotropic mesh are final, and a new node may see one under the closing
        angle at most (as a boundary face under ``BOUNDARY_FLAT_ANGLE``), no longer under
        ``LAYER_FLAT_ANGLE``: no later reopening could refine the cell it would make there.

        Where a layer thinned between close bodies steps down a row, a closing node at the
        circumcentre of the cell at the step's corner landed on the reopened wedge of the
        lower column, took it, and stood one thin row above the protected row below (127.8
        degrees in a vane/flap gap at aspect ratio 1000), a cell no later pass could mend.
        Refused, it leaves the step's cell (133) to those passes: relief and corner removal
        took it to 110 there.
        """
        self.cos_layer_flat = self.cos_gamma

    def obtuse_triangles(self, double angle=0.0):
        """Slots of the fluid, unprotected triangles whose largest angle exceeds ``angle``
        degrees (0, the default: the closing angle, so what the closing rows could not
        refine)."""
        cdef int t
        cdef double cos_limit = self.cos_gamma if angle <= 0.0 else cos(angle * M_PI / 180.0)
        found = []
        for t in range(self.tri.nt):
            if (self.fluid(t) and not (self.tri.tf[t] & T_PROTECTED)
                    and self.corner_wider_than(t, cos_limit) >= 0):
                found.append(t)
        return np.array(found, dtype=np.int64)

    def row(self, bint closing=False, bint rescan=False):
        """Run one frontal row; returns the number of nodes inserted.

        With ``closing``, the row instead refines every triangle whose largest angle exceeds
        the closing angle (see ``close_obtuse``). Like a frontal row it looks only around the
        nodes the last row inserted; ``rescan`` makes it look at every triangle (the first
        closing row, and the first after the mesh changed elsewhere).
        """
        cdef int k, v, where, status = 0
        cdef Triangulation tri = self.tri
        cdef void* p
        if closing:
            if rescan:
                self.n_cand = 0
                self.n_retry = 0
                self._seed_all()
            self.closing_rows += 1
        self.closing = closing
        with nogil:
            self.stamp += 1
            if self.reserve_stamps() != 0 or (self.hcap == 0 and self.grid_resize(1024) != 0):
                status = -1
            else:
                self.grid_clear()
                self.levels_lo = 0
                self.levels_hi = 0
                self.level_min = 64
                self.level_max = -65
                self.n_new = 0
                for k in range(self.n_cand):
                    self.consider(self.cand[k])
                self.restarting = False
                if self.n_new + 16 > self.ins_cap:
                    p = realloc(self.inserted, (self.n_new + 16) * sizeof(int))
                    if p == NULL:
                        status = -1
                    else:
                        self.inserted = <int*>p
                        self.ins_cap = self.n_new + 16
                self.n_inserted = 0
                if status == 0:
                    for k in range(self.n_new):
                        if self.nstate[k] == 1:
                            continue
                        if self.nstate[k] == 2 and not self.spacing_ok(
                                self.nx_[k], self.ny_[k], self.nr_[k],
                                tri.vtri[self.nvertex[k]], -1, -1,
                                &where):
                            self.discarded += 1
                            self.push_retry(self.nhint[k])
                            continue
                        # Start the walk beside the node's frontal edge: the triangle slot found by
                        # the spacing test may have been destroyed and reused far away since.
                        v = tri.insert(self.nx_[k], self.ny_[k], tri.vtri[self.nvertex[k]])
                        if v >= 0:
                            # the node's h first: the flat test below reads it
                            if self.reserve_vh(v + 1) != 0:
                                status = -1
                                break
                            self.vbg[v] = self.nbg[k]
                            # a closing node's test radius may be capped below a h
                            if self.closing:
                                self.walk_from(v)
                                self.vh[v] = self.spacing.at(self.nx_[k], self.ny_[k])
                            else:
                                self.vh[v] = self.nr_[k] / self.a
                            if self.flat_on_boundary(v) and tri.remove_vertex(v) == 0:
                                # (found only now: the face was beyond the spacing search's
                                # reach)
                                self.discarded += 1
                                continue
                            self.inserted[self.n_inserted] = v
                            self.n_inserted += 1
                        elif v == INSERT_NO_MEMORY:
                            status = -1
                            break
                        else:
                            self.failed += 1
                if status == 0 and self.fan_candidates() != 0:
                    status = -1
        if status != 0:
            raise MemoryError("frontal rows ran out of memory")
        self.rows += 1
        self.nodes += self.n_inserted
        return self.n_inserted
