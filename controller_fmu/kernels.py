"""Scalar kernels of the controller: the mathematics of controller_fmu.core, channel by channel.

Paper: "Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV
with Actuator Faults", Int. J. Fuzzy Systems (2022), Sect. 3, eqs. (4)-(28).

Written once, on floats and flat sequences (NumPy arrays under numba, lists in plain Python),
with the operations in the order of the former NumPy formulation, and compiled by numba when it
is available (fmu_common.accel); otherwise it runs as it is. Channels i = 0..5 are
(phi, theta, psi, z, x, y). Everything the kernels read is in four flat sequences:

- P, the parameters (pack_parameters; offsets _R.. below, 6 entries per channel vector),
- X, the continuous state (offsets _EPS1.., N_STATES entries),
- A, the flight profile's auxiliary state (shaped start, noise estimate, first-order hold; N_AUX entries),
- s, the sample (eta, eta_dot, ref, ref_dot) as one tuple of N_SAMPLE floats,
- ob, the output of a sample (offsets O_UA.., N_OUT entries), ev its six event flags.

Keep everything the kernels call in this file: the numba cache is keyed on its content.
"""
from __future__ import annotations

import math

from fmu_common.accel import entry, helper, types

from .parameters import (ATTITUDE_REFERENCE_SOURCES, BETA_FORMS, MU_BASES, ROTOR_LAYOUTS, SCHEMES,
                         TRIGGER_MODES, ControllerParameters)

# --- continuous state X: filter (eps1 = alpha1c, eps2 = alpha1c_dot), error compensation z,
# estimates Lambda_hat (6) and Gamma_hat (3), the phi_d/theta_d differentiator (w1, w2); flight
# profile: the disturbance observer's rate estimate (6), disturbance estimate d_hat (6) and its
# model of the applied input after the actuators' lag (6)
_EPS1, _EPS2, _Z1, _Z2, _LAM = 0, 6, 12, 18, 24
_GAM, _W1, _W2 = 30, 33, 35
_DV, _DH, _DU = 37, 43, 49
_EF = 55  # the observer's innovation v - v_hat through dob_ff_wn's low-pass (6)
N_STATES = 61

# --- flight-profile constants A, set at the first sample: the offsets eta0 - ref(t0) and
# eta_dot0 - ref_dot(t0) of (psi, z, x, y) and t0, for the shaped start
A_OFF, A_DOFF, A_T0 = 0, 4, 8
# --- then the trigger's noise estimate (noise_k > 0), updated at each commit (noise_estimate):
# the running median q of |beta_k - 2 beta_k-1 + beta_k-2| (6), the last two betas (6, 6), how
# many samples it has seen (at most 2) and the time of the last commit
A_Q, A_B1, A_B2, A_NS, A_TP = 9, 15, 21, 27, 28
# --- then the first-order hold (hold_slope > 0), latched at each transmission (_commit_hold): the
# value sent (6), the slope it extrapolates with (6), the time it was sent (6; -inf: none yet)
A_HU, A_HM, A_HT = 29, 35, 41
N_AUX = 47
# median of |d2| for white noise of sd sigma: d2 ~ N(0, 6 sigma^2), so 0.6745 sqrt(6) sigma
D2_MEDIAN = 0.6744897501960817 * math.sqrt(6.0)

# --- output buffer of one sample
O_UA, O_BETA, O_A1, O_A2, O_V1, O_Z2, O_ETAD, O_ETADD, O_ETA, O_ETADOT = (6 * k for k in range(10))
O_S, O_TAU = 60, 63
# flight profile: u_sat (6, what the saturation and the limits let through, per channel), the
# actuator commands (tau_T, tau_phi, tau_theta, tau_psi) and phi_d, theta_d before the filter
# and the clip of beta by u_max (clipped - unclipped, 6); the input the disturbance observer
# takes as applied (6: the sent torques, and the forces of the sent tau_T at the measured attitude);
# the observer's feed-forward in beta (6, 0 without an observer)
O_USAT, O_CMD, O_RAW, O_BCLIP, O_UAPP, O_FF = 64, 70, 74, 76, 82, 88
N_OUT = 94

# --- sample tuple: eta (6), eta_dot (6), ref = (psi_d, z_d, x_d, y_d), ref_dot (4)
S_ETA, S_ETADOT, S_REF, S_REFDOT = 0, 6, 12, 16
N_SAMPLE = 20

