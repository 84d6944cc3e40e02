# cython: language_level=3
"""Exact fallbacks of the adaptive predicates, by floating-point expansion arithmetic.

An expansion is an array of doubles, non-overlapping and ordered by increasing magnitude, whose
exact sum is the value represented; its sign is the sign of its last (largest) component. Every
operation below eliminates zero components, so when the coordinate differences happen to be exact
(grids, integer coordinates) the expansions stay short and the exact path stays cheap.
"""

cdef double SPLITTER = 134217729.0                    # 2**27 + 1: Dekker's split of a double


cdef inline void two_sum(double a, double b, double* x, double* y) noexcept nogil:
    cdef double s = a + b
    cdef double bv = s - a
    cdef double av = s - bv
    x[0] = s
    y[0] = (a - av) + (b - bv)


cdef inline void fast_two_sum(double a, double b, double* x, double* y) noexcept nogil:
    # requires |a| >= |b|
    cdef double s = a + b
    x[0] = s
    y[0] = b - (s - a)


cdef inline void two_diff(double a, double b, double* x, double* y) noexcept nogil:
    cdef double d = a - b
    cdef double bv = a - d
    cdef double av = d + bv
    x[0] = d
    y[0] = (a - av) + (bv - b)


cdef inline void split(double a, double* hi, double* lo) noexcept nogil:
    cdef double c = SPLITTER * a
    cdef double abig = c - a
    hi[0] = c - abig
    lo[0] = a - hi[0]


cdef inline void two_product(double a, double b, double* x, double* y) noexcept nogil:
    cdef double p = a * b
    cdef double ahi, alo, bhi, blo
    split(a, &ahi, &alo)
    split(b, &bhi, &blo)
    cdef double err1 = p - ahi * bhi
    cdef double err2 = err1 - alo * bhi
    cdef double err3 = err2 - ahi * blo
    x[0] = p
    y[0] = alo * blo - err3


cdef int expansion_sum(int elen, const double* e, int flen, const double* f,
                       double* h) noexcept nogil:
    """h = e + f, merging by magnitude (Shewchuk's fast_expansion_sum_zeroelim)."""
    cdef double q, qnew, hh, enow, fnow
    cdef int ei = 0, fi = 0, hi = 0
    if elen == 0:
        for fi in range(flen):
            h[fi] = f[fi]
        return flen
    if flen == 0:
        for ei in range(elen):
            h[ei] = e[ei]
        return elen
    enow = e[0]
    fnow = f[0]
    if (fnow > enow) == (fnow > -enow):
        q = enow
        ei = 1
    else:
        q = fnow
        fi = 1
    if ei < elen and fi < flen:
        enow = e[ei]
        fnow = f[fi]
        if (fnow > enow) == (fnow > -enow):
            fast_two_sum(enow, q, &qnew, &hh)
            ei += 1
        else:
            fast_two_sum(fnow, q, &qnew, &hh)
            fi += 1
        q = qnew
        if hh != 0.0:
            h[hi] = hh
            hi += 1
        while ei < elen and fi < flen:
            enow = e[ei]
            fnow = f[fi]
            if (fnow > enow) == (fnow > -enow):
                two_sum(q, enow, &qnew, &hh)
                ei += 1
            else:
                two_sum(q, fnow, &qnew, &hh)
                fi += 1
            q = qnew
            if hh != 0.0:
                h[hi] = hh
                hi += 1
    while ei < elen:
        two_sum(q, e[ei], &qnew, &hh)
        ei += 1
        q = qnew
        if hh != 0.0:
            h[hi] = hh
            hi += 1
    while fi < flen:
        two_sum(q, f[fi], &qnew, &hh)
        fi += 1
        q = qnew
        if hh != 0.0:
            h[hi] = hh
            hi += 1
    if q != 0.0 or hi == 0:
        h[hi] = q
        hi += 1
    return hi


cdef int scale_expansion(int elen, const double* e, double b, double* h) noexcept nogil:
    """h = b * e (Shewchuk's scale_expansion_zeroelim)."""
    cdef double q, sum_, hh, p1, p0
    cdef int i, hi = 0
    two_product(e[0], b, &q, &hh)
    if hh != 0.0:
        h[hi] = hh
        hi += 1
    for i in range(1, elen):
        two_product(e[i], b, &p1, &p0)
        two_sum(q, p0, &sum_, &hh)
        if hh != 0.0:
            h[hi] = hh
            hi += 1
        fast_two_sum(p1, sum_, &q, &hh)
        if hh != 0.0:
            h[hi] = hh
            hi += 1
    if q != 0.0 or hi == 0:
        h[hi] = q
        hi += 1
    return hi


cdef int expansion_product(int elen, const double* e, int flen, const double* f,
                           double* h, double* scratch_a, double* scratch_b) noexcept nogil:
    """h = e * f; scratch_a needs 2*elen doubles, scratch_b as many as h."""
    cdef int i, j, n = 0, m
    for i in range(flen):
        m = scale_expansion(elen, e, f[i], scratch_a)
        n = expansion_sum(n, h, m, scratch_a, scratch_b)
        for j in range(n):
            h[j] = scratch_b[j]
    if n == 0:
        h[0] = 0.0
        n = 1
    return n


