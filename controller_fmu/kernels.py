"""Scalar kernels of the controller: the mathematics of controller_fmu.core, channel by channel.

Paper: "Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV
with Actuator Faults", Int. J. Fuzzy Systems (2022), Sect. 3, eqs. (4)-(28).

Written once, on floats and flat sequences (NumPy arrays under numba, lists in plain Python),
with the operations in the order of the former NumPy formulation, and compiled by numba when it
is available (fmu_common.accel); otherwise it runs as it is. Channels i = 0..5 are
(phi, theta, psi, z, x, y). Everything the kernels read is in four flat sequences:

- P, the parameters (pack_parameters; offsets _R.. below, 6 entries per channel vector),
- X, the continuous state (offsets _EPS1.., N_STATES entries),
- s, the sample (eta, eta_dot, ref, ref_dot) as one tuple of N_SAMPLE floats,
- ob, the output of a sample (offsets O_UA.., N_OUT entries), ev its six event flags.

Keep everything the kernels call in this file: the numba cache is keyed on its content.
"""
from __future__ import annotations

import math

from fmu_common.accel import entry, helper, types

from .parameters import ATTITUDE_REFERENCE_SOURCES, SCHEMES, TRIGGER_MODES, ControllerParameters

# --- continuous state X: filter (eps1 = alpha1c, eps2 = alpha1c_dot), error compensation z,
# estimates Lambda_hat (6) and Gamma_hat (3), the phi_d/theta_d differentiator (w1, w2)
_EPS1, _EPS2, _Z1, _Z2, _LAM = 0, 6, 12, 18, 24
_GAM, _W1, _W2 = 30, 33, 35
N_STATES = 37

# --- output buffer of one sample
O_UA, O_BETA, O_A1, O_A2, O_V1, O_Z2, O_ETAD, O_ETADD, O_ETA, O_ETADOT = (6 * k for k in range(10))
O_S, O_TAU = 60, 63
N_OUT = 64

# --- sample tuple: eta (6), eta_dot (6), ref = (psi_d, z_d, x_d, y_d), ref_dot (4)
S_ETA, S_ETADOT, S_REF, S_REFDOT = 0, 6, 12, 16
N_SAMPLE = 20

# --- parameters: per-channel vectors (6 entries each; k2, l2, h use the first 3), then scalars
_VECTORS = ("R", "L1", "L2", "p1", "p2", "q1", "q2", "r1", "r2", "k1", "l1", "mu", "kappa", "s1", "s2",
            "g_i", "g_rho", "k2", "l2", "h")
(_R, _L1, _L2, _P1, _P2, _Q1, _Q2, _R1, _R2, _K1, _L1A, _MU, _KAPPA, _S1, _S2,
 _GI, _GRHO, _K2, _L2A, _H) = (6 * k for k in range(len(_VECTORS)))
_SC = 6 * len(_VECTORS)
(_N, _MG, _FLOOR, _TILT, _RD, _L1D, _L2D, _WIDTH, _SCHEME, _TRIGGER, _ATTSRC, _NSUB, _NC) = range(_SC, _SC + 13)
_CENTERS = _SC + 13  # the fuzzy centres follow
FTCFB, CFB, DSC = (float(SCHEMES.index(s)) for s in ("FTCFB", "CFB", "DSC"))
TIME_TRIGGERED = float(TRIGGER_MODES.index("time"))
TRANSMITTED = float(ATTITUDE_REFERENCE_SOURCES.index("transmitted"))