# --- parameters: per-channel vectors (6 entries each; k2, l2, h use the first 3), then scalars
_VECTORS = ("R", "L1", "L2", "p1", "p2", "q1", "q2", "r1", "r2", "k1", "l1", "mu", "kappa", "s1", "s2",
            "g_i", "g_rho", "k2", "l2", "h", "u_max", "dob_wn", "dob_lead", "u_switch", "mu_band", "dob_ff_wn",
            "noise_k", "hold_slope")
(_R, _L1, _L2, _P1, _P2, _Q1, _Q2, _R1, _R2, _K1, _L1A, _MU, _KAPPA, _S1, _S2,
 _GI, _GRHO, _K2, _L2A, _H, _UMAX, _DOB, _DLEAD, _USW, _MUB, _DFF, _NK, _HS) = (6 * k for k in range(len(_VECTORS)))
_SC = 6 * len(_VECTORS)
(_N, _MG, _FLOOR, _TILT, _RD, _L1D, _L2D, _WIDTH, _SCHEME, _TRIGGER, _ATTSRC, _NSUB, _NC) = range(_SC, _SC + 13)
# flight profile: scalars, then the rotor geometry (x_j, y_j, spin_j of the four rotors)
(_BFORM, _GMAX, _FMAX, _KM, _ARM, _AW, _WND, _RATED, _TRAMP, _TKEEP, _ACCD, _DTAU, _MUBASE,
 _NTAU) = range(_SC + 13, _SC + 27)
_ROTX, _ROTY, _SPIN = _SC + 27, _SC + 31, _SC + 35
_CENTERS = _SC + 39  # the fuzzy centres follow
FTCFB, CFB, DSC = (float(SCHEMES.index(s)) for s in ("FTCFB", "CFB", "DSC"))
TIME_TRIGGERED = float(TRIGGER_MODES.index("time"))
TRANSMITTED = float(ATTITUDE_REFERENCE_SOURCES.index("transmitted"))
SPLIT = float(ATTITUDE_REFERENCE_SOURCES.index("split"))
LINEAR = float(BETA_FORMS.index("linear"))
FEEDBACK = float(MU_BASES.index("feedback"))


def pack_parameters(p: ControllerParameters) -> list[float]:
    """The flat parameter list P of the kernels."""
    fractional_ec = p.scheme == "FTCFB"  # CFB and DSC: compensation without the r-terms
    vec = {"R": p.R, "L1": p.L1, "L2": p.L2, "p1": p.p1, "p2": p.p2, "q1": p.q1, "q2": p.q2,
           "r1": p.r1 if fractional_ec else (0.0,) * 6, "r2": p.r2 if fractional_ec else (0.0,) * 6,
           "k1": p.k1, "l1": p.l1, "mu": p.mu, "kappa": p.kappa, "s1": p.s1, "s2": p.s2, "g_i": p.g_i,
           "g_rho": tuple(g * r for g, r in zip(p.g_i, p.rho_c)), "k2": p.k2, "l2": p.l2, "h": p.h,
           "u_max": p.u_max, "dob_wn": p.dob_wn, "dob_lead": p.dob_lead,
           "u_switch": tuple(x if x > 0 else math.inf for x in p.u_switch),
           "mu_band": tuple(m * k for m, k in zip(p.mu, p.band_share)), "dob_ff_wn": p.dob_ff_wn,
           "noise_k": p.noise_k, "hold_slope": p.hold_slope}
    P = []
    for name in _VECTORS:
        v = [float(x) for x in vec[name]]
        P += v + [0.0] * (6 - len(v))
    P += [p.n, p.m * p.g, p.thrust_floor, p.tilt_max, p.R_d, p.L1_d, p.L2_d, p.fuzzy_width,
          float(SCHEMES.index(p.scheme)), float(TRIGGER_MODES.index(p.trigger)),
          float(ATTITUDE_REFERENCE_SOURCES.index(p.attitude_reference)), float(p.n_sub),
          float(len(p.fuzzy_centers))]
    P += [float(BETA_FORMS.index(p.beta_form)), p.Gamma_max, p.f_max, p.k_m, p.a, p.aw_gain, p.wn_d, p.rate_d,
          p.t_ramp, p.thrust_keep, p.accel_d, p.dob_tau, float(MU_BASES.index(p.mu_base)), p.noise_tau]
    # rotor j at 45 + 90 j deg ("x") or 90 j deg ("plus") from the body x axis, spins alternating
    first = {"x": 45.0, "plus": 0.0}[p.rotor_layout]
    ROTOR_LAYOUTS.index(p.rotor_layout)  # the table above covers every layout
    ang = [math.radians(first + 90.0 * j) for j in range(4)]
    P += [p.a * math.cos(t) for t in ang] + [p.a * math.sin(t) for t in ang] + [1.0, -1.0, 1.0, -1.0]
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
    return fires_on(beta, u_a, u_a, mu, s2)


