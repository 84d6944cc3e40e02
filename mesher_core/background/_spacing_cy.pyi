import numpy as np
from numpy.typing import ArrayLike, NDArray

from mesher_core.kernel._cdt_cy import Triangulation

GRADIENT_LIMIT: float

class SpacingField:
    def __init__(self, background: Triangulation, h: ArrayLike, exponent: float = ...,
                 gradient_limit: float = ...) -> None: ...
    def __call__(self, points: ArrayLike) -> NDArray[np.float64]: ...
    def gradient(self, points: ArrayLike) -> NDArray[np.float64]: ...