def pack_parameters(p: ControllerParameters) -> list[float]:
    """The flat parameter list P of the kernels."""
    fractional_ec = p.scheme == "FTCFB"  # CFB and DSC: compensation without the r-terms
    vec = {"R": p.R, "L1": p.L1, "L2": p.L2, "p1": p.p1, "p2": p.p2, "q1": p.q1, "q2": p.q2,
           "r1": p.r1 if fractional_ec else (0.0,) * 6, "r2": p.r2 if fractional_ec else (0.0,) * 6,
           "k1": p.k1, "l1": p.l1, "mu": p.mu, "kappa": p.kappa, "s1": p.s1, "s2": p.s2, "g_i": p.g_i,
           "g_rho": tuple(g * r for g, r in zip(p.g_i, p.rho_c)), "k2": p.k2, "l2": p.l2, "h": p.h}
    P = []
    for name in _VECTORS:
        v = [float(x) for x in vec[name]]
        P += v + [0.0] * (6 - len(v))
    P += [p.n, p.m * p.g, p.thrust_floor, p.tilt_max, p.R_d, p.L1_d, p.L2_d, p.fuzzy_width,
          float(SCHEMES.index(p.scheme)), float(TRIGGER_MODES.index(p.trigger)),
          float(ATTITUDE_REFERENCE_SOURCES.index(p.attitude_reference)), float(p.n_sub),
          float(len(p.fuzzy_centers))]
    P += [float(c) for c in p.fuzzy_centers]
    return P


# ----------------------------------------------------------------------------- elements
@helper
def sig(x, n):
    """sig(x)^n = sign(x)*|x|^n (x**n of a negative float is complex or nan); sig(0) = 0."""
    if x > 0.0:
        return x ** n
    if x < 0.0:
        return -((-x) ** n)
    return x * 0.0  # 0 stays 0, nan stays nan


@helper
def finite_time_filter_dot(eps1, eps2, alpha1, R, L1, L2):
    """Eq. (4): eps2' = (-L1*atan(eps1 - alpha1) - L2*atan(R*eps2)) / R^2 (and eps1' = eps2)."""
    return (-L1 * math.atan(eps1 - alpha1) - L2 * math.atan(R * eps2)) / (R * R)


@helper
def linear_filter_dot(eps1, eps2, alpha1, R, L1, L2):
    """CFB baseline: eq. (4) linearised at the origin (atan(x) ~ x), same design parameters."""
    return (-L1 * (eps1 - alpha1) - L2 * R * eps2) / (R * R)


@helper
def first_order_filter_dot(eps1, alpha1, R):
    """DSC baseline: R*alpha1c' = alpha1 - alpha1c."""
    return (alpha1 - eps1) / R


@helper
def fires(beta, u_a, mu, s2):
    """Trigger condition (16)/(27): |beta - u_a| >= mu*|u_a| + s2."""
    return abs(beta - u_a) >= mu * abs(u_a) + s2


@helper
def membership_ratio(x, C, c0, nc, w):
    """sum_l mu_l^2 / (sum_l mu_l)^2 of one input's Gaussian memberships exp(-d^2/2),
    d = (x - c_l)/w, for the nc centres C[c0:c0 + nc] (Sect. 2.2). With a full grid of rules the
    normalised product basis factorises over the inputs, so phi^T phi is the product of these
    ratios. The grades are divided by the largest one (the ratio is unchanged), so far from the
    centres they do not underflow to 0/0. Sums as NumPy reduces them: the first term plus the
    sum of the others."""
    d2min = math.inf
    for l in range(nc):
        d = (x - C[c0 + l]) / w
        d2min = min(d2min, d * d)
    s1 = 0.0
    s2 = 0.0
    m0 = 0.0
    for l in range(nc):
        d = (x - C[c0 + l]) / w
        m = math.exp(-0.5 * (d * d - d2min))
        if l == 0:
            m0 = m
        else:
            s1 += m
            s2 += m * m
    s1 = m0 + s1
    s2 = m0 * m0 + s2
    return s2 / (s1 * s1)