cdef inline int exact_diff(double a, double b, double* h) noexcept nogil:
    cdef double x, y
    two_diff(a, b, &x, &y)
    if y == 0.0:
        h[0] = x
        return 1
    h[0] = y
    h[1] = x
    return 2


cdef inline double negate_into(int n, const double* e, double* h) noexcept nogil:
    cdef int i
    for i in range(n):
        h[i] = -e[i]
    return 0.0


cdef double orient2d_exact(double ax, double ay, double bx, double by,
                           double cx, double cy) noexcept nogil:
    cdef double acx[2]
    cdef double acy[2]
    cdef double bcx[2]
    cdef double bcy[2]
    cdef double left[8]
    cdef double right[8]
    cdef double det[16]
    cdef double sa[4]
    cdef double sb[16]
    cdef int nacx = exact_diff(ax, cx, acx), nacy = exact_diff(ay, cy, acy)
    cdef int nbcx = exact_diff(bx, cx, bcx), nbcy = exact_diff(by, cy, bcy)
    cdef int nl = expansion_product(nacx, acx, nbcy, bcy, left, sa, sb)
    cdef int nr = expansion_product(nacy, acy, nbcx, bcx, right, sa, sb)
    negate_into(nr, right, right)
    cdef int n = expansion_sum(nl, left, nr, right, det)
    return det[n - 1]


cdef int lift_times_cross(double* dx1, int n1x, double* dy1, int n1y,
                          double* dx2, int n2x, double* dy2, int n2y,
                          double* dx3, int n3x, double* dy3, int n3y,
                          double* out) noexcept nogil:
    """out = (dx1^2 + dy1^2) * (dx2*dy3 - dy2*dx3), all exact."""
    cdef double sq1[8]
    cdef double sq2[8]
    cdef double lift[16]
    cdef double c1[8]
    cdef double c2[8]
    cdef double cross[16]
    cdef double sa[32]
    cdef double sb[512]
    cdef int a = expansion_product(n1x, dx1, n1x, dx1, sq1, sa, sb)
    cdef int b = expansion_product(n1y, dy1, n1y, dy1, sq2, sa, sb)
    cdef int nl = expansion_sum(a, sq1, b, sq2, lift)
    cdef int p = expansion_product(n2x, dx2, n3y, dy3, c1, sa, sb)
    cdef int q = expansion_product(n2y, dy2, n3x, dx3, c2, sa, sb)
    negate_into(q, c2, c2)
    cdef int nc = expansion_sum(p, c1, q, c2, cross)
    return expansion_product(nl, lift, nc, cross, out, sa, sb)


cdef double incircle_exact(double ax, double ay, double bx, double by,
                           double cx, double cy, double dx, double dy) noexcept nogil:
    cdef double adx[2]
    cdef double ady[2]
    cdef double bdx[2]
    cdef double bdy[2]
    cdef double cdx[2]
    cdef double cdy[2]
    cdef double ta[512]
    cdef double tb[512]
    cdef double tc[512]
    cdef double tab[1024]
    cdef double det[1536]
    cdef int nadx = exact_diff(ax, dx, adx), nady = exact_diff(ay, dy, ady)
    cdef int nbdx = exact_diff(bx, dx, bdx), nbdy = exact_diff(by, dy, bdy)
    cdef int ncdx = exact_diff(cx, dx, cdx), ncdy = exact_diff(cy, dy, cdy)
    cdef int na = lift_times_cross(adx, nadx, ady, nady, bdx, nbdx, bdy, nbdy,
                                   cdx, ncdx, cdy, ncdy, ta)
    cdef int nb = lift_times_cross(bdx, nbdx, bdy, nbdy, cdx, ncdx, cdy, ncdy,
                                   adx, nadx, ady, nady, tb)
    cdef int nc = lift_times_cross(cdx, ncdx, cdy, ncdy, adx, nadx, ady, nady,
                                   bdx, nbdx, bdy, nbdy, tc)
    cdef int nab = expansion_sum(na, ta, nb, tb, tab)
    cdef int n = expansion_sum(nab, tab, nc, tc, det)
    return det[n - 1]


def orient2d_py(double ax, double ay, double bx, double by, double cx, double cy) -> float:
    """Adaptive exact orientation of (a, b, c); see :func:`orient2d` in the .pxd."""
    return orient2d(ax, ay, bx, by, cx, cy)


def incircle_py(double ax, double ay, double bx, double by, double cx, double cy,
                double dx, double dy) -> float:
    """Adaptive exact in-circle test of d against the circle through a, b, c."""
    return incircle(ax, ay, bx, by, cx, cy, dx, dy)


def orient2d_exact_py(double ax, double ay, double bx, double by, double cx, double cy) -> float:
    """Always the exact path (for tests)."""
    return orient2d_exact(ax, ay, bx, by, cx, cy)


def incircle_exact_py(double ax, double ay, double bx, double by, double cx, double cy,
                      double dx, double dy) -> float:
    """Always the exact path (for tests)."""
    return incircle_exact(ax, ay, bx, by, cx, cy, dx, dy)