@helper
def fires_on(beta, u_a, base, mu, s2):
    """The trigger condition with the relative threshold on base: |beta - u_a| >= mu*|base| + s2
    (base = u_a: eqs. (16)/(27); the flight profile's mu_base = "feedback": u_a less the
    observer's feed-forward)."""
    return abs(beta - u_a) >= mu * abs(base) + s2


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


# ----------------------------------------------------------------------------- flight profile
@helper
def fit_share(base, d, f_max):
    """Largest s in [0, 1] with base + s*d in [0, f_max] (base in range)."""
    if d > 0.0:
        return min(1.0, max(0.0, (f_max - base) / d))
    if d < 0.0:
        return min(1.0, max(0.0, -base / d))
    return 1.0


@helper
def mixer_saturate(P, T, tau_phi, tau_theta, tau_psi):
    """The commands that four rotors in [0, f_max] can give (actuator-aware saturation): rotor
    thrusts f_j = T/4 + r_j + y_j with the roll/pitch part r_j = (M_x y_j - M_y x_j)/(2a^2) and
    the yaw part y_j = M_z s_j/(4 k_m), (M_x, M_y, M_z) = (a tau_phi, a tau_theta, tau_psi).
    Priorities: roll/pitch and the collective share the rotors' range: the collective c = T/4
    may move within [k c, c + (1 - k)(f_max - c)], k = thrust_keep, as far as roll/pitch needs
    (k = 0: roll/pitch first, k = 1: the collective first); what roll/pitch still cannot get is
    scaled by one factor (its direction is kept); yaw gets the room left. Returns (tau_T,
    tau_phi, tau_theta, tau_psi) of the rotor thrusts that result."""
    f_max, a, km, k = P[_FMAX], P[_ARM], P[_KM], P[_TKEEP]
    c = 1.0 / (2.0 * a * a)
    Mx, My = a * tau_phi, a * tau_theta
    rmin = math.inf
    rmax = -math.inf
    for j in range(4):
        r = (Mx * P[_ROTY + j] - My * P[_ROTX + j]) * c
        rmin = min(rmin, r)
        rmax = max(rmax, r)
    c4 = min(max(0.25 * T, 0.0), f_max)
    lo, hi = k * c4, c4 + (1.0 - k) * (f_max - c4)  # where the collective may go
    flo, fhi = -rmin, f_max - rmax  # collectives that fit all of roll/pitch
    if flo <= fhi and max(flo, lo) <= min(fhi, hi):
        base = min(max(c4, max(flo, lo)), min(fhi, hi))
    elif rmax - rmin > f_max:  # no collective fits: aim at the one of the scaled roll/pitch
        base = min(max(-f_max / (rmax - rmin) * rmin, lo), hi)
    else:
        base = min(max(min(max(c4, flo), fhi), lo), hi)
    s_rp = 1.0
    for j in range(4):
        s_rp = min(s_rp, fit_share(base, (Mx * P[_ROTY + j] - My * P[_ROTX + j]) * c, f_max))
    s_y = 1.0
    for j in range(4):
        f0 = base + s_rp * (Mx * P[_ROTY + j] - My * P[_ROTX + j]) * c
        s_y = min(s_y, fit_share(min(max(f0, 0.0), f_max), tau_psi * P[_SPIN + j] / (4.0 * km), f_max))
    T_s = 0.0
    Mx_s = 0.0
    My_s = 0.0
    Mz_s = 0.0
    for j in range(4):
        f = base + s_rp * (Mx * P[_ROTY + j] - My * P[_ROTX + j]) * c + s_y * tau_psi * P[_SPIN + j] / (4.0 * km)
        f = min(max(f, 0.0), f_max)
        T_s += f
        Mx_s += P[_ROTY + j] * f
        My_s -= P[_ROTX + j] * f
        Mz_s += km * P[_SPIN + j] * f
    return T_s, Mx_s / a, My_s / a, Mz_s


