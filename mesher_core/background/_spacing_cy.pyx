# cython: language_level=3
"""Spacing ``h`` interpolated on the background mesh, located by walking (no scans)."""

from libc.stdlib cimport malloc, free
from libc.math cimport pow, sqrt
import numpy as np
cimport numpy as cnp

from mesher_core.kernel._cdt_cy cimport Triangulation, INF

cnp.import_array()

#: Default largest growth of h per unit distance from a background vertex (see SpacingField).
GRADIENT_LIMIT = 0.25


cdef class SpacingField:
    """Piecewise-linear spacing over a background triangulation.

    Parameters
    ----------
    background : Triangulation
        Background mesh; its vertex ``i`` carries ``h[i]``.
    h : (nv,) array of float
        Spacing at every background vertex (must be > 0).
    exponent : float
        1 interpolates ``h`` linearly; another value q interpolates ``h**q`` (q < 1 carries fine
        spacing further into the domain, the paper's optional power law).
    gradient_limit : float
        Inside a background triangle, ``h`` never exceeds ``h_i + gradient_limit * |x - x_i|``
        for its vertices i. Linear interpolation over a skinny background triangle (a trailing
        edge joined to a far-field node) would otherwise grow ``h`` by orders of magnitude within
        a few cells; the bounds of the method assume a small gradient. ``inf`` disables it.
    """

    def __cinit__(self, Triangulation background, h, double exponent=1.0,
                  double gradient_limit=GRADIENT_LIMIT):
        arr = np.ascontiguousarray(h, dtype=np.float64)
        if arr.shape[0] < background.nv:
            raise ValueError("need a spacing for every background vertex")
        if not np.all(arr > 0):
            raise ValueError("spacing must be positive")
        self.bg = background
        self.n_h = arr.shape[0]
        self.h = <double*>malloc(self.n_h * sizeof(double))
        if self.h == NULL:
            raise MemoryError()
        cdef Py_ssize_t i
        for i in range(self.n_h):
            self.h[i] = arr[i] if exponent == 1.0 else pow(arr[i], exponent)
        self.exponent = exponent
        self.gradient_limit = gradient_limit
        self.hint = background.last_tri
        self.grad_x = 0.0
        self.grad_y = 0.0

    def __dealloc__(self):
        free(self.h)

    cdef double at(self, double x, double y) noexcept nogil:
        """h at (x, y); also sets ``grad_x``, ``grad_y`` to the spacing gradient there."""
        cdef int t = self.bg.locate(x, y, self.hint), k, a, b, c
        cdef double ax, ay, bx, by, cx, cy, det, l0, l1, l2, ha, hb, hc, value, s
        if self.bg.is_ghost(t):
            # Outside the background's hull (only by round-off at the boundary): use the
            # nearer end of the hull edge.
            k = 0 if self.bg.tv[3 * t] == INF else (1 if self.bg.tv[3 * t + 1] == INF else 2)
            a = self.bg.tv[3 * t + (k + 1) % 3]
            b = self.bg.tv[3 * t + (k + 2) % 3]
            self.hint = self.bg.tn[3 * t + k] // 3
            self.grad_x = 0.0
            self.grad_y = 0.0
            if ((x - self.bg.xy[2 * a]) ** 2 + (y - self.bg.xy[2 * a + 1]) ** 2 <
                    (x - self.bg.xy[2 * b]) ** 2 + (y - self.bg.xy[2 * b + 1]) ** 2):
                return self.h[a] if self.exponent == 1.0 else pow(self.h[a], 1.0 / self.exponent)
            return self.h[b] if self.exponent == 1.0 else pow(self.h[b], 1.0 / self.exponent)
        self.hint = t
        a = self.bg.tv[3 * t]
        b = self.bg.tv[3 * t + 1]
        c = self.bg.tv[3 * t + 2]
        ax = self.bg.xy[2 * a]
        ay = self.bg.xy[2 * a + 1]
        bx = self.bg.xy[2 * b]
        by = self.bg.xy[2 * b + 1]
        cx = self.bg.xy[2 * c]
        cy = self.bg.xy[2 * c + 1]
        det = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if det == 0.0:
            # a background triangle too thin for double precision: take its corners' mean
            self.grad_x = 0.0
            self.grad_y = 0.0
            value = (self.h[a] + self.h[b] + self.h[c]) / 3.0
            if self.exponent != 1.0:
                value = pow(value, 1.0 / self.exponent)
            return self.limit_growth(value, x, y, a, b, c)
        l1 = ((x - ax) * (cy - ay) - (y - ay) * (cx - ax)) / det
        l2 = ((bx - ax) * (y - ay) - (by - ay) * (x - ax)) / det
        # clamp: points on an edge may come out a hair outside by round-off
        if l1 < 0.0:
            l1 = 0.0
        if l2 < 0.0:
            l2 = 0.0
        s = l1 + l2
        if s > 1.0:
            l1 /= s
            l2 /= s
        l0 = 1.0 - l1 - l2
        ha = self.h[a]
        hb = self.h[b]
        hc = self.h[c]
        value = l0 * ha + l1 * hb + l2 * hc
        # gradient of the interpolated quantity over the triangle
        self.grad_x = ((hb - ha) * (cy - ay) - (hc - ha) * (by - ay)) / det
        self.grad_y = ((hc - ha) * (bx - ax) - (hb - ha) * (cx - ax)) / det
        if self.exponent != 1.0:
            value = pow(value, 1.0 / self.exponent)
            # d(v^(1/q)) = (1/q) v^(1/q - 1) dv
            s = value / (self.exponent * (l0 * ha + l1 * hb + l2 * hc))
            self.grad_x *= s
            self.grad_y *= s
        return self.limit_growth(value, x, y, a, b, c)

    cdef double limit_growth(self, double value, double x, double y, int a, int b,
                             int c) noexcept nogil:
        cdef int k, v
        cdef double hv, dx, dy, d, cone
        cdef int corners[3]
        corners[0] = a
        corners[1] = b
        corners[2] = c
        for k in range(3):
            v = corners[k]
            hv = self.h[v] if self.exponent == 1.0 else pow(self.h[v], 1.0 / self.exponent)
            dx = x - self.bg.xy[2 * v]
            dy = y - self.bg.xy[2 * v + 1]
            d = sqrt(dx * dx + dy * dy)
            cone = hv + self.gradient_limit * d
            if cone < value:
                value = cone
                if d > 0.0:
                    self.grad_x = self.gradient_limit * dx / d
                    self.grad_y = self.gradient_limit * dy / d
        return value

    def __call__(self, points):
        """h at each of the (N, 2) points."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.empty(pts.shape[0])
        cdef const double[:, ::1] p = pts
        cdef double[::1] o = out
        cdef Py_ssize_t i
        with nogil:
            for i in range(p.shape[0]):
                o[i] = self.at(p[i, 0], p[i, 1])
        return out

    def gradient(self, points):
        """(N, 2) spacing gradient at the points."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.empty((pts.shape[0], 2))
        cdef const double[:, ::1] p = pts
        cdef double[:, ::1] o = out
        cdef Py_ssize_t i
        with nogil:
            for i in range(p.shape[0]):
                self.at(p[i, 0], p[i, 1])
                o[i, 0] = self.grad_x
                o[i, 1] = self.grad_y
        return out
