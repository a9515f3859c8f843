"""Relative-threshold event trigger, eqs. (16) and (27), in array form (kernels.fires)."""
from __future__ import annotations

import numpy as np

from fmu_common.accel import python_function

from . import kernels as K

_fires = np.vectorize(python_function(K.fires), otypes=[bool])


def transmit(beta, u_a, mu, s2, first: bool):
    """Channels whose trigger fires: |beta - u_a| >= mu*|u_a| + s2; the first sample always does."""
    if first:
        return np.ones(np.shape(beta), dtype=bool)
    return _fires(beta, u_a, mu, s2)[()]