@helper
def shaped_reference(P, A, t, s, k):
    """Reference k of (psi_d, z_d, x_d, y_d) and its derivative; with t_ramp > 0 the shaped
    start r + e0 sigma(x) + e0_dot t_ramp beta(x), x = (t - t0)/t_ramp in [0, 1], with
    sigma = 1 - 3x^2 + 2x^3 and beta = x (1 - x)^2 (Hermite blends: at t0 the shaped reference
    and its derivative are the measured eta0, eta_dot0; at t0 + t_ramp both join the reference)."""
    r, r_dot = s[S_REF + k], s[S_REFDOT + k]
    T = P[_TRAMP]
    if T > 0.0:
        x = (t - A[A_T0]) / T
        if x < 1.0:
            x = max(x, 0.0)
            e0, e0_dot = A[A_OFF + k], A[A_DOFF + k]
            r = r + e0 * (1.0 - x * x * (3.0 - 2.0 * x)) + e0_dot * T * x * (1.0 - x) * (1.0 - x)
            r_dot = r_dot - e0 * 6.0 * x * (1.0 - x) / T + e0_dot * (1.0 - x) * (1.0 - 3.0 * x)
    return r, r_dot


@helper
def command_filter_dot(w1, w2, target, wn, rate, mag, accel):
    """Magnitude- and rate-limited second-order command filter (Farrell, Polycarpou, Sharma and
    Dong, IEEE TAC 54(6), 2009, Fig. 2), damping 1: w2' = 2 wn (S_rate(wn/2 (S_mag(target) - w1)) - w2),
    and w2' itself bounded by accel (the attitude loop feeds the reference's acceleration forward
    through alpha1c_dot, so this bounds what the reference asks of the actuators)."""
    v = 0.5 * wn * (min(max(target, -mag), mag) - w1)
    return min(max(2.0 * wn * (min(max(v, -rate), rate) - w2), -accel), accel)


@helper
def dob_estimate(P, X, i, eta_dot_i):
    """Disturbance estimate fed forward in channel i: d_hat + (2/wo + dob_lead) d_hat', with
    d_hat' = wo^2 (v - v_hat). d_hat alone follows d through wo^2/(s + wo)^2 (a lag of 2/wo);
    with the 2/wo term the estimate follows d through (2 wo s + wo^2)/(s + wo)^2, as a full
    extended state observer's does; dob_lead predicts it further, over the actuation path's delay.
    With dob_ff_wn > 0 the innovation v - v_hat of these terms is the low-passed one (state _EF):
    they multiply the measured rate's noise by 2 wo + dob_lead wo^2."""
    wo = P[_DOB + i]
    e = X[_EF + i] if P[_DFF + i] > 0.0 else eta_dot_i - X[_DV + i]
    return X[_DH + i] + (2.0 * wo + P[_DLEAD + i] * wo * wo) * e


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
    # eq. (11)/(22), as read in controller_fmu/README.md: cancels the cross terms of steps (29)-(33)
    bracket = (P[_P2 + i] * v2 + P[_Q2 + i] * sig(zeta2, P[_N]) + v1 - alpha1c_dot + zeta2
               + P[_GI + i] * X[_LAM + i])
    if fuzzy:
        h = P[_H + i]
        G = X[_GAM + i]
        if G > P[_GMAX]:  # projection (flight profile); never true with Gamma_max = inf
            G = P[_GMAX]
        bracket = bracket + zeta2 * G * S / (2.0 * (h * h))
    alpha2 = bracket / P[_GRHO + i]
    mu, kappa, s1 = P[_MU + i], P[_KAPPA + i], P[_S1 + i]
    ob[O_V1 + i] = v1
    ob[O_A1 + i] = alpha1
    ob[O_Z2 + i] = zeta2
    ob[O_A2 + i] = alpha2
    if P[_BFORM] == LINEAR:
        a = alpha2 + s1 * math.tanh(zeta2 * s1 / kappa)
    else:
        a = alpha2 * math.tanh(zeta2 * alpha2 / kappa) + s1 * math.tanh(zeta2 * s1 / kappa)
    d = P[_USW + i]
    if d == math.inf:
        beta = -(1.0 + mu) * a  # eq. (15)
    else:  # switching threshold: the inflation covers the band the trigger allows, mu min(|.|, d)
        beta = -(a + mu * min(max(a, -d), d))
    wo = P[_DOB + i]
    ob[O_FF + i] = 0.0
    if wo > 0.0:  # disturbance feed-forward: cancels the estimate of d in the model g rho_c u + d
        ob[O_FF + i] = -dob_estimate(P, X, i, eta_dot_i) / P[_GRHO + i]
        beta = beta + ob[O_FF + i]
    ob[O_BCLIP + i] = 0.0
    umax = P[_UMAX + i]
    if umax > 0.0:  # the law within the channel's authority, before the trigger sees it
        clipped = min(max(beta, -umax), umax)
        ob[O_BCLIP + i] = clipped - beta
        beta = clipped
    ob[O_BETA + i] = beta


