# Exact topology tests for the boundary curves of a geometry document.
#
# first_conflict: a Shamos-Hoey sweep that finds one pair of segments meeting anywhere other than
# at a node they share. Nodes are unique by coordinates (the loader merges exact duplicates), so
# two segments share a node exactly when they share a node index. The sweep status is a treap
# (randomised balanced tree) with parent links, so a polygon of n segments costs O(n log n) even
# when a vertical line cuts it many times (combs, spirals).
#
# containment_depth: even-odd ray casting, exact thanks to orient2d, to nest the loops.
#
# Every sign comes from the exact orient2d; no tolerance appears anywhere.

from libc.stdint cimport int64_t, uint64_t

import numpy as np

from mesher_core.kernel._predicates_cy cimport orient2d

# Kinds of conflict, returned to Python next to the offending pair.
cdef enum:
    NO_CONFLICT = 0
    CROSSING = 1    # the interiors cross at one point
    TOUCHING = 2    # an end of one lies on the other (or the ends of both meet) without a shared node
    OVERLAP = 3     # the segments are collinear and share more than one point

CONFLICT_NAMES = {CROSSING: "crosses", TOUCHING: "touches", OVERLAP: "overlaps"}


cdef struct SegmentSet:
    const double* xy        # node coordinates, row-major (P, 2)
    const int64_t* low      # per segment: the node that comes first in (x, y) order
    const int64_t* high     # per segment: the other node


cdef struct Treap:
    int64_t* left           # child below (smaller in the sweep order), -1 if none
    int64_t* right          # child above
    int64_t* parent
    uint64_t* priority      # max-heap order on these keeps the tree balanced in expectation
    int64_t root


cdef inline int sign(double value) noexcept nogil:
    return (value > 0.0) - (value < 0.0)


cdef inline int orientation(const SegmentSet* sg, int64_t a, int64_t b, int64_t c) noexcept nogil:
    cdef const double* xy = sg.xy
    return sign(orient2d(xy[2 * a], xy[2 * a + 1], xy[2 * b], xy[2 * b + 1],
                         xy[2 * c], xy[2 * c + 1]))


cdef inline int lex_compare(const SegmentSet* sg, int64_t a, int64_t b) noexcept nogil:
    """Order of nodes a and b along the sweep: by x, then by y."""
    cdef const double* xy = sg.xy
    if xy[2 * a] < xy[2 * b]:
        return -1
    if xy[2 * a] > xy[2 * b]:
        return 1
    if xy[2 * a + 1] < xy[2 * b + 1]:
        return -1
    if xy[2 * a + 1] > xy[2 * b + 1]:
        return 1
    return 0


cdef inline bint strictly_inside(const SegmentSet* sg, int64_t node, int64_t seg) noexcept nogil:
    """For a node collinear with segment seg: whether it lies strictly between seg's ends."""
    return (lex_compare(sg, sg.low[seg], node) < 0
            and lex_compare(sg, node, sg.high[seg]) < 0)


cdef int conflict_kind(const SegmentSet* sg, int64_t s, int64_t t) noexcept nogil:
    """How segments s and t meet, ignoring a single shared node (which is legitimate)."""
    cdef int64_t a = sg.low[s], b = sg.high[s], c = sg.low[t], d = sg.high[t]
    cdef int64_t shared, far_s, far_t
    cdef int o_c, o_d, o_a, o_b
    if (a == c and b == d) or (a == d and b == c):
        return OVERLAP
    if a == c or a == d or b == c or b == d:
        # Two segments from one node meet again only if they leave it along the same ray.
        shared = a if (a == c or a == d) else b
        far_s = b if shared == a else a
        far_t = d if shared == c else c
        if (orientation(sg, shared, far_s, far_t) == 0
                and lex_compare(sg, far_s, shared) == lex_compare(sg, far_t, shared)):
            return OVERLAP
        return NO_CONFLICT
    o_c = orientation(sg, a, b, c)
    o_d = orientation(sg, a, b, d)
    if o_c == 0 and o_d == 0:
        # Collinear: the (x, y)-ordered intervals [a, b] and [c, d] overlap or not.
        if lex_compare(sg, b, c) < 0 or lex_compare(sg, d, a) < 0:
            return NO_CONFLICT
        return OVERLAP
    o_a = orientation(sg, c, d, a)
    o_b = orientation(sg, c, d, b)
    if o_c * o_d < 0 and o_a * o_b < 0:
        return CROSSING
    if ((o_c == 0 and strictly_inside(sg, c, s)) or (o_d == 0 and strictly_inside(sg, d, s))
            or (o_a == 0 and strictly_inside(sg, a, t))
            or (o_b == 0 and strictly_inside(sg, b, t))):
        return TOUCHING
    return NO_CONFLICT


