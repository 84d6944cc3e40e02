# cython: language_level=3
"""Stable argsort of mesh edges by their end nodes, in linear time (for the quality report's
neighbour pairs and the writers' edge tables)."""

import numpy as np


def edge_order(const long long[:] low, const long long[:] high, Py_ssize_t n_points):
    """``np.argsort(low * n_points + high, kind="stable")`` for ``0 <= low, high < n_points``.

    A counting sort by ``low`` (which keeps the input order within a node), then an insertion
    sort by ``high`` within each node's few edges: O(edges + nodes) instead of a comparison
    sort's O(edges log edges).
    """
    cdef Py_ssize_t n = low.shape[0], i, j, start, stop, node
    if high.shape[0] != n:
        raise ValueError("low and high must have the same length")
    for i in range(n):
        if not (0 <= low[i] < n_points and 0 <= high[i] < n_points):
            raise ValueError("edge end out of range")
    counts_array = np.zeros(n_points + 1, dtype=np.int64)
    order_array = np.empty(n, dtype=np.int64)
    cdef long long[:] starts = counts_array
    cdef long long[:] order = order_array
    cdef long long item, key
    for i in range(n):
        starts[low[i] + 1] += 1
    for node in range(n_points):
        starts[node + 1] += starts[node]
    # starts[node] is where node's edges begin; fill them in input order (stable).
    fill_array = counts_array[:n_points].copy()
    cdef long long[:] fill = fill_array
    for i in range(n):
        node = low[i]
        order[fill[node]] = i
        fill[node] += 1
    for node in range(n_points):
        start, stop = starts[node], starts[node + 1]
        for i in range(start + 1, stop):
            item = order[i]
            key = high[item]
            j = i - 1
            while j >= start and high[order[j]] > key:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = item
    return order_array
