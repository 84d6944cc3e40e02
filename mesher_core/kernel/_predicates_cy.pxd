# Adaptive exact geometric predicates (Shewchuk 1997): a floating-point evaluation with a
# static error bound, and an exact evaluation by floating-point expansions only when the fast
# result is too close to zero to trust. The fast filters are inline so that every kernel that
# cimports them pays one comparison over the naive formula.

from libc.math cimport fabs

# The static error bounds (3 + 16 eps) eps and (10 + 96 eps) eps, eps = 2**-53, are written as
# literals below: C globals are not shared between Cython modules, and every module that cimports
# these filters inlines them.


cdef double orient2d_exact(double ax, double ay, double bx, double by,
                           double cx, double cy) noexcept nogil
cdef double incircle_exact(double ax, double ay, double bx, double by,
                           double cx, double cy, double dx, double dy) noexcept nogil


cdef inline double orient2d(double ax, double ay, double bx, double by,
                            double cx, double cy) noexcept nogil:
    """Twice the signed area of (a, b, c): > 0 counter-clockwise, < 0 clockwise, 0 collinear.

    The sign is always exact; the magnitude is approximate.
    """
    cdef double detleft = (ax - cx) * (by - cy)
    cdef double detright = (ay - cy) * (bx - cx)
    cdef double det = detleft - detright
    cdef double detsum
    if detleft > 0.0:
        if detright <= 0.0:
            return det
        detsum = detleft + detright
    elif detleft < 0.0:
        if detright >= 0.0:
            return det
        detsum = -detleft - detright
    else:
        return det
    if det >= 3.3306690738754716e-16 * detsum or -det >= 3.3306690738754716e-16 * detsum:
        return det
    return orient2d_exact(ax, ay, bx, by, cx, cy)


cdef inline double incircle(double ax, double ay, double bx, double by,
                            double cx, double cy, double dx, double dy) noexcept nogil:
    """> 0 when d lies inside the circle through the counter-clockwise a, b, c; 0 on it.

    The sign is always exact; the magnitude is approximate.
    """
    cdef double adx = ax - dx, ady = ay - dy
    cdef double bdx = bx - dx, bdy = by - dy
    cdef double cdx = cx - dx, cdy = cy - dy
    cdef double bdxcdy = bdx * cdy, cdxbdy = cdx * bdy
    cdef double cdxady = cdx * ady, adxcdy = adx * cdy
    cdef double adxbdy = adx * bdy, bdxady = bdx * ady
    cdef double alift = adx * adx + ady * ady
    cdef double blift = bdx * bdx + bdy * bdy
    cdef double clift = cdx * cdx + cdy * cdy
    cdef double det = (alift * (bdxcdy - cdxbdy) + blift * (cdxady - adxcdy)
                       + clift * (adxbdy - bdxady))
    cdef double permanent = ((fabs(bdxcdy) + fabs(cdxbdy)) * alift
                             + (fabs(cdxady) + fabs(adxcdy)) * blift
                             + (fabs(adxbdy) + fabs(bdxady)) * clift)
    cdef double errbound = 1.1102230246251577e-15 * permanent
    if det > errbound or -det > errbound:
        return det
    return incircle_exact(ax, ay, bx, by, cx, cy, dx, dy)
