"""Reference trajectory of the simulation study, Sect. 5 of the paper:
psi_d = 0, z_d = t/8, x_d = sin(pi t/9), y_d = cos(pi t/9), with their derivatives
(Assumption 1 requires eta_d and eta_d_dot for i = 3..6)."""
from __future__ import annotations

import math

OMEGA = math.pi / 9.0  # rad/s, angular rate of the horizontal circle


def paper_reference(t: float) -> tuple[tuple[float, float, float, float], tuple[float, float, float, float]]:
    """((psi_d, z_d, x_d, y_d) [rad, m], their time derivatives [rad/s, m/s]) at time t [s]."""
    s, c = math.sin(OMEGA * t), math.cos(OMEGA * t)
    return (0.0, t / 8.0, s, c), (0.0, 1.0 / 8.0, OMEGA * c, -OMEGA * s)