@helper
def attitude_reference(P, u4, u5, u6, psi):
    """End of Sect. 3.2: (tau_T, phi_d, theta_d) from the position inputs (u4, u5, u6)."""
    if not (math.isfinite(psi) and math.isfinite(u4) and math.isfinite(u5) and math.isfinite(u6)):
        return math.nan, math.nan, math.nan  # a diverged loop gives nan; raising would reach pythonfmu
    mg = P[_MG]
    U4 = u4 + mg
    if P[_FLOOR] > 0.0:  # thrust positivity (0: the paper's formula as printed)
        U4 = max(U4, P[_FLOOR] * mg)
    elif U4 == 0.0:
        U4 = 1e-12  # atan(y/U4) -> +-pi/2, then bounded by tilt_max
    tau_T = math.sqrt(U4 * U4 + u5 * u5 + u6 * u6)
    sp, cp = math.sin(psi), math.cos(psi)
    tilt = P[_TILT]
    smax = math.sin(tilt)
    phi_d = math.asin(min(max((u5 * sp - u6 * cp) / tau_T, -smax), smax))
    theta_d = min(max(math.atan((u5 * cp + u6 * sp) / U4), -tilt), tilt)
    return tau_T, phi_d, theta_d


# ----------------------------------------------------------------------------- output function
@helper
def alpha1_of(P, X, i, eta_i, eta_d, eta_d_dot):
    """Virtual law (5)/(18) of channel i: (v1, alpha1)."""
    v1 = eta_i - eta_d
    zeta1 = v1 - X[_Z1 + i]
    return v1, -P[_P1 + i] * v1 + eta_d_dot - P[_Q1 + i] * sig(zeta1, P[_N])


@helper
def laws(P, X, i, eta_i, eta_dot_i, eta_d, eta_d_dot, S, fuzzy, ob):
    """Laws of channel i at the sample into ob: v1, alpha1, zeta2, alpha2 and beta (15)/(25).
    fuzzy: attitude channel, with the fuzzy bound on f_i of eq. (10) (S = phi^T phi)."""
    v1, alpha1 = alpha1_of(P, X, i, eta_i, eta_d, eta_d_dot)
    if P[_SCHEME] == DSC:
        alpha1c_dot = first_order_filter_dot(X[_EPS1 + i], alpha1, P[_R + i])
    else:
        alpha1c_dot = X[_EPS2 + i]
    v2 = eta_dot_i - X[_EPS1 + i]
    zeta2 = v2 - X[_Z2 + i]
    # eq. (11)/(22), as read in NOTES.md: cancels the cross terms of steps (29)-(33)
    bracket = (P[_P2 + i] * v2 + P[_Q2 + i] * sig(zeta2, P[_N]) + v1 - alpha1c_dot + zeta2
               + P[_GI + i] * X[_LAM + i])
    if fuzzy:
        h = P[_H + i]
        bracket = bracket + zeta2 * X[_GAM + i] * S / (2.0 * (h * h))
    alpha2 = bracket / P[_GRHO + i]
    mu, kappa, s1 = P[_MU + i], P[_KAPPA + i], P[_S1 + i]
    ob[O_V1 + i] = v1
    ob[O_A1 + i] = alpha1
    ob[O_Z2 + i] = zeta2
    ob[O_A2 + i] = alpha2
    ob[O_BETA + i] = -(1.0 + mu) * (alpha2 * math.tanh(zeta2 * alpha2 / kappa)
                                    + s1 * math.tanh(zeta2 * s1 / kappa))


@helper
def trigger(P, i, u_a, always, ob, ev):
    """Event of channel i (16)/(27) and the held input after it."""
    beta = ob[O_BETA + i]
    fire = always or fires(beta, u_a[i], P[_MU + i], P[_S2 + i])
    ev[i] = fire
    ob[O_UA + i] = beta if fire else u_a[i]


