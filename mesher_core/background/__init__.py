"""Background mesh of the Frontal Delaunay Method: spacing field and illicit-liaison repair."""

from ._background import Background, boundary_spacing, build_background

__all__ = ["Background", "boundary_spacing", "build_background"]