@helper
def trigger(P, A, i, u_a, always, ob, ev, t):
    """Event of channel i (16)/(27) and the held input after it. With mu_base = "feedback" the
    relative threshold counts only the feedback share of the held input, u_a less the observer's
    feed-forward: that share is what the (1 + mu) of eq. (15) inflates, and a feed-forward that
    carries a bias or a loss of effectiveness would otherwise widen the band around it. With
    u_switch_i the relative share counts |base| only up to u_switch_i (Xing et al.'s switching
    threshold): a large transient command no longer widens the band with it. The band's relative
    share is band_share_i mu_i (mu_band), the law's inflation stays mu_i. With noise_k_i > 0 the
    absolute share is s2_i or noise_k_i times the noise sd estimated in beta, whichever is larger
    (absolute_threshold). With hold_slope_i > 0 the held input is the first-order hold's
    extrapolation at t (_commit_hold), and the band bounds beta less that."""
    beta = ob[O_BETA + i]
    held = u_a[i]
    if P[_HS + i] > 0.0:  # first-order hold: the last value extrapolated with its slope
        held = A[A_HU + i] + A[A_HM + i] * (t - A[A_HT + i])
    base = held
    if P[_MUBASE] == FEEDBACK:
        base = held - ob[O_FF + i]
    fire = always or fires_on(beta, held, min(abs(base), P[_USW + i]), P[_MUB + i],
                              absolute_threshold(P, A, i))
    ev[i] = fire
    ob[O_UA + i] = beta if fire else held


@helper
def initialize(P, X, A, t, s, ob):
    """Filters at their inputs (alpha1c(t0) = alpha1(t0)), compensation and estimates at zero;
    the shaped start's offsets eta0 - ref(t0) and t0 into A."""
    for j in range(N_STATES):
        X[j] = 0.0
    for k in range(4):
        A[A_OFF + k] = s[S_ETA + 2 + k] - s[S_REF + k]
        A[A_DOFF + k] = s[S_ETADOT + 2 + k] - s[S_REFDOT + k]
    A[A_T0] = t
    for i in range(6):  # the noise estimate starts a hundredth of the way to lifting the band: a
        # start-up transient cannot climb to it, noise climbs from there in 4.6 noise_tau
        k = P[_NK + i]
        A[A_Q + i] = 0.01 * max(P[_S2 + i], 1e-9) * D2_MEDIAN / k if k > 0.0 else 0.0
        A[A_B1 + i] = 0.0
        A[A_B2 + i] = 0.0
    A[A_NS] = 0.0
    A[A_TP] = t
    for i in range(6):  # no transmission yet: the first one holds without a slope
        A[A_HU + i] = 0.0
        A[A_HM + i] = 0.0
        A[A_HT + i] = -math.inf
    for i in range(2, 6):
        ob[O_ETAD + i], ob[O_ETADD + i] = shaped_reference(P, A, t, s, i - 2)
    for i in range(3, 6):
        X[_EPS1 + i] = alpha1_of(P, X, i, s[S_ETA + i], ob[O_ETAD + i], ob[O_ETADD + i])[1]
    # the first sample always transmits, so u_a(t0) = beta(t0) for either attitude source
    for i in range(3, 6):
        laws(P, X, i, s[S_ETA + i], s[S_ETADOT + i], ob[O_ETAD + i], ob[O_ETADD + i], 0.0, False, ob)
    _, phi_d, theta_d = attitude_reference(P, ob[O_BETA + 3], ob[O_BETA + 4], ob[O_BETA + 5], s[S_ETA + 2])
    X[_W1] = phi_d
    X[_W1 + 1] = theta_d
    if P[_WND] > 0.0:  # the command filter starts at the measured attitude and rates
        X[_W1] = s[S_ETA]
        X[_W1 + 1] = s[S_ETA + 1]
        X[_W2] = s[S_ETADOT]
        X[_W2 + 1] = s[S_ETADOT + 1]
        phi_d = X[_W1]
        theta_d = X[_W1 + 1]
    for i in range(6):  # the observer starts at the measured rates, with no disturbance estimate
        X[_DV + i] = s[S_ETADOT + i]
    X[_EPS1] = alpha1_of(P, X, 0, s[S_ETA], phi_d, 0.0)[1]
    X[_EPS1 + 1] = alpha1_of(P, X, 1, s[S_ETA + 1], theta_d, 0.0)[1]
    X[_EPS1 + 2] = alpha1_of(P, X, 2, s[S_ETA + 2], ob[O_ETAD + 2], ob[O_ETADD + 2])[1]


