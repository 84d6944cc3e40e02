"""Isotropic frontal rows of the Frontal Delaunay Method (paper section 3.3)."""

from ._relief import (FLAT_CORNER_CLEANUP_ANGLE, relieve_obtuse_cells, remove_flat_corners,
                      remove_spikes)
from ._rows_cy import CLOSE_ANGLE, CONSTANTS, MAX_CLOSING_ROWS, FrontalRows

__all__ = ["CLOSE_ANGLE", "CONSTANTS", "FLAT_CORNER_CLEANUP_ANGLE", "MAX_CLOSING_ROWS",
           "FrontalRows", "relieve_obtuse_cells", "remove_flat_corners", "remove_spikes"]
