# cython: language_level=3
"""Constrained Delaunay triangulation kernel: incremental Bowyer-Watson with ghost triangles,
segment recovery by flips, even-odd classification, protected triangles and vertex removal.

All state lives in one :class:`Triangulation` (C arrays grown by doubling); the hot paths are
``noexcept nogil`` and report failures as negative status codes, which the Python-level methods
turn into :class:`mesher_core.TriangulationError`.
"""

cimport cython
from libc.stdlib cimport malloc, calloc, realloc, free
from libc.string cimport memset
from libc.math cimport sqrt, isfinite, acos, cos, atan2, fabs, M_PI
import numpy as np
cimport numpy as cnp

from mesher_core.kernel._predicates_cy cimport orient2d, incircle
from mesher_core._exceptions import TriangulationError

cnp.import_array()

cdef inline int nxt(int i) noexcept nogil:
    return 1 if i == 0 else (2 if i == 1 else 0)

cdef inline int prv(int i) noexcept nogil:
    return 2 if i == 0 else (0 if i == 1 else 1)


cdef inline int grow_to(int cap, int n) noexcept nogil:
    if cap < 16:
        cap = 16
    while cap < n:
        cap *= 2
    return cap


cdef inline double _angle_at(const double* xy, int p, int a, int b) noexcept nogil:
    """The angle (radians) at p of the triangle (p, a, b)."""
    cdef double ux = xy[2 * a] - xy[2 * p], uy = xy[2 * a + 1] - xy[2 * p + 1]
    cdef double wx = xy[2 * b] - xy[2 * p], wy = xy[2 * b + 1] - xy[2 * p + 1]
    return atan2(fabs(ux * wy - uy * wx), ux * wx + uy * wy)


cdef inline double _largest_angle(const double* xy, int a, int b, int c) noexcept nogil:
    return max(_angle_at(xy, a, b, c), _angle_at(xy, b, c, a), _angle_at(xy, c, a, b))


cdef inline bint _is_obtuse(const double* xy, int a, int b, int c) noexcept nogil:
    """Whether the triangle (a, b, c) has a corner above 90 degrees: no trigonometry, the
    corner's two edges point apart (negative dot product)."""
    cdef double abx = xy[2 * b] - xy[2 * a], aby = xy[2 * b + 1] - xy[2 * a + 1]
    cdef double bcx = xy[2 * c] - xy[2 * b], bcy = xy[2 * c + 1] - xy[2 * b + 1]
    cdef double cax = xy[2 * a] - xy[2 * c], cay = xy[2 * a + 1] - xy[2 * c + 1]
    return (abx * cax + aby * cay > 0.0 or bcx * abx + bcy * aby > 0.0
            or cax * bcx + cay * bcy > 0.0)


cdef bint _flip_makes_obtuse(const double* xy, int p, int a, int b, int w,
                            double limit) noexcept nogil:
    """Whether flipping edge a-b of the triangles (p, a, b) and (w, b, a) to p-w makes a
    triangle with an angle above ``limit`` (radians) and raises the pair's largest angle."""
    cdef double after = max(_largest_angle(xy, p, a, w), _largest_angle(xy, p, w, b))
    return (after > limit
            and after > max(_largest_angle(xy, p, a, b), _largest_angle(xy, w, b, a)))


# Walks longer than this many steps fall back to a scan: a guard against a kernel bug, not a
# path that valid triangulations take (the remembering stochastic walk terminates).
cdef int MAX_WALK_FACTOR = 4


cdef const cnp.int64_t[::1] _slot_ids(Triangulation tri, triangle_ids):
    """``triangle_ids`` as int64 slot ids of ``tri``, each checked (IndexError if not a slot)."""
    cdef const cnp.int64_t[::1] ids = np.ascontiguousarray(triangle_ids,
                                                           dtype=np.int64).reshape(-1)
    cdef Py_ssize_t k
    for k in range(ids.shape[0]):
        if not (0 <= ids[k] < tri.nt):
            raise IndexError(f"no triangle slot {ids[k]}")
    return ids


cdef int _init_scratch(FanScratch* scratch) noexcept nogil:
    scratch.cap = 64
    scratch.fan = <int*>malloc(scratch.cap * sizeof(int))
    scratch.cells = <int*>malloc(scratch.cap * sizeof(int))
    scratch.ring = <int*>malloc((scratch.cap + 1) * sizeof(int))
    if scratch.fan == NULL or scratch.cells == NULL or scratch.ring == NULL:
        _free_scratch(scratch)
        return -1
    return 0


cdef int _grow_scratch(FanScratch* scratch) noexcept nogil:
    """Double the buffers (contents kept); -1 out of memory (the old ones stay valid)."""
    cdef int cap = 2 * scratch.cap
    cdef int* grown = <int*>realloc(scratch.fan, cap * sizeof(int))
    if grown == NULL:
        return -1
    scratch.fan = grown
    grown = <int*>realloc(scratch.cells, cap * sizeof(int))
    if grown == NULL:
        return -1
    scratch.cells = grown
    grown = <int*>realloc(scratch.ring, (cap + 1) * sizeof(int))
    if grown == NULL:
        return -1
    scratch.ring = grown
    scratch.cap = cap
    return 0


cdef void _free_scratch(FanScratch* scratch) noexcept nogil:
    free(scratch.fan)
    free(scratch.cells)
    free(scratch.ring)
    scratch.fan = scratch.cells = scratch.ring = NULL


