"""Relative-threshold event trigger, eqs. (16) and (27)."""
from __future__ import annotations

import numpy as np


def transmit(beta, u_a, mu, s2, first: bool):
    """Channels whose trigger fires: |beta - u_a| >= mu*|u_a| + s2; the first sample always does."""
    if first:
        return np.ones(np.shape(beta), dtype=bool)
    return np.abs(beta - u_a) >= mu * np.abs(u_a) + s2
