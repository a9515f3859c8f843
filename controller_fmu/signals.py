"""Elementary signals of the design (array form of the scalar kernels in kernels.py)."""
from __future__ import annotations

import numpy as np

from fmu_common.accel import python_function

from . import kernels as K

_sig = np.vectorize(python_function(K.sig), otypes=[float])


def sig(x, n: float):
    """sig(x)^n = sign(x)*|x|^n, the paper's fractional power of an odd ratio n = n1/n2.

    Written this way because x**n of a negative float is complex (or nan) in floating point."""
    return _sig(x, n)[()]