def _evaluate(P, X, A, u_a, tx, initialized, t, s, ob, ev):
    """Output at the sample s at time t: ob and ev (see the module header); X and A change only
    before the first commit (not initialized), when the state follows the sample."""
    if not initialized:
        initialize(P, X, A, t, s, ob)
    for i in range(2, 6):  # references of psi, z, x, y (shaped at the start with t_ramp > 0)
        ob[O_ETAD + i], ob[O_ETADD + i] = shaped_reference(P, A, t, s, i - 2)
    first = True
    for i in range(6):
        if tx[i] != 0:
            first = False
    always = first or P[_TRIGGER] == TIME_TRIGGERED
    # position subsystem, eqs. (18)-(27)
    for i in range(3, 6):
        laws(P, X, i, s[S_ETA + i], s[S_ETADOT + i], ob[O_ETAD + i], ob[O_ETADD + i], 0.0, False, ob)
        trigger(P, A, i, u_a, always, ob, ev, t)
    # position-to-attitude conversion
    src = O_UA if P[_ATTSRC] == TRANSMITTED else O_BETA
    tau_T, phi_d, theta_d = attitude_reference(P, ob[src + 3], ob[src + 4], ob[src + 5], s[S_ETA + 2])
    if P[_ATTSRC] == SPLIT:  # the references from beta above, the thrust sent from the held u_a
        tau_T = attitude_reference(P, ob[O_UA + 3], ob[O_UA + 4], ob[O_UA + 5], s[S_ETA + 2])[0]
    ob[O_TAU] = tau_T
    ob[O_RAW] = phi_d
    ob[O_RAW + 1] = theta_d
    if P[_WND] > 0.0:  # the command filter's output and derivative are the attitude references
        ob[O_ETAD] = X[_W1]
        ob[O_ETAD + 1] = X[_W1 + 1]
    else:
        ob[O_ETAD] = phi_d
        ob[O_ETAD + 1] = theta_d
    ob[O_ETADD] = X[_W2]
    ob[O_ETADD + 1] = X[_W2 + 1]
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
        trigger(P, A, i, u_a, always, ob, ev, t)
    actuator_commands(P, s[S_ETA + 2], ob)


