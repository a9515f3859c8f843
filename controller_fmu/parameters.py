"""Design parameters of the event-triggered adaptive finite-time controller.

Paper: "Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV
with Actuator Faults", Int. J. Fuzzy Systems (2022), Sect. 3 (eqs. 4-28) and Sect. 5.

Per-channel values are 6-tuples over i = 1..6 = (phi, theta, psi, z, x, y); the fuzzy-adaptive
values (k2, l2, h) are 3-tuples over the attitude channels. Defaults are the paper's Sect. 5 gains;
the values the paper leaves open are marked "open" with the reason for the choice.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

N_CHANNELS = 6
SCHEMES = ("FTCFB", "CFB", "DSC")
TRIGGER_MODES = ("event", "time")
ATTITUDE_REFERENCE_SOURCES = ("transmitted", "intermediate", "split")
BETA_FORMS = ("tanh", "linear")
MU_BASES = ("u_a", "feedback")
ROTOR_LAYOUTS = ("x", "plus")


def _rep(v: float, n: int = N_CHANNELS) -> tuple[float, ...]:
    return (float(v),) * n


@dataclass(frozen=True)
class ControllerParameters:
    # --- finite-time command filter, eq. (4) ---
    R: tuple[float, ...] = field(default=_rep(0.01))  # s
    L1: tuple[float, ...] = field(default=_rep(8.0))  # 1
    L2: tuple[float, ...] = field(default=_rep(5.0))  # 1
    # --- virtual laws (5), (11), (18), (22) and error compensation (6), (12), (19), (23) ---
    p1: tuple[float, ...] = field(default=_rep(2.0))  # 1/s
    p2: tuple[float, ...] = field(default=_rep(3.0))  # 1/s
    q1: tuple[float, ...] = field(default=_rep(3.0))
    q2: tuple[float, ...] = field(default=_rep(4.0))
    r1: tuple[float, ...] = field(default=_rep(3.0))
    r2: tuple[float, ...] = field(default=_rep(4.0))
    # open: fractional power n = n1/n2 with odd n1, n2 and 1/2 < n < 1 (Sect. 3.1). Of 3/5, 7/9
    # and 9/11, 3/5 gave the smallest yaw and position errors in the paper's scenario
    # (docs/DEPARTURES.md, sweep table).
    n1: int = 3
    n2: int = 5
    # --- adaptive laws (13), (14), (24) ---
    k1: tuple[float, ...] = field(default=_rep(2.0))
    l1: tuple[float, ...] = field(default=_rep(3.0))
    k2: tuple[float, ...] = field(default=_rep(2.0, 3))
    l2: tuple[float, ...] = field(default=_rep(5.0, 3))
    h: tuple[float, ...] = field(default=_rep(0.1, 3))
    # --- event trigger (15)-(16), (25)-(27) ---
    mu: tuple[float, ...] = field(default=_rep(0.5))  # 1, relative threshold in (0, 1)
    kappa: tuple[float, ...] = field(default=_rep(10.0))
    s1: tuple[float, ...] = field(default=_rep(5.0))  # N (N m for psi)
    s2: tuple[float, ...] = field(default=(2.0, 2.0, 2.0, 1.0, 1.0, 1.0))  # N (N m for psi)
    # Not in the paper's Sect. 5: the controller cannot know the true effectiveness rho_i of
    # eq. (11); it uses an assumed value (the paper's fault level).
    rho_c: tuple[float, ...] = field(default=_rep(0.8))  # 1
    # --- fuzzy logic system (Sect. 2.2), open: inputs are the two body rates that f_i of
    # eq. (2) depends on; Gaussian memberships exp(-(x-c)^2/(2 w^2)) at these centres ---
    fuzzy_centers: tuple[float, ...] = (-2.0, -1.0, 0.0, 1.0, 2.0)  # rad/s
    fuzzy_width: float = 1.0  # rad/s
    # --- model knowledge used by g_i and the position-to-attitude conversion (Table 1) ---
    m: float = 2.0  # kg
    g: float = 9.8  # m/s^2
    a: float = 0.2  # m
    Ix: float = 0.55  # kg m^2
    Iy: float = 0.51  # kg m^2
    Iz: float = 0.96  # kg m^2
    # --- open: phi_d_dot, theta_d_dot come from the same finite-time filter (4) fed with
    # phi_d, theta_d (Assumption 1 gives reference derivatives only for psi, z, x, y) ---
    R_d: float = 0.01  # s
    L1_d: float = 8.0
    L2_d: float = 5.0
    # open: phi_d, theta_d, tau_T are computed from the transmitted u_a (what the actuators
    # get) or from the intermediate law beta (paper: from u^f, which no controller can measure);
    # "split" (flight profile): phi_d, theta_d from beta, tau_T from the transmitted u_a. On a
    # rotor vehicle the attitude references stay inside the controller and only tau_T and the
    # torques are sent, so z, x, y events then gate the thrust command alone
    attitude_reference: str = "transmitted"
    # --- practical limits (not in the paper) ---
    # thrust positivity: u4 + m g is kept >= thrust_floor * m g before the conversion; 0 is the
    # paper's formula as printed. With 0, the time-triggered FTCFB run tilts past 90 deg in the
    # first 0.2 s; with 0.1 it does not, but then CFB and DSC diverge at every step tried, so the
    # scheme comparison (Fig. 8) runs with 0 (docs/DEPARTURES.md)
    thrust_floor: float = 0.1  # 1
    tilt_max: float = math.radians(60.0)  # rad, bound on phi_d and theta_d
    # --- variant and transmission ---
    scheme: str = "FTCFB"
    trigger: str = "event"
    # internal RK4 sub-steps per communication step. The filter (4) with R = 0.01 has poles
    # near 283 rad/s: one RK4 step of 1 ms (h*|s| = 0.28) resolves them; at the 1 ms scenario
    # step the results did not change with 1, 2, 4 or 8 sub-steps (docs/DEPARTURES.md)
    n_sub: int = 1
    # --- flight profile (issue 8; not in the paper). Every default switches its mechanism off,
    # so the defaults compute what the paper profile computed before these existed ---
    # form of the intermediate law: "tanh" is eq. (15), beta = -(1+mu)(alpha2 tanh(zeta2 alpha2/
    # kappa) + s1 tanh(zeta2 s1/kappa)), whose sign is that of -zeta2 whatever alpha2 says, so a
    # bias is only rejected with a standing error; "linear" is beta = -(1+mu)(alpha2 +
    # s1 tanh(zeta2 s1/kappa)), so the estimate g_i Lambda_hat_i in alpha2 acts on u directly
    beta_form: str = "tanh"
    # what the trigger's relative threshold mu multiplies: "u_a" is eqs. (16)/(27), mu*|u_a|;
    # "feedback" is mu*|u_a - u_ff|, u_ff the disturbance observer's current feed-forward in beta
    # (the share that eq. (15)'s (1 + mu) does not inflate); the same as "u_a" without an observer
    mu_base: str = "u_a"
    # projection bound of Gamma_hat (eq. 14): Gamma_hat stays in [0, Gamma_max]; inf: eq. (14)
    Gamma_max: float = math.inf  # 1
    # actuator-aware saturation: per-rotor thrust limit of the commanded thrusts (the controller's
    # units, before the loss of effectiveness); 0 turns it off. The controller mixes (tau_T,
    # tau_phi, tau_theta, tau_psi) to four rotors (layout, arm a, k_m), keeps each in [0, f_max]
    # with tau_T first, then roll/pitch scaled together, then yaw, and outputs what fits
    f_max: float = 0.0  # N
    k_m: float = 0.016  # m, yaw moment per newton of rotor thrust (used when f_max > 0)
    rotor_layout: str = "x"
    # share of the collective thrust the saturation keeps when roll/pitch needs room: the
    # collective c may move within [k c, c + (1 - k)(f_max - c)]; 0: roll/pitch first
    thrust_keep: float = 0.0  # 1
    # bound of the intermediate law per channel before the trigger (the channel's authority):
    # beta_i is clipped to [-u_max_i, u_max_i]; 0: off
    u_max: tuple[float, ...] = field(default=_rep(0.0))  # N (N m for psi)
    # anti-windup through the error compensation: z2_i' gets aw_gain*g_i*rho_c_i*(u_sat_i - u_a_i)
    # (u_sat: what the saturation, tilt_max and the attitude-reference filter let through); 0: off
    aw_gain: float = 0.0  # 1
    # magnitude- and rate-limited command filter on phi_d, theta_d (Farrell et al.'s second-order
    # filter, damping 1, natural frequency wn_d, magnitude tilt_max, rate rate_d); its output and
    # derivative become the attitude references. 0: phi_d, theta_d raw, derivative from eq. (4)
    wn_d: float = 0.0  # rad/s
    rate_d: float = math.inf  # rad/s
    accel_d: float = math.inf  # rad/s^2, bound on the filter's acceleration (used with wn_d > 0)
    # shaped start: the psi, z, x, y references start at the measured initial state and blend into
    # the reference with 1 - (3 s^2 - 2 s^3), s = t/t_ramp (C1); 0: off
    t_ramp: float = 0.0  # s
    # disturbance observer per channel (a reduced-order linear extended state observer on the
    # measured rate, both poles at -dob_wn_i; Gao, ACC 2003, bandwidth parameterisation): it
    # estimates d_i in eta_i'' = g_i rho_c_i u_i + d_i from the input actually applied (the sent,
    # saturated commands; for z, x, y the forces of the sent tau_T at the measured attitude), and
    # -d_hat_i/(g_i rho_c_i) is added to beta_i. 0: off
    dob_wn: tuple[float, ...] = field(default=_rep(0.0))  # rad/s
    # prediction horizon of the fed-forward estimate: d_hat + dob_lead_i d_hat' (first-order
    # prediction over the delay of the actuation path; used with dob_wn_i > 0)
    dob_lead: tuple[float, ...] = field(default=_rep(0.0))  # s
    # low-pass (cutoff, first order) on the observer's innovation v - v_hat where the fed-forward
    # estimate uses it, (2/wo + dob_lead) d_hat': that term passes the measured rate's noise times
    # 2 wo + dob_lead wo^2. 0: off (the innovation as measured)
    dob_ff_wn: tuple[float, ...] = field(default=_rep(0.0))  # rad/s
    # time constant of the actuators as the observer models them: the applied input reaches the
    # vehicle through a first-order lag (the rotors' motor lag); 0: no lag
    dob_tau: float = 0.0  # s
    # noise-aware trigger: the absolute threshold is s2_i or noise_k_i times the sd of the noise in
    # beta_i, whichever is larger; that sd is tracked online (a running median of beta's second
    # difference, time constant noise_tau), so the trigger does not transmit the measurement noise
    # the law passes. 0: off (s2_i as given)
    noise_k: tuple[float, ...] = field(default=_rep(0.0))  # 1
    noise_tau: float = 0.1  # s
    # first-order hold of the transmitted input (an ETC variant the paper does not use): between
    # events the receiver extrapolates the last transmitted value u_k with hold_slope_i times the
    # secant (u_k - u_k-1)/(t_k - t_k-1), and the trigger compares beta with that extrapolation, so
    # |beta - u| stays within the same band. While the noise sets the band (noise_k_i
    # sigma_hat_i > s2_i) the slope shrinks by max(0, 1 - (2 s2_eff_i / |u_k - u_k-1|)^2): a
    # secant across two noise extremes is no slope. 0: zero-order hold (eqs. (16)/(27))
    hold_slope: tuple[float, ...] = field(default=_rep(0.0))  # 1
    # switching threshold (Xing, Wen, Liu, Su, Cai, IEEE TAC 62(4), 2017): the trigger's relative
    # share grows with |base| only up to u_switch_i, above which the band is the fixed
    # mu_i u_switch_i + s2_i; eq. (15)'s inflation follows it, beta = -(a + mu_i sat(a, u_switch_i))
    # with a the bracket that (1 + mu_i) multiplies. 0: off, eqs. (15), (16)/(27)
    u_switch: tuple[float, ...] = field(default=_rep(0.0))  # N (N m for psi)
    # share of mu_i that the trigger's relative band uses: the band is band_share_i mu_i |base| + s2_i
    # while eq. (15)'s inflation keeps (1 + mu_i). The held input then satisfies
    # w = (1 + lambda1 band_share_i mu_i) u + lambda2 s2_i, |lambda| <= 1, and the step of the
    # proof that needs (1 + mu_i)/(1 + lambda1 band_share_i mu_i) >= 1 still holds. So the band can
    # be narrowed without lowering the law's gain, which mu_i itself is part of. 1: eqs. (16)/(27)
    band_share: tuple[float, ...] = field(default=_rep(1.0))  # 1

    def __post_init__(self) -> None:
        validate(self)

    @property
    def n(self) -> float:
        return self.n1 / self.n2

    @property
    def g_i(self) -> tuple[float, ...]:
        return (self.a / self.Ix, self.a / self.Iy, 1.0 / self.Iz, 1.0 / self.m, 1.0 / self.m, 1.0 / self.m)


def _check(name: str, value, ok: bool, valid: str) -> None:
    if not ok:
        if valid == "finite":
            raise ValueError(f"controller parameter {name} = {value!r} is outside the valid range: finite numbers")
        raise ValueError(f"controller parameter {name} = {value!r} is outside the valid range {valid}")


_POSITIVE_VECTORS = ("R", "L1", "L2", "p1", "p2", "k1", "l1", "k2", "l2", "h", "kappa")  # rho_c: (0, 1] below
_NONNEGATIVE_VECTORS = ("q1", "q2", "r1", "r2", "s2")


def validate(c: ControllerParameters) -> None:
    """Raise ValueError naming the parameter, its value and the valid range."""
    for f in fields(c):
        v = getattr(c, f.name)
        if isinstance(v, tuple) and f.name != "fuzzy_centers":
            want = 3 if f.name in ("k2", "l2", "h") else N_CHANNELS
            if len(v) != want:
                raise ValueError(f"controller parameter {f.name} has {len(v)} entries; it needs {want}")
            for i, x in enumerate(v, start=1):
                _check(f"{f.name}_{i}", x, math.isfinite(x), "finite")
    for name in _POSITIVE_VECTORS:
        for i, x in enumerate(getattr(c, name), start=1):
            _check(f"{name}_{i}", x, x > 0, "(0, inf)")
    for name in _NONNEGATIVE_VECTORS:
        for i, x in enumerate(getattr(c, name), start=1):
            _check(f"{name}_{i}", x, x >= 0, "[0, inf)")
    for i, x in enumerate(c.rho_c, start=1):
        _check(f"rho_c_{i}", x, 0 < x <= 1, "(0, 1]")
    for i, (mu, s1, s2) in enumerate(zip(c.mu, c.s1, c.s2), start=1):
        _check(f"mu_{i}", mu, 0 < mu < 1, "(0, 1)")
        _check(f"s1_{i}", s1, s1 > s2 / (1 - mu), f"(s2/(1 - mu), inf) = ({s2 / (1 - mu):g}, inf)")
    for name in ("n1", "n2"):
        v = getattr(c, name)
        _check(name, v, isinstance(v, int) and v > 0 and v % 2 == 1, "positive odd integers")
    _check("n1/n2", c.n1 / c.n2, 0.5 < c.n1 / c.n2 < 1, "(1/2, 1)")
    for name in ("m", "a", "Ix", "Iy", "Iz", "R_d", "L1_d", "L2_d", "fuzzy_width"):
        v = getattr(c, name)
        _check(name, v, math.isfinite(v) and v > 0, "(0, inf)")
    _check("g", c.g, math.isfinite(c.g) and c.g >= 0, "[0, inf)")
    _check("fuzzy_centers", c.fuzzy_centers, len(c.fuzzy_centers) >= 1, "at least one centre")
    _check("thrust_floor", c.thrust_floor, 0 <= c.thrust_floor <= 1, "[0, 1]")
    _check("tilt_max", c.tilt_max, 0 < c.tilt_max < math.pi / 2, "(0, pi/2)")
    _check("scheme", c.scheme, c.scheme in SCHEMES, str(SCHEMES))
    _check("trigger", c.trigger, c.trigger in TRIGGER_MODES, str(TRIGGER_MODES))
    _check("attitude_reference", c.attitude_reference, c.attitude_reference in ATTITUDE_REFERENCE_SOURCES,
           str(ATTITUDE_REFERENCE_SOURCES))
    _check("n_sub", c.n_sub, isinstance(c.n_sub, int) and c.n_sub >= 1, "integers >= 1")
    _check("beta_form", c.beta_form, c.beta_form in BETA_FORMS, str(BETA_FORMS))
    _check("mu_base", c.mu_base, c.mu_base in MU_BASES, str(MU_BASES))
    _check("Gamma_max", c.Gamma_max, c.Gamma_max > 0, "(0, inf]")
    _check("f_max", c.f_max, math.isfinite(c.f_max) and c.f_max >= 0, "[0, inf) (0: off)")
    _check("k_m", c.k_m, math.isfinite(c.k_m) and c.k_m > 0, "(0, inf)")
    _check("rotor_layout", c.rotor_layout, c.rotor_layout in ROTOR_LAYOUTS, str(ROTOR_LAYOUTS))
    for i, x in enumerate(c.u_max, start=1):
        _check(f"u_max_{i}", x, x >= 0, "[0, inf) (0: off)")
    _check("thrust_keep", c.thrust_keep, 0 <= c.thrust_keep <= 1, "[0, 1]")
    _check("aw_gain", c.aw_gain, 0 <= c.aw_gain <= 1, "[0, 1]")
    _check("wn_d", c.wn_d, math.isfinite(c.wn_d) and c.wn_d >= 0, "[0, inf) (0: off)")
    _check("rate_d", c.rate_d, c.rate_d > 0, "(0, inf]")
    _check("accel_d", c.accel_d, c.accel_d > 0, "(0, inf]")
    for i, x in enumerate(c.dob_wn, start=1):
        _check(f"dob_wn_{i}", x, x >= 0, "[0, inf) (0: off)")
    for i, x in enumerate(c.dob_lead, start=1):
        _check(f"dob_lead_{i}", x, x >= 0, "[0, inf)")
    for i, x in enumerate(c.dob_ff_wn, start=1):
        _check(f"dob_ff_wn_{i}", x, math.isfinite(x) and x >= 0, "[0, inf) (0: off)")
    for i, x in enumerate(c.u_switch, start=1):
        _check(f"u_switch_{i}", x, x >= 0, "[0, inf) (0: off)")
    for i, x in enumerate(c.band_share, start=1):
        _check(f"band_share_{i}", x, 0 <= x <= 1, "[0, 1] (1: eqs. (16)/(27))")
    for i, x in enumerate(c.noise_k, start=1):
        _check(f"noise_k_{i}", x, math.isfinite(x) and x >= 0, "[0, inf) (0: off)")
    _check("noise_tau", c.noise_tau, math.isfinite(c.noise_tau) and c.noise_tau > 0, "(0, inf)")
    for i, x in enumerate(c.hold_slope, start=1):
        _check(f"hold_slope_{i}", x, 0 <= x <= 1, "[0, 1] (0: zero-order hold)")
    _check("dob_tau", c.dob_tau, math.isfinite(c.dob_tau) and c.dob_tau >= 0, "[0, inf) (0: no lag)")
    _check("t_ramp", c.t_ramp, math.isfinite(c.t_ramp) and c.t_ramp >= 0, "[0, inf) (0: off)")
