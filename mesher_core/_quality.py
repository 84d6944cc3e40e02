"""STUB: replaced by the quality module."""
def cell_quality(mesh): raise NotImplementedError
def quality(mesh, tolerance=0.6): raise NotImplementedError