@helper
def initialize(P, X, s, ob):
    """Filters at their inputs (alpha1c(t0) = alpha1(t0)), compensation and estimates at zero."""
    for j in range(N_STATES):
        X[j] = 0.0
    for i in range(3, 6):
        X[_EPS1 + i] = alpha1_of(P, X, i, s[S_ETA + i], s[S_REF + i - 2], s[S_REFDOT + i - 2])[1]
    # the first sample always transmits, so u_a(t0) = beta(t0) for either attitude source
    for i in range(3, 6):
        laws(P, X, i, s[S_ETA + i], s[S_ETADOT + i], s[S_REF + i - 2], s[S_REFDOT + i - 2], 0.0, False, ob)
    _, phi_d, theta_d = attitude_reference(P, ob[O_BETA + 3], ob[O_BETA + 4], ob[O_BETA + 5], s[S_ETA + 2])
    X[_W1] = phi_d
    X[_W1 + 1] = theta_d
    X[_EPS1] = alpha1_of(P, X, 0, s[S_ETA], phi_d, 0.0)[1]
    X[_EPS1 + 1] = alpha1_of(P, X, 1, s[S_ETA + 1], theta_d, 0.0)[1]
    X[_EPS1 + 2] = alpha1_of(P, X, 2, s[S_ETA + 2], s[S_REF], s[S_REFDOT])[1]


def _evaluate(P, X, u_a, tx, initialized, s, ob, ev):
    """Output at the sample s: ob and ev (see the module header); X changes only before the first
    commit (not initialized), when the state follows the sample."""
    if not initialized:
        initialize(P, X, s, ob)
    first = True
    for i in range(6):
        if tx[i] != 0:
            first = False
    always = first or P[_TRIGGER] == TIME_TRIGGERED
    # position subsystem, eqs. (18)-(27)
    for i in range(3, 6):
        laws(P, X, i, s[S_ETA + i], s[S_ETADOT + i], s[S_REF + i - 2], s[S_REFDOT + i - 2], 0.0, False, ob)
        trigger(P, i, u_a, always, ob, ev)
    # position-to-attitude conversion
    src = O_UA if P[_ATTSRC] == TRANSMITTED else O_BETA
    tau_T, phi_d, theta_d = attitude_reference(P, ob[src + 3], ob[src + 4], ob[src + 5], s[S_ETA + 2])
    ob[O_TAU] = tau_T
    ob[O_ETAD] = phi_d
    ob[O_ETAD + 1] = theta_d
    ob[O_ETADD] = X[_W2]
    ob[O_ETADD + 1] = X[_W2 + 1]
    for i in range(2, 6):
        ob[O_ETAD + i] = s[S_REF + i - 2]
        ob[O_ETADD + i] = s[S_REFDOT + i - 2]
    for i in range(6):
        ob[O_ETA + i] = s[S_ETA + i]
        ob[O_ETADOT + i] = s[S_ETADOT + i]
    # fuzzy systems on the body rates that f_1..f_3 of eq. (2) depend on
    pd, td, sd = s[S_ETADOT], s[S_ETADOT + 1], s[S_ETADOT + 2]
    nc, w = int(P[_NC]), P[_WIDTH]
    rp = membership_ratio(pd, P, _CENTERS, nc, w)
    rt = membership_ratio(td, P, _CENTERS, nc, w)
    rs = membership_ratio(sd, P, _CENTERS, nc, w)
    ob[O_S] = rt * rs
    ob[O_S + 1] = rp * rs
    ob[O_S + 2] = rp * rt
    # attitude subsystem, eqs. (4)-(17)
    for i in range(3):
        laws(P, X, i, s[S_ETA + i], s[S_ETADOT + i], ob[O_ETAD + i], ob[O_ETADD + i], ob[O_S + i], True, ob)
        trigger(P, i, u_a, always, ob, ev)


