# cython: language_level=3
"""Per-row shape tests of the wedge builder, one C loop over a string each.

A row of wedges tests every string node and every neighbour pair: with some two thousand
nodes a row and hundreds of rows, the dozen temporary arrays a NumPy version makes per test
cost more than the tests themselves. The arithmetic is written in the same order as that
NumPy version, so the results are the same bit for bit.
"""

from libc.math cimport sqrt, cos, M_PI
import numpy as np
cimport numpy as cnp

cnp.import_array()


def face_widths(points, bint closed):
    """The shorter of each string node's two faces (its one face at an open string's ends):
    the width of the cells the node starts."""
    cdef const double[:, ::1] p = np.ascontiguousarray(points, dtype=np.float64)
    cdef Py_ssize_t n = p.shape[0], i, j
    out = np.empty(n, dtype=np.float64)
    cdef double[::1] w = out
    cdef double dx, dy, face, before
    if n == 0:
        return out
    if n == 1:
        w[0] = 0.0
        return out
    # face i runs from node i to node i + 1 (to node 0 for the last one of a closed string)
    dx = p[0, 0] - p[n - 1, 0]
    dy = p[0, 1] - p[n - 1, 1]
    before = sqrt(dx * dx + dy * dy)
    for i in range(n):
        if i == n - 1 and not closed:
            w[i] = before
            break
        j = i + 1 if i + 1 < n else 0
        dx = p[j, 0] - p[i, 0]
        dy = p[j, 1] - p[i, 1]
        face = sqrt(dx * dx + dy * dy)
        if i == 0 and not closed:
            w[i] = face
        else:
            w[i] = face if face < before else before
        before = face
    return out


cdef inline bint _quad_well_shaped(double* x, double* y, double limit) noexcept nogil:
    cdef int k, b
    cdef double ex, ey, px, py, cross, lengths
    cdef int positive = 0, negative = 0
    for k in range(4):
        b = (k + 3) % 4
        ex = x[(k + 1) % 4] - x[k]
        ey = y[(k + 1) % 4] - y[k]
        px = x[k] - x[b]
        py = y[k] - y[b]
        cross = px * ey - py * ex
        if cross > 0.0:
            positive += 1
        elif cross < 0.0:
            negative += 1
        lengths = sqrt((px * px + py * py) * (ex * ex + ey * ey))
        # interior angle = 180 - the turn between an edge and the next
        if not (px * ex + py * ey <= limit * lengths) or not (lengths > 0.0):
            return False
    return positive == 4 or negative == 4


def well_shaped_pairs(pos, new_pos, go, bint closed, double max_angle):
    """Which neighbour pairs ``(k, k + 1)`` of a string both go and would make a quad
    ``pos[k], pos[k + 1], new_pos[k + 1], new_pos[k]`` that is strictly convex with every
    interior angle at most ``max_angle`` degrees. One entry per pair: ``n`` of them for a
    closed string of ``n`` nodes, ``n - 1`` for an open one."""
    cdef const double[:, ::1] p = np.ascontiguousarray(pos, dtype=np.float64)
    cdef const double[:, ::1] q = np.ascontiguousarray(new_pos, dtype=np.float64)
    cdef const cnp.uint8_t[::1] g = np.ascontiguousarray(go, dtype=np.bool_).view(np.uint8)
    cdef Py_ssize_t n = p.shape[0], m, k, r
    m = n if closed else max(n - 1, 0)
    out = np.zeros(m, dtype=np.bool_)
    cdef cnp.uint8_t[::1] o = out.view(np.uint8)
    cdef double limit = cos((180.0 - max_angle) * (M_PI / 180.0))
    cdef double x[4]
    cdef double y[4]
    with nogil:
        for k in range(m):
            r = k + 1 if k + 1 < n else 0
            if not (g[k] and g[r]):
                continue
            x[0] = p[k, 0]; y[0] = p[k, 1]
            x[1] = p[r, 0]; y[1] = p[r, 1]
            x[2] = q[r, 0]; y[2] = q[r, 1]
            x[3] = q[k, 0]; y[3] = q[k, 1]
            o[k] = _quad_well_shaped(x, y, limit)
    return out
