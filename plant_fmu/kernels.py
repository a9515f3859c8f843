"""Scalar kernels of the plant: the mathematics of plant_fmu.dynamics, eqs. (1)-(3) of the paper.

Paper: "Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV
with Actuator Faults", Int. J. Fuzzy Systems (2022), Sect. 2.1, Sect. 5, Table 1.

Written once, on floats and flat sequences (NumPy arrays under numba, lists in plain Python),
and compiled by numba when it is available (fmu_common.accel); otherwise it runs as it is.
State x (12): eta = (phi, theta, psi, z, x, y), then eta_dot. The inputs of a step are one tuple
v = (tau_T, tau_phi, tau_theta, tau_psi, u_4, u_5, u_6) of N_INPUTS floats; P holds the
parameters (pack_parameters; offsets below).

Keep everything the kernels call in this file: the numba cache is keyed on its content.
"""
from __future__ import annotations

import math

from fmu_common.accel import entry, helper, types

from .parameters import PLANT_FORMS, PlantParameters

N_X = 12
N_INPUTS = 7
# per-channel vectors (6 entries each), then scalars
_RHO, _TRHO, _BAMP, _BFREQ, _BPHASE, _BONSET, _DDIV, _DPHASE, _GI = (6 * k for k in range(9))
(_DSCALE, _MG, _F1A, _F1B, _F2A, _F2B, _F3, _TMIN, _TMAX, _QMAX, _FORM, _NSUB) = range(54, 66)
N_P = 66
CHANNEL_FORM = float(PLANT_FORMS.index("channel"))


def pack_parameters(p: PlantParameters) -> list[float]:
    """The flat parameter list P of the kernels. The coefficients of f_i (eq. 2) are the
    products the former formulation formed first, so every value is the same."""
    P = []
    for v in (p.rho, p.t_rho, p.b_amp, p.b_freq, p.b_phase, p.b_onset, p.d_div, p.d_phase, p.g_i):
        P += [float(x) for x in v]
    P += [p.d_scale, p.m * p.g, (p.Iy - p.Iz) / p.Ix, p.Jr / p.Ix * p.varpi_r, (p.Iz - p.Ix) / p.Iy,
          p.Jr / p.Iy * p.varpi_r, (p.Ix - p.Iy) / p.Iz, p.tau_T_min, p.tau_T_max, p.torque_max,
          float(PLANT_FORMS.index(p.form)), float(p.n_sub)]
    return [float(x) for x in P]


# ----------------------------------------------------------------------------- faults (Table 1)
@helper
def rho_at(P, i, t):
    """Effectiveness rho_i(t): rho_i from its onset t_rho_i, 1 before."""
    return P[_RHO + i] if t >= P[_TRHO + i] else 1.0


@helper
def bias(P, i, t):
    """Bias fault b_i(t) = b_amp*sin(b_freq*t + b_phase) from its onset, 0 before."""
    if t < P[_BONSET + i]:
        return 0.0
    return P[_BAMP + i] * math.sin(P[_BFREQ + i] * t + P[_BPHASE + i])


@helper
def disturbance(P, i, t):
    """Disturbance d_i(t) = d_scale*sin(pi*t/d_div_i + d_phase_i), Table 1."""
    d = P[_DSCALE]
    if d == 0.0:
        return 0.0
    return d * math.sin(math.pi * t / P[_DDIV + i] + P[_DPHASE + i])


# ----------------------------------------------------------------------------- inputs
@helper
def saturate(P, v, q):
    """Physical limits into q = (T, tau_phi, tau_theta, tau_psi, u_4, u_5, u_6): thrust in
    [tau_T_min, tau_T_max], torques in +-torque_max (the virtual forces are not limited)."""
    q[0] = min(max(v[0], P[_TMIN]), P[_TMAX])
    tm = P[_QMAX]
    for j in range(1, 4):
        q[j] = min(max(v[j], -tm), tm)
    for j in range(4, 7):
        q[j] = v[j]