@cython.final
cdef class Triangulation:
    """A constrained Delaunay triangulation of points in the plane.

    Build it with :meth:`insert_points`, recover boundary segments with :meth:`insert_segments`,
    then :meth:`classify` the triangles inside the fluid. Other Cython modules insert nodes one
    by one through the C-level ``insert`` (see ``_cdt_cy.pxd``).
    """

    def __cinit__(self):
        self.xy = NULL
        self.vtri = NULL
        self.tv = NULL
        self.tn = NULL
        self.tc = NULL
        self.tf = NULL
        self.tmark = NULL
        self.free_slots = NULL
        self.stack = NULL
        self.cavity = NULL
        self.border = NULL
        self.vscratch = NULL
        self.queue = NULL
        self.nv = self.nv_cap = 0
        self.nt = self.nt_cap = self.n_live = 0
        self.n_free = self.free_cap = 0
        self.stack_cap = self.cavity_cap = self.border_cap = self.queue_cap = 0
        self.epoch = 0
        self.rng = 0x9E3779B97F4A7C15ULL
        self.last_tri = -1
        self.dup_vertex = -1
        self.err_info = 0
        self.classified = False

    def __dealloc__(self):
        free(self.xy); free(self.vtri); free(self.tv); free(self.tn); free(self.tc)
        free(self.tf); free(self.tmark); free(self.free_slots); free(self.stack)
        free(self.cavity); free(self.border); free(self.vscratch); free(self.queue)

    # ------------------------------------------------------------------ memory

    cdef int reserve_vertices(self, int n) noexcept nogil:
        cdef int cap
        cdef void* p
        if n <= self.nv_cap:
            return 0
        cap = grow_to(self.nv_cap, n)
        p = realloc(self.xy, 2 * cap * sizeof(double))
        if p == NULL:
            return -1
        self.xy = <double*>p
        p = realloc(self.vtri, cap * sizeof(int))
        if p == NULL:
            return -1
        self.vtri = <int*>p
        p = realloc(self.vscratch, cap * sizeof(int))
        if p == NULL:
            return -1
        self.vscratch = <int*>p
        self.nv_cap = cap
        return 0

    cdef int reserve_triangles(self, int n) noexcept nogil:
        cdef int cap
        cdef void* p
        if n <= self.nt_cap:
            return 0
        cap = grow_to(self.nt_cap, n)
        p = realloc(self.tv, 3 * cap * sizeof(int))
        if p == NULL:
            return -1
        self.tv = <int*>p
        p = realloc(self.tn, 3 * cap * sizeof(int))
        if p == NULL:
            return -1
        self.tn = <int*>p
        p = realloc(self.tc, 3 * cap * sizeof(int))
        if p == NULL:
            return -1
        self.tc = <int*>p
        p = realloc(self.tf, cap * sizeof(unsigned char))
        if p == NULL:
            return -1
        self.tf = <unsigned char*>p
        p = realloc(self.tmark, cap * sizeof(unsigned int))
        if p == NULL:
            return -1
        self.tmark = <unsigned int*>p
        memset(&self.tmark[self.nt_cap], 0, (cap - self.nt_cap) * sizeof(unsigned int))
        self.nt_cap = cap
        return 0

    cdef int reserve_int(self, int** buf, int* cap, int n) noexcept nogil:
        cdef int c
        cdef void* p
        if n <= cap[0]:
            return 0
        c = grow_to(cap[0], n)
        p = realloc(buf[0], c * sizeof(int))
        if p == NULL:
            return -1
        buf[0] = <int*>p
        cap[0] = c
        return 0

    cdef int new_triangle(self) noexcept nogil:
        cdef int t
        if self.n_free > 0:
            self.n_free -= 1
            t = self.free_slots[self.n_free]
        else:
            if self.reserve_triangles(self.nt + 1) != 0:
                return -1
            t = self.nt
            self.nt += 1
        self.tf[t] = 0
        self.tc[3 * t] = 0
        self.tc[3 * t + 1] = 0
        self.tc[3 * t + 2] = 0
        self.n_live += 1
        return t

    cdef void free_triangle(self, int t) noexcept nogil:
        # The free list can only run out of room here when realloc fails; then the slot is
        # leaked (dead but never reused), which is harmless.
        self.tf[t] = T_DEAD
        self.n_live -= 1
        if self.reserve_int(&self.free_slots, &self.free_cap, self.n_free + 1) == 0:
            self.free_slots[self.n_free] = t
            self.n_free += 1

    # ------------------------------------------------------------------ queries

    cdef bint is_ghost(self, int t) noexcept nogil:
        return self.tv[3 * t] == INF or self.tv[3 * t + 1] == INF or self.tv[3 * t + 2] == INF

    cdef double orient_v(self, int a, int b, int c) noexcept nogil:
        return orient2d(self.xy[2 * a], self.xy[2 * a + 1], self.xy[2 * b], self.xy[2 * b + 1],
                        self.xy[2 * c], self.xy[2 * c + 1])

    cdef double orient_p(self, int a, int b, double x, double y) noexcept nogil:
        return orient2d(self.xy[2 * a], self.xy[2 * a + 1], self.xy[2 * b], self.xy[2 * b + 1],
                        x, y)

    cdef bint strictly_between(self, int a, int b, double x, double y) noexcept nogil:
        # (x, y) is known to be collinear with a and b
        cdef double ax = self.xy[2 * a], bx = self.xy[2 * b]
        cdef double ay = self.xy[2 * a + 1], by = self.xy[2 * b + 1]
        if ax != bx:
            return (ax < x < bx) or (bx < x < ax)
        return (ay < y < by) or (by < y < ay)

    cdef bint in_conflict(self, int t, double x, double y) noexcept nogil:
        cdef int a = self.tv[3 * t], b = self.tv[3 * t + 1], c = self.tv[3 * t + 2]
        cdef double o
        if a != INF and b != INF and c != INF:
            return incircle(self.xy[2 * a], self.xy[2 * a + 1], self.xy[2 * b], self.xy[2 * b + 1],
                            self.xy[2 * c], self.xy[2 * c + 1], x, y) > 0.0
        # A ghost conflicts with points strictly outside its hull edge, or on the edge itself.
        if a == INF:
            a, b = b, c
        elif b == INF:
            a, b = c, a
        o = self.orient_p(a, b, x, y)
        if o > 0.0:
            return True
        if o < 0.0:
            return False
        return self.strictly_between(a, b, x, y)

    cdef void circumcentre(self, int t, double* cx, double* cy) noexcept nogil:
        cdef int a = self.tv[3 * t], b = self.tv[3 * t + 1], c = self.tv[3 * t + 2]
        cdef double ax = self.xy[2 * a], ay = self.xy[2 * a + 1]
        cdef double bx = self.xy[2 * b] - ax, by = self.xy[2 * b + 1] - ay
        cdef double qx = self.xy[2 * c] - ax, qy = self.xy[2 * c + 1] - ay
        cdef double d = 2.0 * (bx * qy - by * qx)
        cdef double b2 = bx * bx + by * by, c2 = qx * qx + qy * qy
        cx[0] = ax + (qy * b2 - by * c2) / d
        cy[0] = ay + (bx * c2 - qx * b2) / d

    cdef unsigned int random_bits(self) noexcept nogil:
        self.rng ^= self.rng << 13
        self.rng ^= self.rng >> 7
        self.rng ^= self.rng << 17
        return <unsigned int>(self.rng >> 32)

    cdef int locate(self, double x, double y, int start) noexcept nogil:
        """A triangle whose closure contains (x, y), or a ghost in conflict with it.

        Sets ``dup_vertex`` to the vertex at (x, y) when there is one, else -1.
        """
        cdef int t = start, prev = -1, i, j, r, n, k, a, b, steps = 0
        cdef int limit = MAX_WALK_FACTOR * self.nt + 64
        cdef bint moved
        self.dup_vertex = -1
        if t < 0 or t >= self.nt or (self.tf[t] & T_DEAD):
            t = self.last_tri
        if self.is_ghost(t):
            k = 0 if self.tv[3 * t] == INF else (1 if self.tv[3 * t + 1] == INF else 2)
            t = self.tn[3 * t + k] // 3
        while True:
            steps += 1
            if steps > limit:
                return self.locate_by_scan(x, y)
            moved = False
            r = <int>(self.random_bits() % 3)
            for j in range(3):
                i = (r + j) % 3
                n = self.tn[3 * t + i] // 3
                if n == prev:
                    continue
                a = self.tv[3 * t + nxt(i)]
                b = self.tv[3 * t + prv(i)]
                if self.orient_p(a, b, x, y) < 0.0:
                    prev = t
                    t = n
                    moved = True
                    break
            if not moved:
                break
            if self.is_ghost(t):
                return t
        for i in range(3):
            a = self.tv[3 * t + i]
            if self.xy[2 * a] == x and self.xy[2 * a + 1] == y:
                self.dup_vertex = a
        return t

    cdef int locate_by_scan(self, double x, double y) noexcept nogil:
        cdef int t, i, a, b
        cdef bint inside
        for t in range(self.nt):
            if (self.tf[t] & T_DEAD) or self.is_ghost(t):
                continue
            inside = True
            for i in range(3):
                a = self.tv[3 * t + nxt(i)]
                b = self.tv[3 * t + prv(i)]
                if self.orient_p(a, b, x, y) < 0.0:
                    inside = False
                    break
            if inside:
                for i in range(3):
                    a = self.tv[3 * t + i]
                    if self.xy[2 * a] == x and self.xy[2 * a + 1] == y:
                        self.dup_vertex = a
                return t
        for t in range(self.nt):
            if not (self.tf[t] & T_DEAD) and self.is_ghost(t) and self.in_conflict(t, x, y):
                return t
        return self.last_tri

    # ------------------------------------------------------------------ insertion

    cdef int grow_cavity(self, int seed, double x, double y) noexcept nogil:
        """Collect the cavity of (x, y) from seed; returns the number of border edges or -1.

        Triangles stamped ``epoch + 1`` were found not to be star-shaped from the point and are
        kept out of the cavity.
        """
        cdef int n_stack = 0, n_cav = 0, n_border = 0, c, i, e, n
        cdef unsigned int mark = self.epoch
        if self.reserve_int(&self.stack, &self.stack_cap, 16) != 0:
            return -1
        self.stack[n_stack] = seed
        n_stack += 1
        self.tmark[seed] = mark
        while n_stack > 0:
            n_stack -= 1
            c = self.stack[n_stack]
            if self.reserve_int(&self.cavity, &self.cavity_cap, n_cav + 1) != 0:
                return -1
            self.cavity[n_cav] = c
            n_cav += 1
            for i in range(3):
                e = 3 * c + i
                n = self.tn[e] // 3
                if self.tmark[n] == mark:
                    continue
                if (self.tc[e] != 0 or (self.tf[n] & (T_PROTECTED | T_OUTSIDE))
                        or self.tmark[n] == mark + 1 or not self.in_conflict(n, x, y)):
                    if self.reserve_int(&self.border, &self.border_cap, n_border + 1) != 0:
                        return -1
                    self.border[n_border] = e
                    n_border += 1
                else:
                    self.tmark[n] = mark
                    if self.reserve_int(&self.stack, &self.stack_cap, n_stack + 1) != 0:
                        return -1
                    self.stack[n_stack] = n
                    n_stack += 1
        self.err_info = n_cav
        return n_border

    cdef int insert(self, double x, double y, int start) noexcept nogil:
        cdef int r
        if not (isfinite(x) and isfinite(y)):
            return INSERT_OUTSIDE
        if self.reserve_vertices(self.nv + 1) != 0:
            return INSERT_NO_MEMORY
        self.xy[2 * self.nv] = x
        self.xy[2 * self.nv + 1] = y
        r = self.insert_vertex(self.nv, start)
        if r >= 0:
            self.nv += 1
        return r

    cdef int insert_vertex(self, int v, int start) noexcept nogil:
        """Insert vertex v, whose coordinates are already stored; returns v or an error code."""
        cdef int t, i, e, c, a, b, n_border, n_cav, T, T2, inf_slot, bad, attempts
        cdef int* info
        cdef double x = self.xy[2 * v], y = self.xy[2 * v + 1]
        t = self.locate(x, y, start)
        if self.dup_vertex >= 0:
            return INSERT_DUPLICATE
        # On a boundary first: the walk may reach such a point from the outside as well.
        if not self.is_ghost(t):
            for i in range(3):
                if self.tc[3 * t + i] != 0:
                    a = self.tv[3 * t + nxt(i)]
                    b = self.tv[3 * t + prv(i)]
                    if self.orient_p(a, b, x, y) == 0.0:
                        return INSERT_ON_CONSTRAINT
        if self.tf[t] & T_OUTSIDE:
            return INSERT_OUTSIDE
        if self.tf[t] & T_PROTECTED:
            return INSERT_BLOCKED
        attempts = 0
        while True:
            # Stamps: epoch = in cavity, epoch + 1 = excluded. Advance by two per attempt round.
            if attempts == 0:
                self.epoch += 2
                if self.epoch >= 4000000000U:
                    memset(self.tmark, 0, self.nt_cap * sizeof(unsigned int))
                    self.epoch = 2
            n_border = self.grow_cavity(t, x, y)
            if n_border < 0:
                return INSERT_NO_MEMORY
            n_cav = self.err_info
            bad = -1
            for i in range(n_border):
                e = self.border[i]
                c = e // 3
                a = self.tv[3 * c + nxt(e % 3)]
                b = self.tv[3 * c + prv(e % 3)]
                if a != INF and b != INF and self.orient_p(a, b, x, y) <= 0.0:
                    bad = c
                    break
            if bad < 0:
                break
            if bad == t:
                return INSERT_BLOCKED
            # Constraints or protected cells cut the cavity so that it is not star-shaped from
            # the point: keep the offending triangle out and grow again. Clear the cavity stamps.
            for i in range(n_cav):
                if self.tmark[self.cavity[i]] == self.epoch:
                    self.tmark[self.cavity[i]] = 0
            self.tmark[bad] = self.epoch + 1
            attempts += 1
            if attempts > n_cav + 8:
                return INSERT_BLOCKED
        # Everything is checked: from here on the insertion cannot fail except for memory.
        if self.reserve_triangles(self.nt + n_border) != 0:
            return INSERT_NO_MEMORY
        if self.reserve_int(&self.queue, &self.queue_cap, 4 * n_border) != 0:
            return INSERT_NO_MEMORY
        if self.reserve_int(&self.free_slots, &self.free_cap, self.n_free + n_cav) != 0:
            return INSERT_NO_MEMORY
        info = self.queue
        for i in range(n_border):
            e = self.border[i]
            c = e // 3
            info[4 * i] = self.tv[3 * c + nxt(e % 3)]
            info[4 * i + 1] = self.tv[3 * c + prv(e % 3)]
            info[4 * i + 2] = self.tn[e]
            info[4 * i + 3] = self.tc[e]
        for i in range(n_cav):
            self.free_triangle(self.cavity[i])
        inf_slot = -1
        for i in range(n_border):
            T = self.new_triangle()
            a = info[4 * i]
            b = info[4 * i + 1]
            self.tv[3 * T] = a
            self.tv[3 * T + 1] = b
            self.tv[3 * T + 2] = v
            e = info[4 * i + 2]
            self.tn[3 * T + 2] = e
            self.tn[e] = 3 * T + 2
            self.tc[3 * T + 2] = info[4 * i + 3]
            if a == INF:
                inf_slot = T
            else:
                self.vscratch[a] = T
                self.vtri[a] = T
            info[4 * i] = T
        for i in range(n_border):
            T = info[4 * i]
            b = self.tv[3 * T + 1]
            T2 = inf_slot if b == INF else self.vscratch[b]
            self.tn[3 * T] = 3 * T2 + 1
            self.tn[3 * T2 + 1] = 3 * T
            if b != INF and self.tv[3 * T] != INF:
                self.last_tri = T
        self.vtri[v] = self.last_tri
        return v

    # ------------------------------------------------------------------ edges and flips

    cdef int find_edge(self, int a, int b) noexcept nogil:
        """Edge code 3t+i of the edge from a to b (a, b in t's counter-clockwise order), or -1."""
        cdef int t0 = self.vtri[a], t = t0, k, guard = 0
        while True:
            k = 0 if self.tv[3 * t] == a else (1 if self.tv[3 * t + 1] == a else 2)
            if self.tv[3 * t + nxt(k)] == b:
                return 3 * t + prv(k)
            t = self.tn[3 * t + nxt(k)] // 3
            guard += 1
            if t == t0 or guard > self.nt:
                return -1

    cdef bint flippable(self, int t, int i) noexcept nogil:
        cdef int e = self.tn[3 * t + i], t2 = e // 3, j = e % 3
        cdef int p = self.tv[3 * t + i], a = self.tv[3 * t + nxt(i)], b = self.tv[3 * t + prv(i)]
        cdef int w = self.tv[3 * t2 + j]
        if p == INF or a == INF or b == INF or w == INF:
            return False
        return self.orient_v(p, a, w) > 0.0 and self.orient_v(p, w, b) > 0.0

    cdef int flip(self, int t, int i) noexcept nogil:
        """Flip the edge opposite vertex i of t; t becomes (p, a, w), its neighbour (p, w, b)."""
        cdef int e = self.tn[3 * t + i], t2 = e // 3, j = e % 3
        cdef int p = self.tv[3 * t + i], a = self.tv[3 * t + nxt(i)], b = self.tv[3 * t + prv(i)]
        cdef int w = self.tv[3 * t2 + j]
        cdef int n_bp = self.tn[3 * t + nxt(i)], c_bp = self.tc[3 * t + nxt(i)]
        cdef int n_pa = self.tn[3 * t + prv(i)], c_pa = self.tc[3 * t + prv(i)]
        cdef int n_aw = self.tn[3 * t2 + nxt(j)], c_aw = self.tc[3 * t2 + nxt(j)]
        cdef int n_wb = self.tn[3 * t2 + prv(j)], c_wb = self.tc[3 * t2 + prv(j)]
        # t = (p, a, w): edge 0 a->w, edge 1 w->p (shared), edge 2 p->a
        self.tv[3 * t] = p
        self.tv[3 * t + 1] = a
        self.tv[3 * t + 2] = w
        self.tn[3 * t] = n_aw
        self.tc[3 * t] = c_aw
        self.tn[n_aw] = 3 * t
        self.tn[3 * t + 1] = 3 * t2 + 2
        self.tc[3 * t + 1] = 0
        self.tn[3 * t + 2] = n_pa
        self.tc[3 * t + 2] = c_pa
        self.tn[n_pa] = 3 * t + 2
        # t2 = (p, w, b): edge 0 w->b, edge 1 b->p, edge 2 p->w (shared)
        self.tv[3 * t2] = p
        self.tv[3 * t2 + 1] = w
        self.tv[3 * t2 + 2] = b
        self.tn[3 * t2] = n_wb
        self.tc[3 * t2] = c_wb
        self.tn[n_wb] = 3 * t2
        self.tn[3 * t2 + 1] = n_bp
        self.tc[3 * t2 + 1] = c_bp
        self.tn[n_bp] = 3 * t2 + 1
        self.tn[3 * t2 + 2] = 3 * t + 1
        self.tc[3 * t2 + 2] = 0
        if p != INF:
            self.vtri[p] = t
        if a != INF:
            self.vtri[a] = t
        if w != INF:
            self.vtri[w] = t
        if b != INF:
            self.vtri[b] = t2
        return t2

    cdef bint locally_delaunay(self, int t, int i) noexcept nogil:
        cdef int e = self.tn[3 * t + i], t2 = e // 3
        cdef int a = self.tv[3 * t], b = self.tv[3 * t + 1], c = self.tv[3 * t + 2]
        cdef int w = self.tv[3 * t2 + e % 3]
        if self.tc[3 * t + i] != 0:
            return True
        if (self.tf[t] | self.tf[t2]) & (T_PROTECTED | T_OUTSIDE):
            return True
        if self.is_ghost(t) or self.is_ghost(t2):
            return True
        return incircle(self.xy[2 * a], self.xy[2 * a + 1], self.xy[2 * b], self.xy[2 * b + 1],
                        self.xy[2 * c], self.xy[2 * c + 1],
                        self.xy[2 * w], self.xy[2 * w + 1]) <= 0.0

    cdef int flip_and_queue(self, int t, int i, int n) noexcept nogil:
        """Flip edge i of t and push the four outer edges of its quad onto queue[n:n + 4];
        the new queue length, or -1 when the queue cannot grow (the flip is made)."""
        cdef int t2 = self.flip(t, i)
        if self.reserve_int(&self.queue, &self.queue_cap, n + 4) != 0:
            return -1
        self.queue[n] = 3 * t
        self.queue[n + 1] = 3 * t + 2
        self.queue[n + 2] = 3 * t2
        self.queue[n + 3] = 3 * t2 + 1
        return n + 4

    cdef void legalize(self, int n_edges, double max_angle=4.0) noexcept nogil:
        """Lawson flips from the edge codes in queue[0:n_edges] until all are locally Delaunay,
        leaving out a flip that would make a triangle with an angle above ``max_angle``
        (radians; the default, above pi, leaves out none) where the pair had none as large."""
        cdef int n = n_edges, e, t, i, guard = 0
        cdef bint limited = max_angle < M_PI
        while n > 0:
            n -= 1
            e = self.queue[n]
            t = e // 3
            i = e % 3
            if self.tf[t] & T_DEAD:
                continue
            if self.locally_delaunay(t, i) or not self.flippable(t, i):
                continue
            if limited and _flip_makes_obtuse(self.xy, self.tv[e], self.tv[3 * t + nxt(i)],
                                              self.tv[3 * t + prv(i)], self.tv[self.tn[e]],
                                              max_angle):
                continue
            guard += 1
            if guard > 64 * (self.nt + 16):
                return
            n = self.flip_and_queue(t, i, n)
            if n < 0:
                return

    cdef int insert_segment(self, int a, int b, int cid) noexcept nogil:
        cdef int e, t0, t, k, c, d, n, y, guard, n_cross = 0, n_new, head, j, tt, i
        cdef int x2, y2, tries
        cdef double oc, od, oy
        e = self.find_edge(a, b)
        if e < 0:
            e = self.find_edge(b, a)
        if e >= 0:
            self.tc[e] = cid
            self.tc[self.tn[e]] = cid
            return SEGMENT_OK
        # Find the triangle of a's fan that the segment leaves a through.
        t0 = self.vtri[a]
        t = t0
        guard = 0
        while True:
            k = 0 if self.tv[3 * t] == a else (1 if self.tv[3 * t + 1] == a else 2)
            c = self.tv[3 * t + nxt(k)]
            d = self.tv[3 * t + prv(k)]
            if c != INF and d != INF:
                oc = self.orient_v(a, b, c)
                od = self.orient_v(a, b, d)
                if oc == 0.0 and self.strictly_between(a, b, self.xy[2 * c], self.xy[2 * c + 1]):
                    self.err_info = c
                    return SEGMENT_TOUCHES
                if od == 0.0 and self.strictly_between(a, b, self.xy[2 * d], self.xy[2 * d + 1]):
                    self.err_info = d
                    return SEGMENT_TOUCHES
                if oc < 0.0 and od > 0.0:
                    break
            t = self.tn[3 * t + nxt(k)] // 3
            guard += 1
            if t == t0 or guard > self.nt:
                return SEGMENT_STUCK
        # Walk to b, collecting the crossed edges as vertex pairs (c right of a->b, d left).
        while True:
            if self.tc[3 * t + k] != 0:
                self.err_info = self.tc[3 * t + k]
                return SEGMENT_CROSSES
            if self.tf[t] & T_PROTECTED:
                return SEGMENT_BLOCKED
            if self.reserve_int(&self.stack, &self.stack_cap, 2 * n_cross + 2) != 0:
                return SEGMENT_NO_MEMORY
            self.stack[2 * n_cross] = c
            self.stack[2 * n_cross + 1] = d
            n_cross += 1
            e = self.tn[3 * t + k]
            t = e // 3
            j = e % 3
            if self.tf[t] & T_PROTECTED:
                return SEGMENT_BLOCKED
            y = self.tv[3 * t + j]
            if y == b:
                break
            if y == INF:
                return SEGMENT_STUCK
            oy = self.orient_v(a, b, y)
            if oy == 0.0:
                self.err_info = y
                return SEGMENT_TOUCHES
            # t = (y, d, c) from j: y right of a->b replaces c, and the segment leaves across
            # edge (y, d), the one opposite c; y left replaces d, leaving across (c, y).
            if oy < 0.0:
                c = y
                k = prv(j)
            else:
                d = y
                k = nxt(j)
        # Sloan's recovery: flip crossing edges whose quad is convex, requeue the others.
        head = 0
        n_new = 0
        tries = 0
        while head < n_cross:
            c = self.stack[2 * head]
            d = self.stack[2 * head + 1]
            head += 1
            tries += 1
            if tries > 64 * (n_cross + 16) + 4096:
                return SEGMENT_STUCK
            e = self.find_edge(c, d)
            if e < 0:
                e = self.find_edge(d, c)
                if e < 0:
                    return SEGMENT_STUCK
            t = e // 3
            i = e % 3
            if not self.flippable(t, i):
                if self.reserve_int(&self.stack, &self.stack_cap, 2 * n_cross + 2) != 0:
                    return SEGMENT_NO_MEMORY
                self.stack[2 * n_cross] = c
                self.stack[2 * n_cross + 1] = d
                n_cross += 1
                continue
            tt = self.flip(t, i)
            # new diagonal: t = (p, a', w), shared edge is t's edge 1 (w -> p)
            x2 = self.tv[3 * t]
            y2 = self.tv[3 * t + 2]
            if (x2 != a and x2 != b and y2 != a and y2 != b and
                    self.orient_v(a, b, x2) * self.orient_v(a, b, y2) < 0.0):
                if self.reserve_int(&self.stack, &self.stack_cap, 2 * n_cross + 2) != 0:
                    return SEGMENT_NO_MEMORY
                self.stack[2 * n_cross] = x2
                self.stack[2 * n_cross + 1] = y2
                n_cross += 1
            else:
                if self.reserve_int(&self.cavity, &self.cavity_cap, 2 * n_new + 2) != 0:
                    return SEGMENT_NO_MEMORY
                self.cavity[2 * n_new] = x2
                self.cavity[2 * n_new + 1] = y2
                n_new += 1
        e = self.find_edge(a, b)
        if e < 0:
            e = self.find_edge(b, a)
            if e < 0:
                return SEGMENT_STUCK
        self.tc[e] = cid
        self.tc[self.tn[e]] = cid
        # Restore the constrained Delaunay property around the new edges.
        if self.reserve_int(&self.queue, &self.queue_cap, n_new + 4) != 0:
            return SEGMENT_NO_MEMORY
        j = 0
        for i in range(n_new):
            e = self.find_edge(self.cavity[2 * i], self.cavity[2 * i + 1])
            if e >= 0:
                self.queue[j] = e
                j += 1
        self.legalize(j)
        return SEGMENT_OK

    # ------------------------------------------------------------------ removal

    cdef int vertex_degree(self, int v) noexcept nogil:
        cdef int t0 = self.vtri[v], t = t0, k, n = 0
        while True:
            k = 0 if self.tv[3 * t] == v else (1 if self.tv[3 * t + 1] == v else 2)
            n += 1
            t = self.tn[3 * t + nxt(k)] // 3
            if t == t0 or n > self.nt:
                return n

    cdef int remove_vertex(self, int v) noexcept nogil:
        """Remove an interior, unconstrained vertex whose fan is free; 0 on success, -1 if refused.

        Flips reduce its degree to three (flipping only edges whose quad is convex keeps the
        triangulation valid), the last three triangles merge, and Lawson flips restore Delaunay.
        """
        cdef int t0, t, k, deg, guard = 0, e, n0, n1, n2, c0, c1, c2, ta, tb, tcx
        cdef int r0, r1, r2, i, n_touched
        cdef bint done
        if v < 0 or v >= self.nv or self.vtri[v] < 0:
            return -1
        t0 = self.vtri[v]
        t = t0
        while True:
            if self.is_ghost(t) or (self.tf[t] & (T_PROTECTED | T_OUTSIDE | T_DEAD)):
                return -1
            k = 0 if self.tv[3 * t] == v else (1 if self.tv[3 * t + 1] == v else 2)
            if self.tc[3 * t + nxt(k)] != 0 or self.tc[3 * t + prv(k)] != 0:
                return -1
            t = self.tn[3 * t + nxt(k)] // 3
            guard += 1
            if t == t0:
                break
            if guard > self.nt:
                return -1
        deg = guard
        guard = 0
        n_touched = 0
        while deg > 3:
            guard += 1
            if guard > 4 * deg * deg + 64:
                self.relegalize_after_refusal(v, n_touched)
                return -1
            done = False
            t0 = self.vtri[v]
            t = t0
            while True:
                k = 0 if self.tv[3 * t] == v else (1 if self.tv[3 * t + 1] == v else 2)
                # the edge v -> tv[k+1] is edge prv(k) of t. With four neighbours and v exactly
                # on a diagonal of their quad, no flip is proper (each would leave v on the new
                # diagonal), but one that leaves the triangle of v flat takes v to degree 3,
                # and the merge below removes that triangle at once.
                if self.flippable(t, prv(k)) or (deg == 4 and self.flips_flat_onto(t, prv(k), v)):
                    # the flip's far triangle is the ear (r_i-1, r_i, r_i+1), now outside v's
                    # fan: its edges must be checked once v is gone
                    tb = self.flip(t, prv(k))
                    if self.reserve_int(&self.cavity, &self.cavity_cap, n_touched + 2) != 0:
                        return -1
                    self.cavity[n_touched] = t
                    self.cavity[n_touched + 1] = tb
                    n_touched += 2
                    done = True
                    break
                t = self.tn[3 * t + nxt(k)] // 3
                if t == t0:
                    break
            if not done:
                self.relegalize_after_refusal(v, n_touched)
                return -1
            deg -= 1
            # flip() moved vtri[v]; it still points at a live triangle around v
        # Merge the three triangles (v, r0, r1), (v, r1, r2), (v, r2, r0) into (r0, r1, r2).
        ta = self.vtri[v]
        k = 0 if self.tv[3 * ta] == v else (1 if self.tv[3 * ta + 1] == v else 2)
        r0 = self.tv[3 * ta + nxt(k)]
        r1 = self.tv[3 * ta + prv(k)]
        tb = self.tn[3 * ta + nxt(k)] // 3     # across v-r1... see fan order
        tcx = self.tn[3 * ta + prv(k)] // 3
        # ta = (v, r0, r1): outer edge r0->r1 is edge k. The neighbour across edge prv(k)
        # (v->r0) holds r2 too: it is (v, r2, r0). The one across nxt(k) (r1->v) is (v, r1, r2).
        e = 3 * tcx + (0 if self.tv[3 * tcx] == v else (1 if self.tv[3 * tcx + 1] == v else 2))
        r2 = self.tv[3 * tcx + nxt(e % 3)]
        n0 = self.tn[3 * ta + k]
        c0 = self.tc[3 * ta + k]
        e = 3 * tb + (0 if self.tv[3 * tb] == v else (1 if self.tv[3 * tb + 1] == v else 2))
        n1 = self.tn[e]        # edge opposite v in tb: r1 -> r2
        c1 = self.tc[e]
        e = 3 * tcx + (0 if self.tv[3 * tcx] == v else (1 if self.tv[3 * tcx + 1] == v else 2))
        n2 = self.tn[e]        # r2 -> r0
        c2 = self.tc[e]
        self.free_triangle(tb)
        self.free_triangle(tcx)
        self.tv[3 * ta] = r1
        self.tv[3 * ta + 1] = r2
        self.tv[3 * ta + 2] = r0
        # edge 0: r2 -> r0, edge 1: r0 -> r1, edge 2: r1 -> r2
        self.tn[3 * ta] = n2
        self.tc[3 * ta] = c2
        self.tn[n2] = 3 * ta
        self.tn[3 * ta + 1] = n0
        self.tc[3 * ta + 1] = c0
        self.tn[n0] = 3 * ta + 1
        self.tn[3 * ta + 2] = n1
        self.tc[3 * ta + 2] = c1
        self.tn[n1] = 3 * ta + 2
        self.vtri[r0] = ta
        self.vtri[r1] = ta
        self.vtri[r2] = ta
        self.vtri[v] = -1
        self.last_tri = ta
        # Lawson flips over every triangle the removal made: the merged one and the ears.
        if self.reserve_int(&self.queue, &self.queue_cap, 3 * n_touched + 3) != 0:
            return 0
        k = 0
        for i in range(n_touched):
            t = self.cavity[i]
            if not (self.tf[t] & T_DEAD):
                k = self.queue_edges(k, t)
        self.legalize(self.queue_edges(k, ta))
        return 0

    cdef bint flips_flat_onto(self, int t, int i, int v) noexcept nogil:
        """Whether flipping edge i of t (from v, ``tv[nxt(i)] == v``) gives a proper triangle
        and a flat one with v strictly inside its new edge: v on the far diagonal of the quad."""
        cdef int e = self.tn[3 * t + i], t2 = e // 3, j = e % 3
        cdef int p = self.tv[3 * t + i], b = self.tv[3 * t + prv(i)]
        cdef int w = self.tv[3 * t2 + j]
        if p == INF or b == INF or w == INF or self.tv[3 * t + nxt(i)] != v:
            return False
        return (self.orient_v(p, w, b) > 0.0 and self.orient_v(p, v, w) == 0.0
                and self.strictly_between(p, w, self.xy[2 * v], self.xy[2 * v + 1]))

    cdef int queue_edges(self, int k, int t) noexcept nogil:
        """Put t's three edges on the flip queue at k (room reserved); returns the next k."""
        self.queue[k] = 3 * t
        self.queue[k + 1] = 3 * t + 1
        self.queue[k + 2] = 3 * t + 2
        return k + 3

    cdef void relegalize_after_refusal(self, int v, int n_touched) noexcept nogil:
        """A removal refused after some of its flips: Lawson flips over the triangles they made
        and v's fan, so that the triangulation is Delaunay again (v stays)."""
        cdef int t0 = self.vtri[v], t, k = 0, i, guard = 0
        cdef int deg = self.vertex_degree(v)
        if self.reserve_int(&self.queue, &self.queue_cap, 3 * n_touched + 3 * deg + 3) != 0:
            return
        for i in range(n_touched):
            t = self.cavity[i]
            if not (self.tf[t] & T_DEAD):
                k = self.queue_edges(k, t)
        t = t0
        while True:
            k = self.queue_edges(k, t)
            i = 0 if self.tv[3 * t] == v else (1 if self.tv[3 * t + 1] == v else 2)
            t = self.tn[3 * t + nxt(i)] // 3
            guard += 1
            if t == t0 or guard >= deg:
                break
        self.legalize(k)

    # ------------------------------------------------------------------ Python API

    def insert_points(self, points, bint spatial_sort=True):
        """Insert points; returns, for each input point, its vertex id (or the duplicate's).

        Parameters
        ----------
        points : (N, 2) array_like of float
            Coordinates; must be finite.
        spatial_sort : bool
            Insert in a biased randomised order (:func:`brio_order`: random rounds, each along
            a Hilbert curve), which keeps both the walks and the cavities short whatever the
            input, long exactly collinear runs included; the returned ids refer to input order.
        """
        arr = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        cdef const double[:, ::1] pts = arr
        cdef Py_ssize_t n = pts.shape[0], i
        cdef cnp.ndarray[cnp.int64_t, ndim=1] order
        cdef cnp.ndarray[cnp.int64_t, ndim=1] ids = np.full(n, -1, dtype=np.int64)
        cdef int r, hint = -1, base
        cdef Py_ssize_t k
        if n == 0:
            return ids
        if not np.all(np.isfinite(arr)):
            raise TriangulationError("points must be finite")
        order = brio_order(arr) if spatial_sort else np.arange(n, dtype=np.int64)
        base = self.nv
        if self.reserve_vertices(base + n) != 0:
            raise MemoryError("triangulation kernel ran out of memory")
        for i in range(n):
            self.xy[2 * (base + i)] = pts[i, 0]
            self.xy[2 * (base + i) + 1] = pts[i, 1]
            self.vtri[base + i] = -1
        self.nv = base + n
        i = 0
        if self.n_live == 0:
            i = self._bootstrap(base, order, ids)
        with nogil:
            while i < n:
                k = order[i]
                if ids[k] < 0:
                    r = self.insert_vertex(base + k, hint)
                    if r >= 0:
                        ids[k] = r
                        hint = self.vtri[r]
                    elif r == INSERT_DUPLICATE:
                        ids[k] = self.dup_vertex
                    elif r == INSERT_NO_MEMORY:
                        break
                    else:
                        ids[k] = r - 10
                i += 1
        if i < n:
            raise MemoryError("triangulation kernel ran out of memory")
        bad = np.flatnonzero(ids < -1)
        if bad.size:
            k = int(bad[0])
            raise TriangulationError(
                f"point {k} ({pts[k, 0]!r}, {pts[k, 1]!r}) could not be inserted "
                f"({_insert_reason(int(ids[k]) + 10)})")
        return ids

    cdef Py_ssize_t _bootstrap(self, int base, long long[:] order, long long[:] ids) except -1:
        """First real triangle and its three ghosts, from the first non-collinear points."""
        cdef Py_ssize_t n = order.shape[0], i, i0 = order[0], i1 = -1, i2 = -1
        cdef int a, b, c, T, g, k, m, q, p
        cdef int tris[4]
        cdef double* xy = self.xy
        for i in range(1, n):
            k = base + order[i]
            if xy[2 * k] != xy[2 * (base + i0)] or xy[2 * k + 1] != xy[2 * (base + i0) + 1]:
                i1 = order[i]
                break
        if i1 >= 0:
            for i in range(1, n):
                if self.orient_v(base + i0, base + i1, base + order[i]) != 0.0:
                    i2 = order[i]
                    break
        if i2 < 0:
            raise TriangulationError("all points are collinear: no triangulation exists")
        if self.reserve_triangles(4) != 0:
            raise MemoryError()
        a, b, c = base + i0, base + i1, base + i2
        ids[i0] = a
        ids[i1] = b
        ids[i2] = c
        if self.orient_v(a, b, c) < 0.0:
            b, c = c, b
        T = self.new_triangle()
        self.tv[3 * T] = a
        self.tv[3 * T + 1] = b
        self.tv[3 * T + 2] = c
        tris[0] = T
        for k, (p, q) in enumerate(((c, b), (a, c), (b, a))):
            g = self.new_triangle()
            self.tv[3 * g] = p
            self.tv[3 * g + 1] = q
            self.tv[3 * g + 2] = INF
            tris[k + 1] = g
        # link every edge with its reversed twin
        for k in range(4):
            for m in range(3):
                for g in range(4):
                    if g == k:
                        continue
                    for q in range(3):
                        if (self.tv[3 * tris[g] + nxt(q)] == self.tv[3 * tris[k] + prv(m)] and
                                self.tv[3 * tris[g] + prv(q)] == self.tv[3 * tris[k] + nxt(m)]):
                            self.tn[3 * tris[k] + m] = 3 * tris[g] + q
        self.vtri[a] = T
        self.vtri[b] = T
        self.vtri[c] = T
        self.last_tri = T
        return 0

    def insert_segments(self, segments, curve_ids):
        """Recover constrained segments between existing vertices (no Steiner points).

        Parameters
        ----------
        segments : (S, 2) array_like of int
            Vertex ids.
        curve_ids : (S,) array_like of int
            Non-negative curve id of each segment, stored on its edge.

        Raises
        ------
        TriangulationError
            With attributes ``segment`` (index), ``reason`` (``"crosses"``, ``"touches"``,
            ``"blocked"``, ``"stuck"``) and ``other`` (the crossed curve id or the vertex touched).
        """
        cdef const cnp.int64_t[:, ::1] segs = np.ascontiguousarray(segments, dtype=np.int64).reshape(-1, 2)
        cdef const cnp.int64_t[::1] cids = np.ascontiguousarray(curve_ids, dtype=np.int64).reshape(-1)
        cdef Py_ssize_t s
        cdef int r = 0
        if segs.shape[0] != cids.shape[0]:
            raise ValueError("segments and curve_ids differ in length")
        for s in range(segs.shape[0]):
            if not (0 <= segs[s, 0] < self.nv and 0 <= segs[s, 1] < self.nv) or segs[s, 0] == segs[s, 1]:
                raise ValueError(f"segment {s} has invalid vertex ids {segs[s, 0]}, {segs[s, 1]}")
            # a removed vertex, or the slot of a duplicate point, is in no triangle
            if self.vtri[segs[s, 0]] < 0 or self.vtri[segs[s, 1]] < 0:
                raise ValueError(f"segment {s} ({segs[s, 0]}-{segs[s, 1]}) ends at a vertex that "
                                 "is not in the triangulation (removed, or a duplicate's slot)")
            with nogil:
                r = self.insert_segment(<int>segs[s, 0], <int>segs[s, 1], <int>cids[s] + 1)
            if r != SEGMENT_OK:
                reason = {SEGMENT_CROSSES: "crosses", SEGMENT_TOUCHES: "touches",
                          SEGMENT_BLOCKED: "blocked", SEGMENT_NO_MEMORY: "memory"}.get(r, "stuck")
                other = self.err_info - 1 if r == SEGMENT_CROSSES else self.err_info
                err = TriangulationError(
                    f"segment {s} ({segs[s, 0]}-{segs[s, 1]}) {reason} "
                    + (f"curve {other}" if r == SEGMENT_CROSSES else f"vertex {other}"))
                err.segment = int(s)
                err.reason = reason
                err.other = int(other)
                raise err

    def classify(self, loop_curves=None):
        """Flag triangles outside the fluid by even-odd nesting of the constrained loops.

        Parameters
        ----------
        loop_curves : sequence of bool, optional
            ``loop_curves[cid]`` is True when crossing an edge of curve ``cid`` enters or leaves the
            fluid; False for curves inside the fluid (wakes). Default: every constrained edge.
        """
        cdef cnp.ndarray[cnp.uint8_t, ndim=1] toggles
        cdef int n_curves, t, i, e, n, head = 0, tail = 0, c
        cdef unsigned char parity
        cdef unsigned char* par
        n_curves = 0
        for t in range(self.nt):
            if not (self.tf[t] & T_DEAD):
                for i in range(3):
                    n_curves = max(n_curves, self.tc[3 * t + i])
        toggles = np.ones(n_curves + 1, dtype=np.uint8)
        toggles[0] = 0
        if loop_curves is not None:
            lc = np.asarray(loop_curves, dtype=bool)
            for c in range(1, n_curves + 1):
                toggles[c] = 1 if (c - 1 < lc.shape[0] and lc[c - 1]) else 0
        par = <unsigned char*>malloc(self.nt * sizeof(unsigned char) + 1)
        if par == NULL or self.reserve_int(&self.stack, &self.stack_cap, self.nt + 1) != 0:
            free(par)
            raise MemoryError()
        memset(par, 255, self.nt)
        for t in range(self.nt):
            if not (self.tf[t] & T_DEAD) and self.is_ghost(t):
                par[t] = 0
                self.stack[tail] = t
                tail += 1
        while head < tail:
            t = self.stack[head]
            head += 1
            for i in range(3):
                e = 3 * t + i
                n = self.tn[e] // 3
                if par[n] != 255:
                    continue
                par[n] = par[t] ^ toggles[self.tc[e]]
                self.stack[tail] = n
                tail += 1
        for t in range(self.nt):
            if not (self.tf[t] & T_DEAD):
                if par[t] == 0 or par[t] == 255:
                    self.tf[t] |= T_OUTSIDE
                else:
                    self.tf[t] &= ~T_OUTSIDE
        free(par)
        self.classified = True
        # a live triangle inside the fluid to start walks from
        for t in range(self.nt):
            if not (self.tf[t] & (T_DEAD | T_OUTSIDE)):
                self.last_tri = t
                break

    def insert_each(self, points):
        """Insert points one by one, in the given order, each walk starting where the last ended.

        Returns, per point, its new vertex id or a negative ``InsertResult`` code; nothing is
        stored for a refused point. For rows of nodes along a front, where the order is already
        local and refusals are part of the method.
        """
        cdef const double[:, ::1] pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.empty(pts.shape[0], dtype=np.int64)
        cdef cnp.int64_t[::1] o = out
        cdef Py_ssize_t i
        cdef int r = 0, hint = self.last_tri
        if self.n_live == 0:
            raise TriangulationError("insert_points must create the triangulation first")
        with nogil:
            for i in range(pts.shape[0]):
                r = self.insert(pts[i, 0], pts[i, 1], hint)
                o[i] = r
                if r >= 0:
                    hint = self.vtri[r]
                elif r == INSERT_NO_MEMORY:
                    break
        if r == INSERT_NO_MEMORY:
            raise MemoryError("triangulation kernel ran out of memory")
        return out

    def insert_point(self, double x, double y):
        """Insert one point; returns its vertex id, or a negative ``InsertResult`` code."""
        cdef int r
        if self.n_live == 0:
            raise TriangulationError("insert_points must create the triangulation first")
        with nogil:
            r = self.insert(x, y, self.last_tri)
        if r == INSERT_NO_MEMORY:
            raise MemoryError()
        return r

    def move_point(self, int v, double x, double y):
        """Move an interior unconstrained vertex to (x, y), keeping its id.

        The vertex is removed and inserted again at its new place; if the new place is refused
        (outside the fluid, on a boundary, in a protected cell, on another node), it goes back
        where it was. Returns True when the vertex moved.
        """
        cdef double ox, oy
        cdef int r
        if not (0 <= v < self.nv) or self.vtri[v] < 0:
            return False
        ox = self.xy[2 * v]
        oy = self.xy[2 * v + 1]
        hint = self.vtri[v]
        if self.remove_vertex(v) != 0:
            return False
        self.xy[2 * v] = x
        self.xy[2 * v + 1] = y
        r = self.insert_vertex(v, self.last_tri)
        if r >= 0:
            return True
        self.xy[2 * v] = ox
        self.xy[2 * v + 1] = oy
        r = self.insert_vertex(v, self.last_tri)
        if r < 0:
            raise TriangulationError(f"vertex {v} could not be put back after a refused move")
        return False

    def vertex_neighbours(self, int v):
        """The vertices joined to v by an edge, in counter-clockwise order (INF is -1)."""
        out = []
        cdef int t0, t, k, guard = 0
        if not (0 <= v < self.nv) or self.vtri[v] < 0:
            return np.empty(0, dtype=np.int64)
        t0 = self.vtri[v]
        t = t0
        while True:
            k = 0 if self.tv[3 * t] == v else (1 if self.tv[3 * t + 1] == v else 2)
            out.append(self.tv[3 * t + nxt(k)])
            t = self.tn[3 * t + nxt(k)] // 3
            guard += 1
            if t == t0 or guard > self.nt:
                break
        return np.array(out, dtype=np.int64)

    cdef double corner_cos(self, int t, int k) noexcept nogil:
        """Cosine of the angle of triangle slot t at its corner k."""
        cdef int a = self.tv[3 * t + k], b = self.tv[3 * t + nxt(k)], c = self.tv[3 * t + prv(k)]
        cdef double ux = self.xy[2 * b] - self.xy[2 * a], uy = self.xy[2 * b + 1] - self.xy[2 * a + 1]
        cdef double wx = self.xy[2 * c] - self.xy[2 * a], wy = self.xy[2 * c + 1] - self.xy[2 * a + 1]
        cdef double cos = (ux * wx + uy * wy) / sqrt((ux * ux + uy * uy) * (wx * wx + wy * wy))
        if cos > 1.0:
            return 1.0
        if cos < -1.0:
            return -1.0
        return cos

    cdef bint wider_than(self, int t, int k, double cos_limit) noexcept nogil:
        """Whether the angle of slot t at corner k exceeds the obtuse angle whose cosine is
        ``cos_limit`` (< 0), without a square root: what scanning a whole mesh needs."""
        cdef int a = self.tv[3 * t + k], b = self.tv[3 * t + nxt(k)], c = self.tv[3 * t + prv(k)]
        cdef double ux = self.xy[2 * b] - self.xy[2 * a], uy = self.xy[2 * b + 1] - self.xy[2 * a + 1]
        cdef double wx = self.xy[2 * c] - self.xy[2 * a], wy = self.xy[2 * c + 1] - self.xy[2 * a + 1]
        cdef double dot = ux * wx + uy * wy
        return dot < 0.0 and dot * dot > cos_limit * cos_limit * (ux * ux + uy * uy) * (wx * wx + wy * wy)

    cdef double corner_angle(self, int t, int k) noexcept nogil:
        """Angle (degrees) of triangle slot t at its corner k."""
        return acos(self.corner_cos(t, k)) * (180.0 / M_PI)

    cdef int closed_fan(self, int v, int* out, int cap) noexcept nogil:
        """Write the triangle slots around v into out; their count, or 0 where v touches the
        hull (a ghost triangle) or has fewer than three, or -1 where cap is too small."""
        cdef int t0, t, k, n = 0
        if not (0 <= v < self.nv) or self.vtri[v] < 0:
            return 0
        t0 = self.vtri[v]
        t = t0
        while True:
            if self.is_ghost(t):
                return 0
            if n == cap:
                return -1
            out[n] = t
            n += 1
            k = 0 if self.tv[3 * t] == v else (1 if self.tv[3 * t + 1] == v else 2)
            t = self.tn[3 * t + nxt(k)] // 3
            if t == t0 or n > self.nt:
                break
        return n if n >= 3 else 0

    cdef int scratch_fan(self, int v, FanScratch* scratch) noexcept nogil:
        """:meth:`closed_fan` of v into ``scratch.fan``, grown as needed; the count, or -1
        out of memory."""
        cdef int n_fan
        while True:
            n_fan = self.closed_fan(v, scratch.fan, scratch.cap)
            if n_fan >= 0 or _grow_scratch(scratch) != 0:
                return n_fan

    cdef int region_excess(self, const int* verts, int n_verts, double limit,
                           FanScratch* scratch, double* excess, double* worst) noexcept nogil:
        """Add to ``excess`` the squared degrees by which each cell touching one of ``verts``
        (each cell once; a vertex on the hull adds none) has a largest angle above
        ``limit``, and raise ``worst`` to the largest angle of those cells; returns how many
        cells that is, or -1 out of memory."""
        cdef int n_cells = 0, n_fan, i, j, k, t, r
        cdef double largest, angle
        cdef bint seen
        for r in range(n_verts):
            n_fan = self.scratch_fan(verts[r], scratch)
            if n_fan < 0:
                return -1
            for i in range(n_fan):
                t = scratch.fan[i]
                seen = False
                for j in range(n_cells):
                    if scratch.cells[j] == t:
                        seen = True
                        break
                if seen:
                    continue
                if n_cells == scratch.cap and _grow_scratch(scratch) != 0:
                    return -1
                scratch.cells[n_cells] = t
                n_cells += 1
                largest = self.corner_angle(t, 0)
                for k in range(1, 3):
                    angle = self.corner_angle(t, k)
                    if angle > largest:
                        largest = angle
                if largest > limit:
                    excess[0] += (largest - limit) * (largest - limit)
                if largest > worst[0]:
                    worst[0] = largest
        return n_cells

    cdef int ring_of(self, int v, FanScratch* scratch) noexcept nogil:
        """Write v's neighbours, counter-clockwise, into ``scratch.ring``; their count (0 on
        the hull or below three), or -1 out of memory."""
        cdef int n_fan = self.scratch_fan(v, scratch), i, t, k
        for i in range(n_fan):
            t = scratch.fan[i]
            k = 0 if self.tv[3 * t] == v else (1 if self.tv[3 * t + 1] == v else 2)
            scratch.ring[i] = self.tv[3 * t + nxt(k)]
        return n_fan

    def star_excess(self, int v, vertices, double limit):
        """How far the cells around ``vertices`` exceed ``limit``, and the smallest angle
        around ``v``: what a node move is judged by (``frontal._relief``).

        Returns ``(worst, excess, smallest)``: the largest angle of the cells touching one of
        ``vertices`` (each cell once; a vertex on the hull adds none), the sum of squares of
        the degrees by which their largest angles exceed ``limit``, and the smallest angle of
        ``v``'s own cells; ``(inf, inf, 0.0)`` when either set of cells is empty.
        """
        cdef const cnp.int64_t[::1] ids = np.ascontiguousarray(vertices, dtype=np.int64).reshape(-1)
        cdef FanScratch scratch
        cdef int n_cells, n_fan, i, k
        cdef double excess = 0.0, worst = 0.0, smallest = 360.0, angle
        cdef Py_ssize_t r
        cdef int* verts = <int*>malloc(max(ids.shape[0], 1) * sizeof(int))
        if verts == NULL or _init_scratch(&scratch) != 0:
            free(verts)
            raise MemoryError()
        try:
            for r in range(ids.shape[0]):
                verts[r] = <int>ids[r]
            n_cells = self.region_excess(verts, <int>ids.shape[0], limit, &scratch, &excess,
                                         &worst)
            n_fan = self.scratch_fan(v, &scratch) if n_cells >= 0 else -1
            if n_fan < 0:
                raise MemoryError()
            if n_cells == 0 or n_fan == 0:
                return float("inf"), float("inf"), 0.0
            for i in range(n_fan):
                for k in range(3):
                    angle = self.corner_angle(scratch.fan[i], k)
                    if angle < smallest:
                        smallest = angle
            return worst, excess, smallest
        finally:
            free(verts)
            _free_scratch(&scratch)

    cdef void fan_quality(self, const int* fan, int n_fan, double cos_limit, double* excess,
                          double* widest_cos, double* lowest_cos) noexcept nogil:
        """How far the cells ``fan[:n_fan]`` open beyond the angle whose cosine is
        ``cos_limit``: the sum of squares of (``cos_limit`` - the cosine of each cell's largest
        angle) where positive, and the largest and smallest cosines among all their angles
        (those of the smallest and the largest angle). Cosines, not angles: a smoothing sweep
        judges every node, and an arc cosine costs more than the rest of the judging."""
        cdef int i, k, t
        cdef double lowest, c
        excess[0] = 0.0
        widest_cos[0] = -1.0
        lowest_cos[0] = 1.0
        for i in range(n_fan):
            t = fan[i]
            lowest = 1.0
            for k in range(3):
                c = self.corner_cos(t, k)
                if c < lowest:
                    lowest = c
                if c > widest_cos[0]:
                    widest_cos[0] = c
            if lowest < cos_limit:
                excess[0] += (cos_limit - lowest) * (cos_limit - lowest)
            if lowest < lowest_cos[0]:
                lowest_cos[0] = lowest

    def smooth_nodes(self, int first_free, int sweeps, double limit=90.0,
                     double min_angle_kept=20.0, double worst_kept=100.0):
        """Move interior nodes to the centroid of their neighbours where that makes their
        cells better; returns the number of moves.

        Each sweep visits the vertices from ``first_free`` on that are corners of a cell with
        an angle above ``limit`` (before the first sweep). A vertex moves only if one of its
        cells still has such an angle, if it is unconstrained and its cells
        are in the fluid and unprotected; only to where all its cells keep their orientation
        (exact test), and only if its cells' opening beyond ``limit`` drops (see
        :meth:`fan_quality`) without their smallest angle going below ``min_angle_kept`` (or
        below what it was) nor their largest above ``worst_kept`` (or above what it was: a
        flat cell a long boundary face forces, its apex placed by the relief, stays as good).

        The edges stay as they are: no flips follow a move. Flipping back to Delaunay flipped
        the reopened wedges at a layer's edge too, and made worse cells there than any move
        (naca0018 at AR 1000: 120 -> 130 degrees); without flips every cell that changes is
        one the move was judged on. The triangulation is then no longer Delaunay (the mesh
        needs no more: it is made). Unlike :meth:`move_point` (a removal and a new insertion),
        a move costs a walk around the vertex.
        """
        cdef FanScratch scratch
        cdef int sweep, v, n_ring, i, k, t, a, b, moved = 0, c, n_candidates = 0, j
        cdef double x, y, ox, oy, before, before_cos, after, after_cos, before_low, after_low
        cdef unsigned char* seen = NULL
        cdef int* candidates = NULL
        cdef double cos_worst = cos(worst_kept * M_PI / 180.0)
        cdef double cos_limit = cos(limit * M_PI / 180.0)
        cdef double cos_kept = cos(min_angle_kept * M_PI / 180.0)
        cdef bint free_node
        if not 60.0 <= limit < 180.0:
            raise ValueError("limit must be from 60 to 180 degrees")
        if sweeps <= 0 or first_free >= self.nv:
            return 0
        if _init_scratch(&scratch) != 0:
            raise MemoryError()
        seen = <unsigned char*>calloc(self.nv, 1)
        candidates = <int*>malloc(self.nv * sizeof(int))
        if seen == NULL or candidates == NULL:
            free(seen)
            free(candidates)
            _free_scratch(&scratch)
            raise MemoryError()
        try:
            with nogil:
                # Only the corners of cells above the limit can gain: one pass over the
                # cells finds them (a dot product a corner), in cell order. Protected wedges
                # (right-angled, give or take a rounding) nominate none: none of their
                # corners may move.
                for t in range(self.nt):
                    if (self.tf[t] & (T_DEAD | T_OUTSIDE | T_PROTECTED)) or self.is_ghost(t):
                        continue
                    for k in range(3):
                        if self.wider_than(t, k, cos_limit):
                            for j in range(3):
                                c = self.tv[3 * t + j]
                                if c >= first_free and not seen[c]:
                                    seen[c] = 1
                                    candidates[n_candidates] = c
                                    n_candidates += 1
                            break
                for sweep in range(sweeps):
                    for j in range(n_candidates):
                        v = candidates[j]
                        if self.vtri[v] < 0:
                            continue
                        n_ring = self.ring_of(v, &scratch)
                        if n_ring < 0:
                            break
                        if n_ring < 3:
                            continue
                        free_node = True
                        x = 0.0
                        y = 0.0
                        for i in range(n_ring):
                            t = scratch.fan[i]
                            k = 0 if self.tv[3 * t] == v else (1 if self.tv[3 * t + 1] == v else 2)
                            if (self.tf[t] & (T_PROTECTED | T_OUTSIDE)) or \
                                    self.tc[3 * t + nxt(k)] != 0 or self.tc[3 * t + prv(k)] != 0:
                                free_node = False
                                break
                            x += self.xy[2 * scratch.ring[i]]
                            y += self.xy[2 * scratch.ring[i] + 1]
                        if not free_node:
                            continue
                        self.fan_quality(scratch.fan, n_ring, cos_limit, &before, &before_cos,
                                         &before_low)
                        if before == 0.0:
                            continue
                        x /= n_ring
                        y /= n_ring
                        # Every cell (v, a, b) must keep the new place on the left of a -> b.
                        for i in range(n_ring):
                            t = scratch.fan[i]
                            k = 0 if self.tv[3 * t] == v else (1 if self.tv[3 * t + 1] == v else 2)
                            a = self.tv[3 * t + nxt(k)]
                            b = self.tv[3 * t + prv(k)]
                            if self.orient_p(a, b, x, y) <= 0.0:
                                free_node = False
                                break
                        if not free_node:
                            continue
                        ox = self.xy[2 * v]
                        oy = self.xy[2 * v + 1]
                        self.xy[2 * v] = x
                        self.xy[2 * v + 1] = y
                        # the same cells: a move flips no edge
                        self.fan_quality(scratch.fan, n_ring, cos_limit, &after, &after_cos,
                                         &after_low)
                        if not (after < before and after_cos <= max(before_cos, cos_kept)
                                and after_low >= min(before_low, cos_worst)):
                            self.xy[2 * v] = ox
                            self.xy[2 * v + 1] = oy
                            continue
                        moved += 1
            return moved
        finally:
            free(seen)
            free(candidates)
            _free_scratch(&scratch)

    def remove_flat_corners(self, double limit, int first_free, bint keep_worst=False,
                            double at_wedges_above=0.0):
        """Remove interior nodes at the corners of cells with an angle above ``limit`` where
        the cells left around their neighbours are better; returns how many were removed.

        The cells are taken worst first. A corner may go when the kernel may remove it (an
        unconstrained node, id ``first_free`` or above, whose cells are neither protected nor
        outside the fluid) and the squared excess over ``limit`` of the cells around its
        neighbours drops (with ``keep_worst``, and their largest angle does not grow);
        otherwise it is put back, with its id, where it was. With ``at_wedges_above`` (degrees,
        0: off), only cells above that angle whose wide corner is such a node (id
        ``first_free`` or above) and which have a corner of a protected triangle (a layer
        column's top) are taken; the excess is still measured over ``limit``.
        """
        cdef double cos_limit = cos(max(limit, at_wedges_above) * M_PI / 180.0)
        cdef bint at_wedges = at_wedges_above > 0.0
        cdef int t, k, a, b, c, v, n_ring, removed = 0
        cdef double before, after, worst_before, worst_after
        cdef FanScratch scratch
        cdef unsigned char[::1] at_wedge
        if not (90.0 <= limit < 180.0 and at_wedges_above < 180.0):
            raise ValueError("limit and at_wedges_above must be below 180 degrees, limit "
                             "from 90")
        if at_wedges:
            at_wedge = np.zeros(self.nv, dtype=np.uint8)
            for t in range(self.nt):
                if (self.tf[t] & T_PROTECTED) and not (self.tf[t] & T_DEAD):
                    for k in range(3):
                        if 0 <= self.tv[3 * t + k] < self.nv:
                            at_wedge[self.tv[3 * t + k]] = 1
        flagged = []
        for t in range(self.nt):
            if (self.tf[t] & (T_DEAD | T_OUTSIDE)) or self.is_ghost(t):
                continue
            for k in range(3):
                if self.wider_than(t, k, cos_limit):
                    if at_wedges and not (self.tv[3 * t + k] >= first_free
                                          and (at_wedge[self.tv[3 * t + nxt(k)]]
                                               or at_wedge[self.tv[3 * t + prv(k)]])):
                        break
                    flagged.append((-max(self.corner_angle(t, 0), self.corner_angle(t, 1),
                                         self.corner_angle(t, 2)), t, self.tv[3 * t],
                                    self.tv[3 * t + 1], self.tv[3 * t + 2]))
                    break
        if not flagged:
            return 0
        flagged.sort()
        if _init_scratch(&scratch) != 0:
            raise MemoryError()
        try:
            for _, t, a, b, c in flagged:
                if (self.tf[t] & T_DEAD) or self.tv[3 * t] != a or self.tv[3 * t + 1] != b \
                        or self.tv[3 * t + 2] != c:
                    continue  # an earlier removal re-made this cell
                for v in (a, b, c):
                    if v < first_free:
                        continue
                    n_ring = self.ring_of(v, &scratch)
                    if n_ring < 0:
                        raise MemoryError()
                    if n_ring == 0:
                        continue
                    scratch.ring[n_ring] = v
                    before = worst_before = 0.0
                    if self.region_excess(scratch.ring, n_ring + 1, limit, &scratch,
                                          &before, &worst_before) < 0:
                        raise MemoryError()
                    # (region_excess reuses the fan and cell buffers, never the ring)
                    if self.remove_vertex(v) != 0:
                        continue
                    after = worst_after = 0.0
                    if self.region_excess(scratch.ring, n_ring, limit, &scratch, &after,
                                          &worst_after) < 0:
                        raise MemoryError()
                    if after < before and not (keep_worst and worst_after > worst_before):
                        removed += 1
                        break
                    if self.insert_vertex(v, self.vtri[scratch.ring[0]]) != v:
                        raise TriangulationError(f"vertex {v} could not be put back after a "
                                                 "removal that did not help")
            return removed
        finally:
            _free_scratch(&scratch)

    def remove_point(self, int v):
        """Remove an interior unconstrained vertex; returns True when it was removed."""
        return self.remove_vertex(v) == 0

    def quad_triangles(self, quads):
        """For each quad (4 vertex ids), the triangles made only of its vertices.

        Returns an (Q, 2) array of triangle slot ids (-1 where fewer than two were found): the
        stretched wedges are such quads, split by one diagonal, that must be protected.
        """
        cdef const cnp.int64_t[:, ::1] q = np.ascontiguousarray(quads, dtype=np.int64).reshape(-1, 4)
        out = np.full((q.shape[0], 2), -1, dtype=np.int64)
        cdef cnp.int64_t[:, ::1] o = out
        cdef Py_ssize_t r
        cdef int k, v, t0, t, j, found, guard, a, b, c
        for r in range(q.shape[0]):
            found = 0
            for k in range(2):
                v = <int>q[r, k]
                if v < 0 or v >= self.nv or self.vtri[v] < 0:
                    continue
                t0 = self.vtri[v]
                t = t0
                guard = 0
                while found < 2:
                    a = self.tv[3 * t]
                    b = self.tv[3 * t + 1]
                    c = self.tv[3 * t + 2]
                    if (_in4(a, q, r) and _in4(b, q, r) and _in4(c, q, r)
                            and not (found == 1 and o[r, 0] == t)):
                        o[r, found] = t
                        found += 1
                    j = 0 if a == v else (1 if b == v else 2)
                    t = self.tn[3 * t + nxt(j)] // 3
                    guard += 1
                    if t == t0 or guard > self.nt:
                        break
        return out

    def slot_vertices(self, triangle_ids):
        """(n, 3) vertex ids of the given triangle slots."""
        cdef const cnp.int64_t[::1] ids = _slot_ids(self, triangle_ids)
        out = np.empty((ids.shape[0], 3), dtype=np.int64)
        cdef cnp.int64_t[:, ::1] o = out
        cdef Py_ssize_t k
        cdef long long t
        for k in range(ids.shape[0]):
            t = ids[k]
            o[k, 0] = self.tv[3 * t]
            o[k, 1] = self.tv[3 * t + 1]
            o[k, 2] = self.tv[3 * t + 2]
        return out

    def compacted(self, triangle_ids, int n_keep):
        """``(points, triangles)`` of the given slots, without the vertex ids no slot uses.

        Vertex ids below ``n_keep`` (the boundary nodes) are kept, used or not, and keep their
        ids; the others keep their order. One pass over the slots and one over the vertices:
        the NumPy form (scatter the used ids, prefix sum, gather every corner) took 30 ms of a
        mesh of a million triangles, most of it to drop the two removed wedge nodes it had.
        """
        cdef const cnp.int64_t[::1] ids = _slot_ids(self, triangle_ids)
        cdef Py_ssize_t k, n = ids.shape[0]
        cdef long long t
        cdef int i, v, m = 0
        renumber = np.zeros(self.nv, dtype=np.int64)
        cdef cnp.int64_t[::1] new_id = renumber
        for i in range(min(n_keep, self.nv)):
            new_id[i] = 1
        for k in range(n):
            t = ids[k]
            for i in range(3):
                v = self.tv[3 * t + i]
                if not (0 <= v < self.nv) or (self.tf[t] & T_DEAD):
                    raise ValueError(f"slot {t} is not a live finite triangle")
                new_id[v] = 1
        for v in range(self.nv):
            if new_id[v]:
                new_id[v] = m
                m += 1
            else:
                new_id[v] = -1
        points = np.empty((m, 2), dtype=np.float64)
        cdef double[:, ::1] p = points
        for v in range(self.nv):
            if new_id[v] >= 0:
                p[new_id[v], 0] = self.xy[2 * v]
                p[new_id[v], 1] = self.xy[2 * v + 1]
        triangles = np.empty((n, 3), dtype=np.int64)
        cdef cnp.int64_t[:, ::1] o = triangles
        for k in range(n):
            t = ids[k]
            o[k, 0] = new_id[self.tv[3 * t]]
            o[k, 1] = new_id[self.tv[3 * t + 1]]
            o[k, 2] = new_id[self.tv[3 * t + 2]]
        return points, triangles

    def reopen(self, triangles, double max_angle=180.0):
        """Unprotect the given triangle slots and flip their edges until locally Delaunay.

        Parameters
        ----------
        triangles : array_like of int
            Triangle slots.
        max_angle : float
            Degrees. A Delaunay flip that would make a triangle with a larger angle, where
            the pair of triangles had none as large, is left out (180: plain Delaunay
            flips). Leaving flips out still ends (each flip made lifts the sorted angles of
            its quad), and the cavities of later insertions are checked to be star-shaped
            anyway (protected triangles are not Delaunay either).
        """
        cdef const cnp.int64_t[::1] ids = np.ascontiguousarray(triangles,
                                                               dtype=np.int64).reshape(-1)
        cdef Py_ssize_t i
        cdef long long t
        cdef int k = 0
        cdef double limit = max_angle * M_PI / 180.0
        if self.reserve_int(&self.queue, &self.queue_cap, 3 * <int>ids.shape[0] + 4) != 0:
            raise MemoryError()
        for i in range(ids.shape[0]):
            t = ids[i]
            if 0 <= t < self.nt and not (self.tf[t] & T_DEAD):
                self.tf[t] &= ~T_PROTECTED
                k = self.queue_edges(k, t)
        with nogil:
            self.legalize(k, limit)

    def flip_ties(self, vertices, double tie_angle):
        """Flip the edges of the obtuse triangles around the given vertices whose quads are
        within ``tie_angle`` degrees of co-circular (the two angles facing the edge sum to
        within ``tie_angle`` of 180) where that lowers the quad's largest angle, and the edges
        those flips make; returns the number of flips.

        Delaunay all but ties there (either diagonal gives nearly the same smallest angle),
        and any re-triangulation (a node removed, moved or inserted nearby) may have broken
        the tie either way. Constrained edges, protected and outside triangles are left
        alone. Each flip lowers the larger of its quad's largest angles, so the flips end.
        Only obtuse triangles' edges are looked at first (a dot product each, where the tie
        test takes two arc tangents): a quad of two triangles up to 90 degrees has no
        largest angle worth lowering.
        """
        cdef const cnp.int64_t[::1] ids = np.ascontiguousarray(vertices,
                                                               dtype=np.int64).reshape(-1)
        cdef Py_ssize_t i
        cdef long long v
        cdef int k = 0, n, e, tt, j, t2, p, a, b, w, flips = 0, guard = 0, t0, deg, c
        cdef double tie = tie_angle * M_PI / 180.0
        cdef double before, after, facing
        if not tie > 0.0:
            return 0
        for i in range(ids.shape[0]):
            v = ids[i]
            if not (0 <= v < self.nv) or self.vtri[v] < 0 or self.tf[self.vtri[v]] & T_DEAD:
                continue
            deg = self.vertex_degree(<int>v)
            if self.reserve_int(&self.queue, &self.queue_cap, k + 3 * deg + 4) != 0:
                raise MemoryError()
            t0 = self.vtri[v]
            tt = t0
            for c in range(deg):
                if (not (self.tf[tt] & (T_PROTECTED | T_OUTSIDE))
                        and _is_obtuse(self.xy, self.tv[3 * tt], self.tv[3 * tt + 1],
                                       self.tv[3 * tt + 2])):
                    k = self.queue_edges(k, tt)
                j = 0 if self.tv[3 * tt] == v else (1 if self.tv[3 * tt + 1] == v else 2)
                tt = self.tn[3 * tt + nxt(j)] // 3
        n = k
        with nogil:
            while n > 0:
                n -= 1
                e = self.queue[n]
                tt = e // 3
                j = e % 3
                if self.tf[tt] & (T_DEAD | T_PROTECTED | T_OUTSIDE) or self.tc[e] != 0:
                    continue
                t2 = self.tn[e] // 3
                if (self.tf[t2] & (T_PROTECTED | T_OUTSIDE) or self.is_ghost(tt)
                        or self.is_ghost(t2) or not self.flippable(tt, j)):
                    continue
                p = self.tv[3 * tt + j]
                a = self.tv[3 * tt + nxt(j)]
                b = self.tv[3 * tt + prv(j)]
                w = self.tv[self.tn[e]]
                facing = _angle_at(self.xy, p, a, b) + _angle_at(self.xy, w, b, a)
                if fabs(facing - M_PI) >= tie:
                    continue
                before = max(_largest_angle(self.xy, p, a, b), _largest_angle(self.xy, w, b, a))
                after = max(_largest_angle(self.xy, p, a, w), _largest_angle(self.xy, p, w, b))
                if not after < before:
                    continue
                guard += 1
                if guard > 64 * (self.nt + 16):
                    break
                n = self.flip_and_queue(tt, j, n)
                flips += 1
                if n < 0:
                    break
        return flips

    def _set_protected(self, triangles, bint on):
        cdef const cnp.int64_t[::1] ids = np.ascontiguousarray(triangles,
                                                               dtype=np.int64).reshape(-1)
        cdef Py_ssize_t i
        cdef long long t
        for i in range(ids.shape[0]):
            t = ids[i]
            if 0 <= t < self.nt and not (self.tf[t] & T_DEAD):
                if on:
                    self.tf[t] |= T_PROTECTED
                else:
                    self.tf[t] &= ~T_PROTECTED

    def unprotect(self, triangles):
        """Clear the protected flag of the given triangle slots."""
        self._set_protected(triangles, False)

    def protect(self, triangles):
        """Mark triangles (ids from :meth:`triangle_ids`) as protected."""
        self._set_protected(triangles, True)

    @property
    def n_vertices(self):
        return self.nv

    def points(self):
        """(nv, 2) copy of the vertex coordinates, in vertex id order."""
        out = np.empty((self.nv, 2), dtype=np.float64)
        cdef double[:, ::1] o = out
        cdef int i
        for i in range(self.nv):
            o[i, 0] = self.xy[2 * i]
            o[i, 1] = self.xy[2 * i + 1]
        return out

    def triangle_ids(self, bint include_outside=False):
        """Slot ids of the live finite triangles (inside the fluid only, unless asked)."""
        cdef int t, m = 0
        out = np.empty(self.n_live, dtype=np.int64)
        cdef cnp.int64_t[::1] o = out
        cdef unsigned char skip = T_DEAD if include_outside else (T_DEAD | T_OUTSIDE)
        for t in range(self.nt):
            if not (self.tf[t] & skip) and not self.is_ghost(t):
                o[m] = t
                m += 1
        return out[:m].copy()

    def triangles(self, bint include_outside=False):
        """(M, 3) vertex ids of the live finite triangles, counter-clockwise."""
        ids = self.triangle_ids(include_outside)
        cdef cnp.int64_t[::1] tid = ids
        out = np.empty((ids.shape[0], 3), dtype=np.int64)
        cdef cnp.int64_t[:, ::1] o = out
        cdef Py_ssize_t m
        for m in range(ids.shape[0]):
            o[m, 0] = self.tv[3 * tid[m]]
            o[m, 1] = self.tv[3 * tid[m] + 1]
            o[m, 2] = self.tv[3 * tid[m] + 2]
        return out

    cdef double reach_from_edge(self, int code, double ox, double oy, double dx, double dy,
                                double max_length) noexcept nogil:
        """How far the ray from (ox, oy), a point of edge ``code``, in the unit direction
        (dx, dy) into that edge's triangle, runs through the triangulation before it meets a
        constrained edge or leaves the convex hull; at most ``max_length``.

        The walk crosses one triangle at a time, leaving each by the edge the ray meets first
        beyond the point where it came in, so every step goes further along the ray and the
        walk ends. Where no edge is further (a ray through a vertex, into a triangle beside
        the one it continues in) it stops there, which only ever understates the reach.
        """
        cdef int t = code // 3, entry = code % 3, k, best, a, b, e, steps = 0
        cdef int limit = MAX_WALK_FACTOR * self.nt + 64
        cdef double s_in = 0.0, best_s = 0.0, s, u, den, ex, ey, wx, wy
        while steps < limit:
            steps += 1
            if self.is_ghost(t):
                return min(s_in, max_length)
            best = -1
            for k in range(3):
                if k == entry:
                    continue
                a = self.tv[3 * t + nxt(k)]
                b = self.tv[3 * t + prv(k)]
                ex = self.xy[2 * b] - self.xy[2 * a]
                ey = self.xy[2 * b + 1] - self.xy[2 * a + 1]
                den = dx * ey - dy * ex
                if den == 0.0:
                    continue
                wx = self.xy[2 * a] - ox
                wy = self.xy[2 * a + 1] - oy
                s = (wx * ey - wy * ex) / den
                u = (wx * dy - wy * dx) / den
                if u < -1e-9 or u > 1.0 + 1e-9 or s <= s_in:
                    continue
                if best < 0 or s < best_s:
                    best, best_s = k, s
            if best < 0:
                return min(s_in, max_length)
            if best_s >= max_length:
                return max_length
            if self.tc[3 * t + best] != 0:
                return best_s
            e = self.tn[3 * t + best]
            t, entry, s_in = e // 3, e % 3, best_s
        return min(s_in, max_length)

    def ray_reach(self, faces, directions, max_lengths):
        """For each edge (a, b) and unit direction, the distance from the edge's midpoint along
        the direction, through the triangles on that side of it, to the first constrained edge
        (or the convex hull), at most the given maximum; NaN where (a, b) is not an edge.

        What a straight look off a boundary face sees: another body across a gap, the far
        side of a concave pocket, or nothing within ``max_lengths``.
        """
        cdef const cnp.int64_t[:, ::1] f = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 2)
        cdef const double[:, ::1] d = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 2)
        cdef const double[::1] m = np.ascontiguousarray(max_lengths, dtype=np.float64).reshape(-1)
        if d.shape[0] != f.shape[0] or m.shape[0] != f.shape[0]:
            raise ValueError("faces, directions and max_lengths must have one row per face")
        out = np.full(f.shape[0], np.nan)
        cdef double[::1] o = out
        cdef Py_ssize_t i
        cdef int a, b, code
        cdef double ox, oy
        for i in range(f.shape[0]):
            a, b = <int>f[i, 0], <int>f[i, 1]
            if not (0 <= a < self.nv and 0 <= b < self.nv) or a == b:
                continue
            ox = 0.5 * (self.xy[2 * a] + self.xy[2 * b])
            oy = 0.5 * (self.xy[2 * a + 1] + self.xy[2 * b + 1])
            # the triangle to the left of a -> b holds that edge counter-clockwise
            if (self.xy[2 * b] - self.xy[2 * a]) * d[i, 1] - \
                    (self.xy[2 * b + 1] - self.xy[2 * a + 1]) * d[i, 0] > 0.0:
                code = self.find_edge(a, b)
            else:
                code = self.find_edge(b, a)
            if code >= 0:
                o[i] = self.reach_from_edge(code, ox, oy, d[i, 0], d[i, 1], m[i])
        return out

    def constrained_edges(self):
        """(E, 3) array of (vertex a, vertex b, curve id) for every constrained edge, once."""
        rows = []
        cdef int t, i, a, b
        for t in range(self.nt):
            if self.tf[t] & T_DEAD:
                continue
            for i in range(3):
                if self.tc[3 * t + i] != 0:
                    a = self.tv[3 * t + nxt(i)]
                    b = self.tv[3 * t + prv(i)]
                    if a != INF and b != INF and a < b:
                        rows.append((a, b, self.tc[3 * t + i] - 1))
        return np.array(rows, dtype=np.int64).reshape(-1, 3)

    def flags(self, triangle_ids):
        """Per-triangle flag bits (2 protected, 4 outside) for the given slot ids."""
        cdef const cnp.int64_t[::1] ids = _slot_ids(self, triangle_ids)
        out = np.empty(ids.shape[0], dtype=np.uint8)
        cdef unsigned char[::1] o = out
        cdef Py_ssize_t k
        for k in range(ids.shape[0]):
            o[k] = self.tf[ids[k]]
        return out

    def check(self):
        """Verify the structure (neighbour symmetry, orientation, vertex fans); raise on error."""
        cdef int t, i, e, t2, a, b
        for t in range(self.nt):
            if self.tf[t] & T_DEAD:
                continue
            for i in range(3):
                e = self.tn[3 * t + i]
                t2 = e // 3
                if t2 < 0 or t2 >= self.nt or (self.tf[t2] & T_DEAD):
                    raise TriangulationError(f"triangle {t} edge {i}: dead neighbour {t2}")
                if self.tn[e] != 3 * t + i:
                    raise TriangulationError(f"triangle {t} edge {i}: asymmetric neighbour")
                a = self.tv[3 * t + nxt(i)]
                b = self.tv[3 * t + prv(i)]
                if self.tv[3 * t2 + nxt(e % 3)] != b or self.tv[3 * t2 + prv(e % 3)] != a:
                    raise TriangulationError(f"triangle {t} edge {i}: neighbour edge mismatch")
                if self.tc[3 * t + i] != self.tc[e]:
                    raise TriangulationError(f"triangle {t} edge {i}: constraint mismatch")
            if not self.is_ghost(t) and self.orient_v(self.tv[3 * t], self.tv[3 * t + 1], self.tv[3 * t + 2]) <= 0.0:
                raise TriangulationError(f"triangle {t} is not counter-clockwise")
        for a in range(self.nv):
            t = self.vtri[a]
            if t < 0:
                continue
            if (self.tf[t] & T_DEAD) or not (self.tv[3 * t] == a or self.tv[3 * t + 1] == a or self.tv[3 * t + 2] == a):
                raise TriangulationError(f"vertex {a}: stale incident triangle")
        return True