@helper
def actuator_commands(P, psi, ob):
    """The commands sent (O_CMD) and, per channel, what of u_a they realise (O_USAT): with
    f_max > 0 the rotor-feasible commands (mixer_saturate); for z, x, y the forces that tau_T
    and the attitude references give (the inverse of the conversion, so tilt_max, thrust_floor
    and the command filter count too, when aw_gain > 0)."""
    T, tp, tt, ts = ob[O_TAU], ob[O_UA], ob[O_UA + 1], ob[O_UA + 2]
    if P[_FMAX] > 0.0:
        T, tp, tt, ts = mixer_saturate(P, T, tp, tt, ts)
    ob[O_CMD] = T
    ob[O_CMD + 1] = tp
    ob[O_CMD + 2] = tt
    ob[O_CMD + 3] = ts
    ob[O_USAT] = tp
    ob[O_USAT + 1] = tt
    ob[O_USAT + 2] = ts
    if P[_AW] > 0.0:
        cf, sf = math.cos(ob[O_ETAD]), math.sin(ob[O_ETAD])
        ct, st = math.cos(ob[O_ETAD + 1]), math.sin(ob[O_ETAD + 1])
        cp, sp = math.cos(psi), math.sin(psi)
        hx, hy = T * cf * st, T * sf  # the horizontal force in the psi frame
        ob[O_USAT + 3] = T * cf * ct - P[_MG]
        ob[O_USAT + 4] = hx * cp + hy * sp
        ob[O_USAT + 5] = hx * sp - hy * cp
    else:
        for i in range(3, 6):
            ob[O_USAT + i] = ob[O_UA + i]
    # what the disturbance observer takes as applied: the sent torques, and the forces that the
    # sent tau_T gives at the measured attitude (so the attitude loop's lag is not a disturbance);
    # 0 when no channel has an observer (the paper path pays nothing for it)
    dob = False
    for i in range(6):
        if P[_DOB + i] > 0.0:
            dob = True
    if dob:
        for i in range(3):
            ob[O_UAPP + i] = ob[O_USAT + i]
        cf, sf = math.cos(ob[O_ETA]), math.sin(ob[O_ETA])
        ct, st = math.cos(ob[O_ETA + 1]), math.sin(ob[O_ETA + 1])
        cp, sp = math.cos(psi), math.sin(psi)
        hx, hy = T * cf * st, T * sf
        ob[O_UAPP + 3] = T * cf * ct - P[_MG]
        ob[O_UAPP + 4] = hx * cp + hy * sp
        ob[O_UAPP + 5] = hx * sp - hy * cp
    else:
        for i in range(6):
            ob[O_UAPP + i] = 0.0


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
            if P[_AW] > 0.0:  # anti-windup: z2 takes up what the actuators could not give
                dX[_Z2 + i] += P[_AW] * P[_GRHO + i] * (ob[O_USAT + i] - ob[O_UA + i] + ob[O_BCLIP + i])
        dX[_LAM + i] = P[_K1 + i] * P[_GI + i] * zeta2 - P[_L1A + i] * X[_LAM + i]  # eqs. (13), (24)
        if i < 3:  # eq. (14)
            h = P[_H + i]
            dX[_GAM + i] = P[_K2 + i] * (zeta2 * zeta2) * ob[O_S + i] / (2.0 * (h * h)) - P[_L2A + i] * X[_GAM + i]
            if X[_GAM + i] >= P[_GMAX] and dX[_GAM + i] > 0.0:  # projection onto [0, Gamma_max]
                dX[_GAM + i] = 0.0
        # disturbance observer (reduced-order linear ESO on the measured rate, both poles at -wo):
        # v_hat' = g rho_c u_app + d_hat + 2 wo (v - v_hat), d_hat' = wo^2 (v - v_hat)
        wo = P[_DOB + i]
        # (with dob_tau > 0 the applied input reaches the vehicle through the actuators' first-order
        # lag: u_f' = (u_app - u_f)/dob_tau, and u_f replaces u_app)
        if wo > 0.0:
            e = ob[O_ETADOT + i] - X[_DV + i]
            u = ob[O_UAPP + i]
            if P[_DTAU] > 0.0:
                dX[_DU + i] = (u - X[_DU + i]) / P[_DTAU]
                u = X[_DU + i]
            else:
                dX[_DU + i] = 0.0
            dX[_DV + i] = P[_GRHO + i] * u + X[_DH + i] + 2.0 * wo * e
            dX[_DH + i] = wo * wo * e
            wf = P[_DFF + i]
            dX[_EF + i] = wf * (e - X[_EF + i]) if wf > 0.0 else 0.0
        else:
            dX[_DV + i] = 0.0
            dX[_DH + i] = 0.0
            dX[_DU + i] = 0.0
            dX[_EF + i] = 0.0
    # phi_d_dot, theta_d_dot: the filter (4) fed with phi_d, theta_d; or the flight profile's
    # magnitude- and rate-limited command filter, whose output is then the reference itself
    wn = P[_WND]
    for j in range(2):
        w1, w2 = X[_W1 + j], X[_W2 + j]
        dX[_W1 + j] = w2
        if wn > 0.0:
            dX[_W2 + j] = command_filter_dot(w1, w2, ob[O_RAW + j], wn, P[_RATED], P[_TILT], P[_ACCD])
        else:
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
        gmax = P[_GMAX]
        if gmax < math.inf:  # projection: the RK4 stages may step past the bound
            for j in range(3):
                X[_GAM + j] = min(X[_GAM + j], gmax)