cdef int compare_new(const SegmentSet* sg, int64_t s, int64_t t, int* kind) noexcept nogil:
    """Place segment s, which starts at the sweep point, against t already in the status.

    Returns +1 when s runs above t just right of the sweep point, -1 below, and 0 with *kind set
    when the two meet illegally, which the comparison cannot help noticing.
    """
    cdef int64_t start = sg.low[s]
    cdef int side = orientation(sg, sg.low[t], sg.high[t], start)
    if side != 0:
        return side
    if start == sg.low[t]:
        # Both start here: the one turning counter-clockwise from the other lies above it.
        side = orientation(sg, start, sg.high[t], sg.high[s])
        if side != 0:
            return side
    kind[0] = conflict_kind(sg, s, t)
    if kind[0] != NO_CONFLICT:
        return 0
    return 1  # not reached while the status is consistent; keeps the search going regardless


cdef inline void rotate_up(Treap* tr, int64_t x) noexcept nogil:
    """Rotate node x above its parent, keeping the in-order sequence."""
    cdef int64_t p = tr.parent[x]
    cdef int64_t g = tr.parent[p]
    cdef int64_t moved
    if tr.left[p] == x:
        moved = tr.right[x]
        tr.left[p] = moved
        tr.right[x] = p
    else:
        moved = tr.left[x]
        tr.right[p] = moved
        tr.left[x] = p
    if moved != -1:
        tr.parent[moved] = p
    tr.parent[p] = x
    tr.parent[x] = g
    if g == -1:
        tr.root = x
    elif tr.left[g] == p:
        tr.left[g] = x
    else:
        tr.right[g] = x


cdef int64_t treap_insert(Treap* tr, const SegmentSet* sg, int64_t s, int* kind) noexcept nogil:
    """Insert s in sweep order; returns -1, or a segment met illegally on the way (*kind set)."""
    cdef int64_t node = tr.root
    cdef int side
    tr.left[s] = -1
    tr.right[s] = -1
    tr.parent[s] = -1
    if node == -1:
        tr.root = s
        return -1
    while True:
        side = compare_new(sg, s, node, kind)
        if side == 0:
            return node
        if side < 0:
            if tr.left[node] == -1:
                tr.left[node] = s
                break
            node = tr.left[node]
        else:
            if tr.right[node] == -1:
                tr.right[node] = s
                break
            node = tr.right[node]
    tr.parent[s] = node
    while tr.parent[s] != -1 and tr.priority[s] > tr.priority[tr.parent[s]]:
        rotate_up(tr, s)
    return -1


cdef void treap_remove(Treap* tr, int64_t s) noexcept nogil:
    cdef int64_t child, p
    while tr.left[s] != -1 or tr.right[s] != -1:
        if tr.left[s] == -1:
            child = tr.right[s]
        elif tr.right[s] == -1:
            child = tr.left[s]
        elif tr.priority[tr.left[s]] > tr.priority[tr.right[s]]:
            child = tr.left[s]
        else:
            child = tr.right[s]
        rotate_up(tr, child)
    p = tr.parent[s]
    if p == -1:
        tr.root = -1
    elif tr.left[p] == s:
        tr.left[p] = -1
    else:
        tr.right[p] = -1
    tr.parent[s] = -1


