"""Array type aliases shared by every stage (numpy-typing ``NDArray`` of one dtype)."""

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Float32Array = NDArray[np.float32]
IntArray = NDArray[np.intp]
Int64Array = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = ["BoolArray", "Float32Array", "FloatArray", "Int64Array", "IntArray"]