def _commit(u_a, tx, ob, ev):
    """Latch the transmission: u_a = held inputs of the sample, count the events."""
    for i in range(6):
        u_a[i] = ob[O_UA + i]
        if ev[i]:
            tx[i] += 1


def _commit_hold(P, A, ob, ev, t):
    """At the commit of the sample at t, with hold_slope > 0 on some channel: each channel that
    transmits latches its value and the slope its first-order hold extrapolates with, hold_slope
    times the secant du/dt from the previous transmission (none at the first). While the noise
    sets the band (noise_k sigma_hat > s2, absolute_threshold), the slope shrinks by
    max(0, 1 - (2 s2_eff / |du|)^2): a secant between two noise extremes is no slope."""
    for i in range(6):
        if ev[i] and P[_HS + i] > 0.0:
            b = ob[O_BETA + i]
            m = 0.0
            dt = t - A[A_HT + i]
            if dt > 0.0 and dt < math.inf:
                du = b - A[A_HU + i]
                g = 1.0
                s2 = absolute_threshold(P, A, i)
                if s2 > P[_S2 + i]:  # the noise sets the band
                    g = max(0.0, 1.0 - (2.0 * s2 / du) ** 2) if abs(du) > 2.0 * s2 else 0.0
                m = g * P[_HS + i] * du / dt
            A[A_HU + i] = b
            A[A_HM + i] = m
            A[A_HT + i] = t


def _commit_noise(P, A, ob, t):
    """At the commit of the sample at t, with noise_k > 0 on some channel: the trigger's noise
    estimate takes the sample's beta (noise_estimate)."""
    noise_estimate(P, A, ob, t)


@helper
def absolute_threshold(P, A, i):
    """The trigger's absolute share for channel i: s2_i, or with noise_k_i > 0 at least noise_k_i
    times the noise sd in beta_i that noise_estimate tracks (q / D2_MEDIAN)."""
    s2 = P[_S2 + i]
    if P[_NK + i] > 0.0:
        s2 = max(s2, P[_NK + i] * A[A_Q + i] / D2_MEDIAN)
    return s2


@helper
def noise_estimate(P, A, ob, t):
    """Running median q of |d2| = |beta_k - 2 beta_k-1 + beta_k-2| per channel with noise_k > 0.
    q is multiplied by exp(dt/noise_tau) when |d2| is above it and divided by it when below, so it
    settles where half the samples are above. The second difference takes out a smooth beta (it
    leaves h^2 beta'') and keeps white noise (sd sqrt(6) sigma); a median, not a mean, so the jump
    of a transient or of an event moves q by one step only."""
    rate = (t - A[A_TP]) / P[_NTAU]
    for i in range(6):
        if P[_NK + i] > 0.0:
            b = ob[O_BETA + i]
            if A[A_NS] >= 2.0:
                d2 = abs(b - 2.0 * A[A_B1 + i] + A[A_B2 + i])
                A[A_Q + i] *= math.exp(rate if d2 > A[A_Q + i] else -rate)
            A[A_B2 + i] = A[A_B1 + i]
            A[A_B1 + i] = b
    A[A_NS] = min(A[A_NS] + 1.0, 2.0)
    A[A_TP] = t


# Entry points, called from Python (compiled at import under numba).
_t = types()
if _t is None:
    evaluate, advance, commit, commit_noise, commit_hold = _evaluate, _advance, _commit, _commit_noise, _commit_hold
else:
    _vec = _t.float64[::1]
    _sample = _t.UniTuple(_t.float64, N_SAMPLE)
    evaluate = entry(_t.void(_vec, _vec, _vec, _vec, _t.int64[::1], _t.boolean, _t.float64, _sample, _vec,
                             _t.boolean[::1]))(_evaluate)
    advance = entry(_t.void(_vec, _vec, _vec, _t.float64, _t.float64[:, ::1]))(_advance)
    commit = entry(_t.void(_vec, _t.int64[::1], _vec, _t.boolean[::1]))(_commit)
    commit_noise = entry(_t.void(_vec, _vec, _vec, _t.float64))(_commit_noise)
    commit_hold = entry(_t.void(_vec, _vec, _vec, _t.boolean[::1], _t.float64))(_commit_hold)
