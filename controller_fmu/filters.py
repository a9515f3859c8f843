"""Command filters: the finite-time filter of eq. (4) and the baselines' filters, in array form
(the scalar kernels in kernels.py are what the controller runs).

Each returns the derivatives (eps1_dot, eps2_dot) of the filter state, whose outputs are
alpha1c = eps1 and alpha1c_dot = eps2 (eq. 4 and Sect. 3.2).
"""
from __future__ import annotations

import numpy as np

from fmu_common.accel import python_function

from . import kernels as K

_ftf = np.vectorize(python_function(K.finite_time_filter_dot), otypes=[float])
_lin = np.vectorize(python_function(K.linear_filter_dot), otypes=[float])
_first = np.vectorize(python_function(K.first_order_filter_dot), otypes=[float])


def finite_time_filter(eps1, eps2, alpha1, R, L1, L2):
    """Eq. (4): eps1' = eps2, eps2' = (-L1*atan(eps1 - alpha1) - L2*atan(R*eps2)) / R^2."""
    return eps2, _ftf(eps1, eps2, alpha1, R, L1, L2)[()]


def linear_filter(eps1, eps2, alpha1, R, L1, L2):
    """CFB baseline: eq. (4) linearised at the origin (atan(x) ~ x), the usual second-order
    command filter eps2' = -omega^2 (eps1 - alpha1) - 2 zeta omega eps2 with
    omega^2 = L1/R^2 and 2 zeta omega = L2/R, so the design parameters are identical."""
    return eps2, _lin(eps1, eps2, alpha1, R, L1, L2)[()]


def first_order_filter(eps1, alpha1, R):
    """DSC baseline: R*alpha1c' = alpha1 - alpha1c, time constant R (identical to eq. 4's R)."""
    return _first(eps1, alpha1, R)[()]
