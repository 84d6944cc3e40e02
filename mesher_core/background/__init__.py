"""Background mesh of the Frontal Delaunay Method: spacing field and illicit-liaison repair."""

from ._background import Background, boundary_spacing, build_background
from ._spacing_cy import GRADIENT_LIMIT

__all__ = ["Background", "GRADIENT_LIMIT", "boundary_spacing", "build_background"]
