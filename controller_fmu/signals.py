"""Elementary signals of the design."""
from __future__ import annotations

import numpy as np


def sig(x, n: float):
    """sig(x)^n = sign(x)*|x|^n, the paper's fractional power of an odd ratio n = n1/n2.

    Written this way because x**n of a negative float is complex (or nan) in floating point."""
    return np.sign(x) * np.abs(x) ** n