@helper
def channel_inputs(P, x, q, u):
    """Commanded (fault-free) channel inputs u_1..u_6 of eqs. (2)-(3) into u, from the saturated
    inputs q; "channel" form: u4..u6 are the virtual forces, whatever the attitude."""
    u[0] = q[1]
    u[1] = q[2]
    u[2] = q[3]
    if P[_FORM] == CHANNEL_FORM:
        u[3] = q[4]
        u[4] = q[5]
        u[5] = q[6]
        return
    phi, theta, psi = x[0], x[1], x[2]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    T = q[0]
    u[3] = T * cphi * cth - P[_MG]  # eq. (3): gravity-compensated vertical force
    u[4] = T * (cphi * sth * cpsi + sphi * spsi)
    u[5] = T * (cphi * sth * spsi - sphi * cpsi)


@helper
def derivative(P, t, x, q, u, dx):
    """dx/dt of eqs. (1)-(3) into dx, at time t, for the saturated inputs q (u: scratch)."""
    channel_inputs(P, x, q, u)
    phid, thd, psid = x[6], x[7], x[8]
    # eq. (2): attitude nonlinearity f_i (inertia coupling and rotor gyroscopic term)
    f1 = P[_F1A] * thd * psid + P[_F1B] * thd
    f2 = P[_F2A] * phid * psid - P[_F2B] * phid
    f3 = P[_F3] * phid * thd
    for i in range(6):
        u_f = rho_at(P, i, t) * u[i] + bias(P, i, t)  # eqs. (2)-(3): u_f = rho*u + b
        f = f1 if i == 0 else f2 if i == 1 else f3 if i == 2 else 0.0
        dx[i] = x[6 + i]
        dx[6 + i] = P[_GI + i] * u_f + f + disturbance(P, i, t)


@helper
def faulted_inputs(P, t, x, v, u_f, b, W):
    """Faulted inputs u_f = rho*u + b and bias values b at time t, for state x and inputs v."""
    q, u = W[0], W[1]
    saturate(P, v, q)
    channel_inputs(P, x, q, u)
    for i in range(6):
        b[i] = bias(P, i, t)
        u_f[i] = rho_at(P, i, t) * u[i] + b[i]


def _step(P, x, t, h, v, u_f, b, W):
    """x from t to t + h in place (classical RK4, n_sub sub-steps, inputs v held), then u_f and b
    at t + h. W: 7 scratch rows of N_X."""
    q, u, k1, k2, k3, k4, xs = W[0], W[1], W[2], W[3], W[4], W[5], W[6]
    saturate(P, v, q)
    n = int(P[_NSUB])
    dt = h / n
    half = 0.5 * dt
    sixth = dt / 6.0
    for k in range(n):
        tk = t + k * dt
        derivative(P, tk, x, q, u, k1)
        for j in range(N_X):
            xs[j] = x[j] + half * k1[j]
        derivative(P, tk + half, xs, q, u, k2)
        for j in range(N_X):
            xs[j] = x[j] + half * k2[j]
        derivative(P, tk + half, xs, q, u, k3)
        for j in range(N_X):
            xs[j] = x[j] + dt * k3[j]
        derivative(P, tk + dt, xs, q, u, k4)
        for j in range(N_X):
            x[j] = x[j] + sixth * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    faulted_inputs(P, t + h, x, v, u_f, b, W)


def _outputs(P, t, x, v, u_f, b, W):
    faulted_inputs(P, t, x, v, u_f, b, W)


# Entry points, called from Python (compiled at import under numba).
_t = types()
if _t is None:
    step, outputs = _step, _outputs
else:
    _vec = _t.float64[::1]
    _inputs = _t.UniTuple(_t.float64, N_INPUTS)
    step = entry(_t.void(_vec, _vec, _t.float64, _t.float64, _inputs, _vec, _vec, _t.float64[:, ::1]))(_step)
    outputs = entry(_t.void(_vec, _t.float64, _vec, _inputs, _vec, _vec, _t.float64[:, ::1]))(_outputs)