cdef int64_t below(const Treap* tr, int64_t s) noexcept nogil:
    cdef int64_t node
    if tr.left[s] != -1:
        node = tr.left[s]
        while tr.right[node] != -1:
            node = tr.right[node]
        return node
    node = s
    while tr.parent[node] != -1 and tr.left[tr.parent[node]] == node:
        node = tr.parent[node]
    return tr.parent[node]


cdef int64_t above(const Treap* tr, int64_t s) noexcept nogil:
    cdef int64_t node
    if tr.right[s] != -1:
        node = tr.right[s]
        while tr.left[node] != -1:
            node = tr.left[node]
        return node
    node = s
    while tr.parent[node] != -1 and tr.right[tr.parent[node]] == node:
        node = tr.parent[node]
    return tr.parent[node]


cdef bint record_conflict(const SegmentSet* sg, int64_t s, int64_t t, int64_t* found) noexcept nogil:
    """If segments s and t (t may be -1: none) meet illegally, found <- (s, t, kind)."""
    cdef int kind
    if s == -1 or t == -1:
        return False
    kind = conflict_kind(sg, s, t)
    if kind == NO_CONFLICT:
        return False
    found[0] = s
    found[1] = t
    found[2] = kind
    return True


cdef void sweep(const SegmentSet* sg, Treap* tr, const int64_t* events, int64_t n_events,
                int64_t* found) noexcept nogil:
    """Run the sweep over the sorted events; found <- (s, t, kind) of the first conflict met."""
    cdef int64_t e, s, lower, upper, met
    cdef int kind = NO_CONFLICT
    for e in range(n_events):
        s = events[e] >> 1
        if events[e] & 1:
            met = treap_insert(tr, sg, s, &kind)
            if met != -1:
                found[0] = s
                found[1] = met
                found[2] = kind
                return
            if (record_conflict(sg, s, below(tr, s), found)
                    or record_conflict(sg, s, above(tr, s), found)):
                return
        else:
            lower = below(tr, s)
            upper = above(tr, s)
            treap_remove(tr, s)
            if record_conflict(sg, lower, upper, found):
                return


def first_conflict(points, segments):
    """Find a pair of segments that meet other than at one node they share.

    Parameters
    ----------
    points : (P, 2) float64 array
        Node coordinates, pairwise distinct.
    segments : (S, 2) int64 array
        Node indices of each segment's ends; the two ends differ.

    Returns
    -------
    tuple of int
        ``(s, t, kind)``: the segment indices of one conflicting pair and the kind of conflict
        (1 crossing, 2 touching, 3 overlap; see ``CONFLICT_NAMES``), or ``(-1, -1, 0)`` when the
        segments meet only at shared nodes.
    """
    cdef const double[:, ::1] xy = np.ascontiguousarray(points, dtype=np.float64)
    cdef const int64_t[:, ::1] ends = np.ascontiguousarray(segments, dtype=np.int64)
    cdef int64_t n = ends.shape[0]
    cdef int64_t found[3]
    if n == 0:
        return (-1, -1, 0)
    x = np.asarray(xy[:, 0])
    y = np.asarray(xy[:, 1])
    first = np.asarray(ends[:, 0])
    second = np.asarray(ends[:, 1])
    swap = (x[first] > x[second]) | ((x[first] == x[second]) & (y[first] > y[second]))
    low_np = np.ascontiguousarray(np.where(swap, second, first))
    high_np = np.ascontiguousarray(np.where(swap, first, second))
    # Event 2 s + 1 inserts segment s at its low node, 2 s removes it at its high node. At a
    # common point removals go first, so that segments ending there never meet those starting.
    event_node = np.concatenate((high_np, low_np))
    event_code = np.concatenate((2 * np.arange(n, dtype=np.int64),
                                 2 * np.arange(n, dtype=np.int64) + 1))
    order = np.lexsort((event_code & 1, y[event_node], x[event_node]))
    cdef int64_t[::1] events = np.ascontiguousarray(event_code[order])
    cdef int64_t[::1] low = low_np
    cdef int64_t[::1] high = high_np
    cdef int64_t[::1] left = np.full(n, -1, dtype=np.int64)
    cdef int64_t[::1] right = np.full(n, -1, dtype=np.int64)
    cdef int64_t[::1] parent = np.full(n, -1, dtype=np.int64)
    # A fixed seed keeps runs reproducible; the balance only needs the priorities to look random.
    cdef uint64_t[::1] priority = np.random.default_rng(0x5EED).integers(
        0, np.iinfo(np.uint64).max, size=n, dtype=np.uint64, endpoint=True)
    cdef SegmentSet sg
    cdef Treap tr
    sg.xy = &xy[0, 0]
    sg.low = &low[0]
    sg.high = &high[0]
    tr.left = &left[0]
    tr.right = &right[0]
    tr.parent = &parent[0]
    tr.priority = &priority[0]
    tr.root = -1
    found[0] = -1
    found[1] = -1
    found[2] = NO_CONFLICT
    with nogil:
        sweep(&sg, &tr, &events[0], 2 * n, found)
    return (int(found[0]), int(found[1]), int(found[2]))


