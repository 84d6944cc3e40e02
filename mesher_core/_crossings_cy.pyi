import numpy as np
import numpy.typing as npt

CONFLICT_NAMES: dict[int, str]

def first_conflict(points: npt.ArrayLike, segments: npt.ArrayLike) -> tuple[int, int, int]: ...
def containment_depth(points: npt.ArrayLike, loop_segments: npt.ArrayLike,
                      loop_offsets: npt.ArrayLike, loop_boxes: npt.ArrayLike,
                      queries: npt.ArrayLike, query_loop: npt.ArrayLike) -> np.ndarray: ...