cdef inline bint _in4(int v, const cnp.int64_t[:, ::1] q, Py_ssize_t r):
    return v == q[r, 0] or v == q[r, 1] or v == q[r, 2] or v == q[r, 3]


def _insert_reason(int code):
    return {INSERT_OUTSIDE: "outside the domain", INSERT_ON_CONSTRAINT: "on a constrained edge",
            INSERT_BLOCKED: "in a protected region"}.get(code, f"code {code}")


def hilbert_order(points, int bits=16):
    """Permutation sorting points along a Hilbert curve over their bounding box."""
    return np.argsort(hilbert_keys(points, bits), kind="stable").astype(np.int64)


# Biased randomised insertion order (Amenta, Choi and Rote 2003): the first round holds this
# many points, each later round (BRIO_GROWTH - 1) times as many as all earlier ones together
# (8, as CGAL's multiscale spatial sort: on uniform points as fast as one Hilbert sweep).
BRIO_FIRST_ROUND = 64
BRIO_GROWTH = 8
BRIO_SEED = 0x46726F44


def brio_order(points, int bits=16):
    """Insertion order: a fixed-seed random permutation cut into rounds of growing size (64,
    512, 4096, ...), each round sorted along a Hilbert curve over the bounding box of all the
    points.

    Plain Hilbert order degenerates on long exactly collinear runs (a square's sides): points
    of one side are inserted while far points of the next side sit in the circumcircles of the
    long thin triangles they form, so cavities grow with the run's length (quadratic time). In
    random rounds the expected number of structural changes is linear for any input, and the
    Hilbert sort within each round keeps the walks short. The seed is fixed: the same input
    always gives the same triangulation.
    """
    keys = hilbert_keys(points, bits)
    cdef Py_ssize_t n = keys.shape[0]
    if n <= BRIO_FIRST_ROUND:
        return np.argsort(keys, kind="stable").astype(np.int64)
    perm = np.random.default_rng(BRIO_SEED).permutation(n).astype(np.int64)
    parts = []
    cdef Py_ssize_t lo = 0, hi = BRIO_FIRST_ROUND
    while lo < n:
        chunk = perm[lo:hi]
        parts.append(chunk[np.argsort(keys[chunk], kind="stable")])
        lo = hi
        hi = min(n, BRIO_GROWTH * hi)
    return np.concatenate(parts)


