import numpy as np

def format_rows(literals: list[bytes], kinds: np.ndarray, index: np.ndarray,
                ints: np.ndarray, floats: np.ndarray,
                float_text: bytes | None = None) -> bytes: ...
