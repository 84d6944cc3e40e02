import numpy as np
from numpy.typing import NDArray
from typing import Sequence

from mesher_core.background._spacing_cy import SpacingField
from mesher_core.kernel._cdt_cy import Triangulation

GOOD_RATIO: float
GOOD_SIZE: float
SPLIT_FACTOR: float
UNMESHED_FACTOR: float
CLIP_MARGIN: float
MAX_SEARCH: int
BOUNDARY_CLEARANCE: float
CLOSE_ANGLE: float
CLOSE_MIN_RADIUS: float
MAX_CLOSING_ROWS: int
CONSTANTS: dict[str, float]

class FrontalRows:
    rows: int
    nodes: int
    discarded: int
    merged: int
    splits: int
    failed: int
    closing_rows: int
    def __init__(self, tri: Triangulation, spacing: SpacingField, tolerance: float,
                 frontal_curves: Sequence[bool],
                 reopened: NDArray[np.int64] | None = ...) -> None: ...
    def row(self, closing: bool = ..., rescan: bool = ...) -> int: ...
    def prepare_restart(self) -> int: ...
    def layers_sealed(self) -> None: ...
    def obtuse_triangles(self, angle: float = ...) -> NDArray[np.int64]: ...