def hilbert_keys(points, int bits=16):
    """Index of each point's cell along a Hilbert curve of 2**bits cells a side over the
    points' bounding box."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    cdef Py_ssize_t n = pts.shape[0], i
    if n == 0:
        return np.empty(0, dtype=np.uint64)
    lo = pts.min(axis=0)
    span = float(max((pts.max(axis=0) - lo).max(), 1e-300))
    side = (1 << bits) - 1
    q = np.clip(((pts - lo) / span * side), 0, side).astype(np.int64)
    keys = np.empty(n, dtype=np.uint64)
    cdef cnp.int64_t[:, ::1] qv = np.ascontiguousarray(q)
    cdef cnp.uint64_t[::1] kv = keys
    cdef long long x, y, s, rx, ry, t, nside = 1 << bits
    cdef unsigned long long d
    with nogil:
        for i in range(n):
            x = qv[i, 0]
            y = qv[i, 1]
            d = 0
            s = nside >> 1
            while s > 0:
                rx = 1 if (x & s) else 0
                ry = 1 if (y & s) else 0
                d += <unsigned long long>(s * s) * <unsigned long long>((3 * rx) ^ ry)
                if ry == 0:
                    if rx == 1:
                        x = s - 1 - x
                        y = s - 1 - y
                    t = x
                    x = y
                    y = t
                s >>= 1
            kv[i] = d
    return keys
