# cython: language_level=3
"""Per-row shape tests of the wedge builder, one C loop over a string each.

A row of wedges tests every string node and every neighbour pair: with some two thousand
nodes a row and hundreds of rows, the dozen temporary arrays a NumPy version makes per test
cost more than the tests themselves. The arithmetic is written in the same order as that
NumPy version, so the results are the same bit for bit.
"""

from libc.math cimport sqrt, cos, fabs, INFINITY, M_PI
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


def first_faces_hit(origins, normals, own, segments, points, double reach,
                    Py_ssize_t chunk):
    """Distance along each node's normal ray to the first boundary segment it crosses, and
    that segment's index (-1: none).

    Segments incident to the ray's own node ``own[i]`` are skipped. The nodes go in chunks of
    ``chunk`` consecutive ones (string order keeps a chunk compact), each against the segments
    whose bounding box meets the chunk's widened by ``reach`` only, the lowest index first
    among equally near ones. The arithmetic is that of the NumPy version this replaced (its
    arrays of chunk x segments cost 50 ms of a million-triangle mesh), in the same order.
    """
    cdef const double[:, ::1] o = np.ascontiguousarray(origins, dtype=np.float64)
    cdef const double[:, ::1] nr = np.ascontiguousarray(normals, dtype=np.float64)
    cdef const cnp.int64_t[::1] mine = np.ascontiguousarray(own, dtype=np.int64)
    cdef const cnp.int64_t[:, ::1] seg = np.ascontiguousarray(segments, dtype=np.int64)
    cdef const double[:, ::1] p = np.ascontiguousarray(points, dtype=np.float64)
    cdef Py_ssize_t n = o.shape[0], n_seg = seg.shape[0], start, end, i, j, s, m
    free = np.full(n, np.inf)
    hit = np.full(n, -1, dtype=np.int64)
    near_owner = np.empty(n_seg, dtype=np.int64)
    cdef double[::1] f = free
    cdef cnp.int64_t[::1] h = hit
    cdef cnp.int64_t[::1] near = near_owner
    cdef double lox, loy, hix, hiy, ax, ay, bx, by, ex, ey, wx, wy, denom, t, u, best
    cdef long long a, b, k
    if chunk < 1:
        raise ValueError("chunk must be at least 1")
    with nogil:
        start = 0
        while start < n:
            end = start + chunk if start + chunk < n else n
            lox = o[start, 0]; loy = o[start, 1]; hix = lox; hiy = loy
            for i in range(start + 1, end):
                lox = o[i, 0] if o[i, 0] < lox else lox
                loy = o[i, 1] if o[i, 1] < loy else loy
                hix = o[i, 0] if o[i, 0] > hix else hix
                hiy = o[i, 1] if o[i, 1] > hiy else hiy
            lox = lox - reach; loy = loy - reach; hix = hix + reach; hiy = hiy + reach
            m = 0
            for s in range(n_seg):
                ax = p[seg[s, 0], 0]; ay = p[seg[s, 0], 1]
                bx = p[seg[s, 1], 0]; by = p[seg[s, 1], 1]
                if ((ax if ax > bx else bx) >= lox and (ay if ay > by else by) >= loy
                        and (ax if ax < bx else bx) <= hix and (ay if ay < by else by) <= hiy):
                    near[m] = s
                    m += 1
            for i in range(start, end):
                best = INFINITY
                k = -1
                for j in range(m):
                    s = near[j]
                    a = seg[s, 0]
                    b = seg[s, 1]
                    if a == mine[i] or b == mine[i]:
                        continue
                    ax = p[a, 0]; ay = p[a, 1]
                    ex = p[b, 0] - ax
                    ey = p[b, 1] - ay
                    wx = ax - o[i, 0]
                    wy = ay - o[i, 1]
                    denom = nr[i, 0] * ey - nr[i, 1] * ex
                    if not (fabs(denom) > 0.0):
                        continue
                    t = (wx * ey - wy * ex) / denom
                    u = (wx * nr[i, 1] - wy * nr[i, 0]) / denom
                    if t > 0.0 and u >= 0.0 and u <= 1.0 and t < best:
                        best = t
                        k = s
                f[i] = best
                h[i] = k
            start = end
    return free, hit