# ----------------------------------------------------------------------------- state update
@helper
def derivative(P, X, ob, dX):
    """dX/dt over [t_k, t_k + h] with the sample of ob (measurement, reference) held."""
    n = P[_N]
    scheme = P[_SCHEME]
    for i in range(6):
        eps1, eps2, z1, z2 = X[_EPS1 + i], X[_EPS2 + i], X[_Z1 + i], X[_Z2 + i]
        eta_d_dot = X[_W2 + i] if i < 2 else ob[O_ETADD + i]
        v1 = ob[O_ETA + i] - ob[O_ETAD + i]
        alpha1 = -P[_P1 + i] * v1 + eta_d_dot - P[_Q1 + i] * sig(v1 - z1, n)
        zeta2 = ob[O_ETADOT + i] - eps1 - z2
        R = P[_R + i]
        if scheme == FTCFB:
            dX[_EPS1 + i] = eps2
            dX[_EPS2 + i] = finite_time_filter_dot(eps1, eps2, alpha1, R, P[_L1 + i], P[_L2 + i])
        elif scheme == CFB:
            dX[_EPS1 + i] = eps2
            dX[_EPS2 + i] = linear_filter_dot(eps1, eps2, alpha1, R, P[_L1 + i], P[_L2 + i])
        else:
            dX[_EPS1 + i] = first_order_filter_dot(eps1, alpha1, R)
            dX[_EPS2 + i] = 0.0
        if scheme == DSC:  # no error compensation: z stays 0
            dX[_Z1 + i] = 0.0
            dX[_Z2 + i] = 0.0
        else:  # eqs. (6), (12), (19), (23)
            dX[_Z1 + i] = -P[_P1 + i] * z1 + z2 + (eps1 - alpha1) - P[_R1 + i] * sig(z1, n)
            dX[_Z2 + i] = -P[_P2 + i] * z2 - z1 - P[_R2 + i] * sig(z2, n)
        dX[_LAM + i] = P[_K1 + i] * P[_GI + i] * zeta2 - P[_L1A + i] * X[_LAM + i]  # eqs. (13), (24)
        if i < 3:  # eq. (14)
            h = P[_H + i]
            dX[_GAM + i] = P[_K2 + i] * (zeta2 * zeta2) * ob[O_S + i] / (2.0 * (h * h)) - P[_L2A + i] * X[_GAM + i]
    # phi_d_dot, theta_d_dot: the filter (4) fed with phi_d, theta_d
    for j in range(2):
        w1, w2 = X[_W1 + j], X[_W2 + j]
        dX[_W1 + j] = w2
        dX[_W2 + j] = finite_time_filter_dot(w1, w2, ob[O_ETAD + j], P[_RD], P[_L1D], P[_L2D])


def _advance(P, X, ob, h, W):
    """X over [t, t + h] in place: classical RK4, n_sub sub-steps. W: 5 scratch rows of N_STATES."""
    n_sub = int(P[_NSUB])
    dt = h / n_sub
    k1, k2, k3, k4, Xs = W[0], W[1], W[2], W[3], W[4]
    half = 0.5 * dt
    sixth = dt / 6.0
    for _ in range(n_sub):
        derivative(P, X, ob, k1)
        for j in range(N_STATES):
            Xs[j] = X[j] + half * k1[j]
        derivative(P, Xs, ob, k2)
        for j in range(N_STATES):
            Xs[j] = X[j] + half * k2[j]
        derivative(P, Xs, ob, k3)
        for j in range(N_STATES):
            Xs[j] = X[j] + dt * k3[j]
        derivative(P, Xs, ob, k4)
        for j in range(N_STATES):
            X[j] = X[j] + sixth * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


def _commit(u_a, tx, ob, ev):
    """Latch the transmission: u_a = held inputs of the sample, count the events."""
    for i in range(6):
        u_a[i] = ob[O_UA + i]
        if ev[i]:
            tx[i] += 1


# Entry points, called from Python (compiled at import under numba).
_t = types()
if _t is None:
    evaluate, advance, commit = _evaluate, _advance, _commit
else:
    _vec = _t.float64[::1]
    _sample = _t.UniTuple(_t.float64, N_SAMPLE)
    evaluate = entry(_t.void(_vec, _vec, _vec, _t.int64[::1], _t.boolean, _sample, _vec, _t.boolean[::1]))(_evaluate)
    advance = entry(_t.void(_vec, _vec, _vec, _t.float64, _t.float64[:, ::1]))(_advance)
    commit = entry(_t.void(_vec, _t.int64[::1], _vec, _t.boolean[::1]))(_commit)
