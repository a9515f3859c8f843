"""Scalar kernels of the plant: the mathematics of plant_fmu.dynamics, eqs. (1)-(3) of the paper.

Paper: "Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV
with Actuator Faults", Int. J. Fuzzy Systems (2022), Sect. 2.1, Sect. 5, Table 1.

Written once, on floats and flat sequences (NumPy arrays under numba, lists in plain Python),
and compiled by numba when it is available (fmu_common.accel); otherwise it runs as it is.
State x (12): eta = (phi, theta, psi, z, x, y), then eta_dot; with actuation = "rotors" (16) the
four motor thrusts s_1..s_4 [N] follow. The inputs of a step are one tuple
v = (tau_T, tau_phi, tau_theta, tau_psi, u_4, u_5, u_6) of N_INPUTS floats; P holds the
parameters (pack_parameters; offsets below). The last row of the work array W receives the rotor
outputs r (N_R): the thrusts actually produced, f_1..f_4 [N], and 1.0 when the mixer had to
reduce the commanded wrench (in a row of W, so the channel path's calls keep their arguments).

Keep everything the kernels call in this file: the numba cache is keyed on its content.
"""
from __future__ import annotations

import math

from fmu_common.accel import entry, helper, types

from .parameters import ACTUATIONS, N_ROTORS, PLANT_FORMS, PlantParameters

N_X = 12  # rigid-body states
N_XR = N_X + N_ROTORS  # with the motor thrusts s_1..s_4 (actuation = "rotors")
N_INPUTS = 7
N_R = N_ROTORS + 1  # rotor outputs: f_1..f_4, mixer-saturated flag
N_W = 10  # rows (of N_XR) of W: scratch q, u, k1..k4, xs, rotor scratch, rotor wrench; rotor outputs r
R_ROW = N_W - 1
# per-channel vectors (6 entries each), then scalars
_RHO, _TRHO, _BAMP, _BFREQ, _BPHASE, _BONSET, _DDIV, _DPHASE, _GI, _DAMP = (6 * k for k in range(10))
(_MG, _F1A, _F1B, _F2A, _F2B, _F3, _TMIN, _TMAX, _QRP, _QPSI, _FORM, _NSUB) = range(60, 72)
# rotors: per-rotor vectors (4 entries each), then scalars
(_RX, _RY, _RS, _MPHI, _MTHETA, _MPSI, _RRHO, _RTRHO, _RSTUCK, _RB, _RTB) = (72 + 4 * k for k in range(11))
(_ACT, _FMAX, _KM, _TAUM, _A) = range(116, 121)
N_P = 121
CHANNEL_FORM = float(PLANT_FORMS.index("channel"))
ROTORS = float(ACTUATIONS.index("rotors"))


def pack_parameters(p: PlantParameters) -> list[float]:
    """The flat parameter list P of the kernels. The coefficients of f_i (eq. 2) are the
    products the former formulation formed first, so every value is the same; so is each
    disturbance amplitude d_scale*d_amp_i (d_amp_i = 1 by default: an exact product)."""
    P = []
    d_amp = [p.d_scale * a for a in p.d_amp]
    for v in (p.rho, p.t_rho, p.b_amp, p.b_freq, p.b_phase, p.b_onset, p.d_div, p.d_phase, p.g_i, d_amp):
        P += [float(x) for x in v]
    P += [p.m * p.g, (p.Iy - p.Iz) / p.Ix, p.Jr / p.Ix * p.varpi_r, (p.Iz - p.Ix) / p.Iy,
          p.Jr / p.Iy * p.varpi_r, (p.Ix - p.Iy) / p.Iz, p.tau_T_min, p.tau_T_max,
          min(p.tau_rp_max, p.torque_max), min(p.tau_psi_max, p.torque_max),
          float(PLANT_FORMS.index(p.form)), float(p.n_sub)]
    # Mixer: f_j = tau_T/4 + M_phi_j tau_phi + M_theta_j tau_theta + M_psi_j tau_psi, the inverse of
    # the wrench map (T, a tau_phi, a tau_theta, tau_psi) = (sum f, sum y f, -sum x f, k_m sum s f).
    # Its rows are orthogonal for both layouts, so each coefficient is row_j / |row|^2.
    geo = p.rotor_geometry
    xs, ys, ss = ([g[k] for g in geo] for k in range(3))
    syy = sum(y * y for y in ys)
    sxx = sum(x * x for x in xs)
    P += xs + ys + ss
    P += [p.a * y / syy for y in ys] + [-p.a * x / sxx for x in xs] + [s / (N_ROTORS * p.k_m) for s in ss]
    P += list(p.rho_r) + list(p.t_rho_r) + list(p.t_stuck) + list(p.b_r) + list(p.t_b_r)
    P += [float(ACTUATIONS.index(p.actuation)), p.f_max, p.k_m, p.tau_motor, p.a]
    assert len(P) == N_P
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
    """Disturbance d_i(t) = d_scale*d_amp_i*sin(pi*t/d_div_i + d_phase_i), Table 1 (d_amp_i = 1)."""
    d = P[_DAMP + i]
    if d == 0.0:
        return 0.0
    return d * math.sin(math.pi * t / P[_DDIV + i] + P[_DPHASE + i])


