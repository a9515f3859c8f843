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


def memberships(x, centers, width):
    """Gaussian membership grades, shape (..., n_centres)."""
    c = np.asarray(centers, dtype=float)
    d = (np.asarray(x, dtype=float)[..., None] - c) / width
    return np.exp(-0.5 * d * d)


def _scaled_memberships(x, centers, width):
    """Memberships divided by the largest one of each input: the normalised basis is unchanged,
    and far from the centres the grades no longer underflow to 0/0."""
    c = np.asarray(centers, dtype=float)
    d = (np.asarray(x, dtype=float)[..., None] - c) / width
    d2 = d * d
    return np.exp(-0.5 * (d2 - d2.min(axis=-1, keepdims=True)))


def basis_square_norm(x, centers, width):
    """phi(x)^T phi(x) for inputs x of shape (..., n_inputs); returns shape (...)."""
    mu = _scaled_memberships(x, centers, width)
    return np.prod((mu * mu).sum(axis=-1) / mu.sum(axis=-1) ** 2, axis=-1)


def basis(x, centers, width):
    """The full normalised basis vector phi(x) of the rule grid (reference implementation)."""
    mu = memberships(x, centers, width)  # (n_inputs, n_centres)
    w = np.array([np.prod(combo) for combo in itertools.product(*mu)])
    return w / w.sum()