def containment_depth(points, loop_segments, loop_offsets, loop_boxes, queries, query_loop):
    """Count, for each query point, the loops that contain it (even-odd rule, exact).

    Parameters
    ----------
    points : (P, 2) float64 array
        Node coordinates.
    loop_segments : (S, 2) int64 array
        Node pairs of the loops' segments, grouped loop by loop.
    loop_offsets : (L + 1,) int64 array
        Loop ``k`` owns ``loop_segments[loop_offsets[k]:loop_offsets[k + 1]]``.
    loop_boxes : (L, 4) float64 array
        Bounding box ``(xmin, ymin, xmax, ymax)`` of each loop.
    queries : (Q, 2) float64 array
        Points to classify; none may lie on a loop it is tested against.
    query_loop : (Q,) int64 array
        A loop to leave out for each query (the loop the query point belongs to), or -1.

    Returns
    -------
    (Q,) int64 array
        Number of loops, other than the one left out, that contain each query point.
    """
    cdef const double[:, ::1] xy = np.ascontiguousarray(points, dtype=np.float64)
    cdef const int64_t[:, ::1] segs = np.ascontiguousarray(loop_segments, dtype=np.int64)
    cdef const int64_t[::1] offsets = np.ascontiguousarray(loop_offsets, dtype=np.int64)
    cdef const double[:, ::1] boxes = np.ascontiguousarray(loop_boxes, dtype=np.float64)
    cdef const double[:, ::1] q = np.ascontiguousarray(queries, dtype=np.float64)
    cdef const int64_t[::1] skip = np.ascontiguousarray(query_loop, dtype=np.int64)
    cdef int64_t n_queries = q.shape[0], n_loops = boxes.shape[0]
    depth_np = np.zeros(n_queries, dtype=np.int64)
    cdef int64_t[::1] depth = depth_np
    cdef int64_t i, k, j, a, b
    cdef double qx, qy, ay, by
    cdef bint inside
    with nogil:
        for i in range(n_queries):
            qx = q[i, 0]
            qy = q[i, 1]
            for k in range(n_loops):
                if (k == skip[i] or qx < boxes[k, 0] or qy < boxes[k, 1]
                        or qx > boxes[k, 2] or qy > boxes[k, 3]):
                    continue
                inside = False
                for j in range(offsets[k], offsets[k + 1]):
                    a = segs[j, 0]
                    b = segs[j, 1]
                    ay = xy[a, 1]
                    by = xy[b, 1]
                    # Half-open rule on y: a segment counts when it straddles the ray's line
                    # and passes to the right of the query point.
                    if ay <= qy < by:
                        if orient2d(xy[a, 0], ay, xy[b, 0], by, qx, qy) > 0.0:
                            inside = not inside
                    elif by <= qy < ay:
                        if orient2d(xy[a, 0], ay, xy[b, 0], by, qx, qy) < 0.0:
                            inside = not inside
                if inside:
                    depth[i] += 1
    return depth_np