# ----------------------------------------------------------------------------- inputs
@helper
def saturate(P, v, q):
    """Physical limits into q = (T, tau_phi, tau_theta, tau_psi, u_4, u_5, u_6): thrust in
    [tau_T_min, tau_T_max], tau_phi and tau_theta in +-tau_rp_max, tau_psi in +-tau_psi_max (each
    also within +-torque_max, the deprecated alias); the virtual forces are not limited."""
    q[0] = min(max(v[0], P[_TMIN]), P[_TMAX])
    tm = P[_QRP]
    q[1] = min(max(v[1], -tm), tm)
    q[2] = min(max(v[2], -tm), tm)
    tm = P[_QPSI]
    q[3] = min(max(v[3], -tm), tm)
    for j in range(4, 7):
        q[j] = v[j]


# ----------------------------------------------------------------------------- rotors
@helper
def _scale_limit(p, d, hi, k):
    """Largest k' <= k, k' >= 0, with p + k'*d in [0, hi] (p itself in [0, hi])."""
    e = p + k * d
    if d > 0.0 and e > hi:
        k = (hi - p) / d
    elif d < 0.0 and e < 0.0:
        k = -p / d
    return max(k, 0.0)


@helper
def mix(P, q, c):
    """Mixer: the saturated commands q = (tau_T, tau_phi, tau_theta, tau_psi, ...) to rotor thrust
    commands c_1..c_4 in [0, f_max]. Returns 1.0 when it had to change the commanded wrench, or
    when a rotor command sits at 0 or f_max (within 1e-9 f_max): a controller that saturates its
    own commands to fit (the flight profile does) keeps rotors at their limit without the mixer
    changing anything, and such a rotor has no authority left either.

    Allocation when the rotors saturate (priority thrust > roll/pitch > yaw):
    1. thrust: tau_T clipped to [0, 4 f_max], shared equally (tau_T/4 each);
    2. roll/pitch: their part of every rotor scaled by the largest k_rp in [0, 1] that keeps every
       rotor in [0, f_max] (the direction of the roll/pitch moment is kept, its size reduced);
    3. yaw: its part scaled by the largest k_psi in [0, 1] that keeps every rotor in [0, f_max]
       on top of steps 1-2 (yaw gets what is left)."""
    fmax = P[_FMAX]
    T = min(max(q[0], 0.0), 4.0 * fmax)
    sat = 0.0 if T == q[0] else 1.0
    base = 0.25 * T
    k_rp = 1.0
    for j in range(4):
        k_rp = _scale_limit(base, P[_MPHI + j] * q[1] + P[_MTHETA + j] * q[2], fmax, k_rp)
    k_psi = 1.0
    for j in range(4):
        p = base + k_rp * (P[_MPHI + j] * q[1] + P[_MTHETA + j] * q[2])
        k_psi = _scale_limit(min(max(p, 0.0), fmax), P[_MPSI + j] * q[3], fmax, k_psi)
    for j in range(4):
        f = base + k_rp * (P[_MPHI + j] * q[1] + P[_MTHETA + j] * q[2]) + k_psi * (P[_MPSI + j] * q[3])
        c[j] = min(max(f, 0.0), fmax)  # against roundoff at the bounds
        if c[j] <= 1e-9 * fmax or c[j] >= (1.0 - 1e-9) * fmax:
            sat = 1.0
    if k_rp < 1.0 or k_psi < 1.0:
        sat = 1.0
    return sat


@helper
def rotor_thrusts(P, t, x, c, f):
    """Thrusts produced at t, f_j = clip(rho_r_j(t)*s_j + b_r_j(t), 0, f_max), into f[4..7].
    s_j: the motor state x[12 + j] with a motor lag or once stuck, else the command c_j."""
    fmax = P[_FMAX]
    lag = P[_TAUM] > 0.0
    for j in range(4):
        s = x[N_X + j] if (lag or t >= P[_RSTUCK + j]) else c[j]
        rho = P[_RRHO + j] if t >= P[_RTRHO + j] else 1.0
        b = P[_RB + j] if t >= P[_RTB + j] else 0.0
        f[4 + j] = min(max(rho * s + b, 0.0), fmax)


