"""Isotropic frontal rows of the Frontal Delaunay Method (paper section 3.3)."""

from ._rows_cy import CONSTANTS, FrontalRows

__all__ = ["CONSTANTS", "FrontalRows"]
