"""Fuzzy logic system of Sect. 2.2: Gaussian memberships, product inference, centre-average
defuzzification, y(x) = Xi^T phi(x).

The controller needs only phi^T phi (eqs. 11, 14), because the weights are folded into the
single estimate Gamma_hat = ||Xi*||^2. With a full grid of rules (every combination of the
memberships of each input), the normalised product basis factorises over the inputs, so
phi^T phi = prod_j (sum_l mu_jl^2) / (sum_l mu_jl)^2, without building the N-rule vector.
"""
from __future__ import annotations

import itertools

import numpy as np

from fmu_common.accel import python_function

from . import kernels as K

_ratio = python_function(K.membership_ratio)


def memberships(x, centers, width):
    """Gaussian membership grades, shape (..., n_centres)."""
    c = np.asarray(centers, dtype=float)
    d = (np.asarray(x, dtype=float)[..., None] - c) / width
    return np.exp(-0.5 * d * d)


def basis_square_norm(x, centers, width):
    """phi(x)^T phi(x) for inputs x of shape (..., n_inputs); returns shape (...). The product
    over the inputs of kernels.membership_ratio, which the controller runs."""
    c = tuple(float(v) for v in centers)
    w = float(width)
    ratio = np.vectorize(lambda v: _ratio(float(v), c, 0, len(c), w), otypes=[float])
    return np.prod(ratio(np.asarray(x, dtype=float)), axis=-1)


def basis(x, centers, width):
    """The full normalised basis vector phi(x) of the rule grid (reference implementation)."""
    mu = memberships(x, centers, width)  # (n_inputs, n_centres)
    w = np.array([np.prod(combo) for combo in itertools.product(*mu)])
    return w / w.sum()