@helper
def rotor_wrench(P, f, w):
    """The commands of eq. (1) equivalent to the rotor thrusts f[4..7], into w = (T, tau_phi [N],
    tau_theta [N], tau_psi [N m], 0, 0, 0): T = sum f, a tau_phi = sum y f, a tau_theta = -sum x f,
    tau_psi = k_m sum s f."""
    T = 0.0
    mx = 0.0
    my = 0.0
    mz = 0.0
    for j in range(4):
        fj = f[4 + j]
        T += fj
        mx += P[_RY + j] * fj
        my -= P[_RX + j] * fj
        mz += P[_RS + j] * fj
    w[0] = T
    w[1] = mx / P[_A]
    w[2] = my / P[_A]
    w[3] = P[_KM] * mz
    w[4] = 0.0
    w[5] = 0.0
    w[6] = 0.0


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
def derivative_rotors(P, t, x, u, dx, rc, w):
    """dx/dt (16 states) with rotors: rc[0..3] holds the mixer's commands, rc[4..7] receives the
    thrusts produced, w (7) their wrench, which drives eq. (1) as the commands would."""
    rotor_thrusts(P, t, x, rc, rc)
    rotor_wrench(P, rc, w)
    derivative(P, t, x, w, u, dx)
    tau = P[_TAUM]
    for j in range(4):  # first-order motor lag; a stuck motor holds its thrust
        lag = tau > 0.0 and t < P[_RSTUCK + j]
        dx[N_X + j] = (rc[j] - x[N_X + j]) / tau if lag else 0.0


@helper
def faulted_inputs(P, t, x, v, u_f, b, W):
    """Faulted inputs u_f = rho*u + b and bias values b at time t, for state x and inputs v."""
    q, u = W[0], W[1]
    saturate(P, v, q)
    channel_inputs(P, x, q, u)
    for i in range(6):
        b[i] = bias(P, i, t)
        u_f[i] = rho_at(P, i, t) * u[i] + b[i]


@helper
def faulted_inputs_rotors(P, t, x, v, u_f, b, W):
    """faulted_inputs with rotors: u_f and b from the wrench of the thrusts produced, and those
    thrusts and the mixer flag into W[R_ROW] (r, N_R entries)."""
    q, u, rc, w, r = W[0], W[1], W[7], W[8], W[R_ROW]
    saturate(P, v, q)
    r[4] = mix(P, q, rc)
    rotor_thrusts(P, t, x, rc, rc)
    rotor_wrench(P, rc, w)
    for j in range(4):
        r[j] = rc[4 + j]
    channel_inputs(P, x, w, u)
    for i in range(6):
        b[i] = bias(P, i, t)
        u_f[i] = rho_at(P, i, t) * u[i] + b[i]


def _step(P, x, t, h, v, u_f, b, W):
    """x from t to t + h in place (classical RK4, n_sub sub-steps, inputs v held), then u_f and b
    at t + h. W: N_W scratch rows of N_XR (7 used here)."""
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


def _step_rotors(P, x, t, h, v, u_f, b, W):
    """_step with rotors (actuation = "rotors"): x has N_XR states; the mixer runs once (the
    inputs are held); then u_f, b and the rotor outputs W[R_ROW] at t + h."""
    q, u, k1, k2, k3, k4, xs, rc, w = W[0], W[1], W[2], W[3], W[4], W[5], W[6], W[7], W[8]
    saturate(P, v, q)
    mix(P, q, rc)
    no_lag = P[_TAUM] == 0.0
    n = int(P[_NSUB])
    dt = h / n
    half = 0.5 * dt
    sixth = dt / 6.0
    for k in range(n):
        tk = t + k * dt
        if no_lag:  # the motor state records the thrust it follows, until stuck
            for j in range(4):
                if tk < P[_RSTUCK + j]:
                    x[N_X + j] = rc[j]
        derivative_rotors(P, tk, x, u, k1, rc, w)
        for j in range(N_XR):
            xs[j] = x[j] + half * k1[j]
        derivative_rotors(P, tk + half, xs, u, k2, rc, w)
        for j in range(N_XR):
            xs[j] = x[j] + half * k2[j]
        derivative_rotors(P, tk + half, xs, u, k3, rc, w)
        for j in range(N_XR):
            xs[j] = x[j] + dt * k3[j]
        derivative_rotors(P, tk + dt, xs, u, k4, rc, w)
        for j in range(N_XR):
            x[j] = x[j] + sixth * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    faulted_inputs_rotors(P, t + h, x, v, u_f, b, W)


def _outputs(P, t, x, v, u_f, b, W):
    faulted_inputs(P, t, x, v, u_f, b, W)


def _outputs_rotors(P, t, x, v, u_f, b, W):
    faulted_inputs_rotors(P, t, x, v, u_f, b, W)


# Entry points, called from Python (compiled at import under numba). The rotor actuation has its
# own, so the channel path runs the code it ran before issue 8.
_t = types()
if _t is None:
    step, outputs, step_rotors, outputs_rotors = _step, _outputs, _step_rotors, _outputs_rotors
else:
    _vec = _t.float64[::1]
    _inputs = _t.UniTuple(_t.float64, N_INPUTS)
    _step_sig = _t.void(_vec, _vec, _t.float64, _t.float64, _inputs, _vec, _vec, _t.float64[:, ::1])
    _outputs_sig = _t.void(_vec, _t.float64, _vec, _inputs, _vec, _vec, _t.float64[:, ::1])
    step = entry(_step_sig)(_step)
    outputs = entry(_outputs_sig)(_outputs)
    step_rotors = entry(_step_sig)(_step_rotors)
    outputs_rotors = entry(_outputs_sig)(_outputs_rotors)
