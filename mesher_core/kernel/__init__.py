"""Triangulation kernel of the mesher: compiled, private, imported by the engines.

``_predicates_cy``
    Adaptive exact ``orient2d`` and ``incircle`` (Shewchuk's floating-point expansions): the
    sign is always exact, the fast path costs a few flops over the naive formula.
``_cdt_cy``
    :class:`Triangulation`, an incremental constrained Delaunay triangulation (Bowyer-Watson with
    ghost triangles, segment recovery by flips, even-odd classification, protected triangles,
    vertex removal), with a C-level API in ``_cdt_cy.pxd`` for the other Cython modules.

This module imports nothing: the engines import the extension they need.
"""
