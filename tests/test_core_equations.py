"""The controller's equations, one by one, at a constructed state (core tier).

Each expected value is written here with scalar `math` formulas straight from
controller_fmu/README.md (the team's reading of the paper), not from core.py. The test puts the
Controller into a chosen state and compares what its public API returns
(Controller.evaluate -> ControlOutput, Controller.derivative) with those formulas:

- alpha1 (5)/(18), the error compensation inputs zeta1, zeta2;
- alpha2 (11)/(22): every term, including the sign of the v1 term, the fuzzy term and
  g*Lambda_hat;
- beta (15)/(25) and the trigger (16)/(27) with channels that fire and channels that hold;
- the position-to-attitude conversion from the transmitted u_a, with the thrust floor and the
  tilt limit;
- the fuzzy phi^T phi over the explicit rule grid (Sect. 2.2);
- the adaptive laws (13), (14), (24), the compensation (6), (12), (19), (23), the filter (4)
  and the phi_d/theta_d differentiator, via Controller.derivative;
- the baselines' filters and compensation (README "Baselines").

Every gain differs per channel, n = 7/9 rather than the default, and the model constants differ
from the plant's, so a wrong index, a hard-coded constant or a swapped gain shows up. Every term
of alpha2 is far from zero at the constructed state, so flipping the sign of any one of them
moves alpha2 by twice that term. Tolerance: 1e-12 relative (the formulas agree up to the order
of floating-point operations).
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from controller_fmu.core import N_STATES, Controller
from controller_fmu.parameters import ControllerParameters

# The controller's state vector X, in the order the core keeps it (pinned by
# test_state_layout below through public behaviour).
EPS1, EPS2, Z1, Z2, LAM = (slice(6 * k, 6 * k + 6) for k in range(5))
GAM, W1, W2 = slice(30, 33), slice(33, 35), slice(35, 37)
DV, DH, DU = slice(37, 43), slice(43, 49), slice(49, 55)  # flight profile: the disturbance observer
EF = slice(55, 61)  # its innovation through dob_ff_wn's low-pass
REL = 1e-12

PARAMS = dict(
    R=(0.01, 0.012, 0.011, 0.013, 0.009, 0.014),
    L1=(8.0, 7.0, 9.0, 6.5, 8.5, 7.5),
    L2=(5.0, 4.5, 5.5, 4.0, 6.0, 5.2),
    p1=(2.0, 2.2, 1.8, 2.5, 1.6, 2.1),
    p2=(3.0, 3.3, 2.7, 3.6, 2.9, 3.1),
    q1=(3.0, 2.8, 3.2, 2.6, 3.4, 3.1),
    q2=(4.0, 3.7, 4.3, 3.9, 4.4, 4.1),
    r1=(3.0, 3.1, 2.9, 3.3, 2.7, 3.2),
    r2=(4.0, 4.2, 3.8, 4.1, 3.6, 4.3),
    k1=(2.0, 2.3, 1.7, 2.4, 1.9, 2.2),
    l1=(3.0, 2.6, 3.4, 2.8, 3.3, 3.1),
    k2=(2.0, 1.6, 2.5),
    l2=(5.0, 4.4, 5.6),
    h=(0.1, 0.12, 0.09),
    mu=(0.5, 0.4, 0.45, 0.5, 0.35, 0.3),
    kappa=(10.0, 8.0, 12.0, 9.0, 11.0, 10.5),
    s1=(5.0, 4.0, 6.0, 3.0, 2.5, 2.0),
    s2=(2.0, 1.5, 2.5, 1.0, 1.2, 0.8),
    rho_c=(0.8, 0.85, 0.9, 0.75, 0.8, 0.95),
    n1=7, n2=9,
    fuzzy_width=0.8,
    m=2.2, g=9.81, a=0.25, Ix=0.6, Iy=0.5, Iz=1.1,
    R_d=0.02, L1_d=6.0, L2_d=4.0,
    thrust_floor=0.1, tilt_max=1.0,
)

# the constructed sample at t_k ...
T = 3.7
ETA = (0.12, -0.08, 0.3, 1.4, 0.6, -0.2)
ETA_DOT = (0.5, -0.7, 0.9, 0.2, -0.3, 0.4)
REF = (0.05, 0.45, 0.55, 0.1)  # psi_d, z_d, x_d, y_d
REF_DOT = (0.01, 0.125, 0.2, -0.3)
# ... and state: filter (eps1 = alpha1c, eps2 = alpha1c_dot), compensation z1, z2, estimates,
# and the phi_d/theta_d differentiator (w1 ~ (phi_d, theta_d), w2 ~ their derivatives)
STATE = dict(
    eps1=(0.1, -0.5, 0.6, 0.1, -0.2, 0.25),
    eps2=(1.5, -2.0, 0.7, 0.3, -0.4, 0.2),
    z1=(0.02, -0.03, 0.04, -0.01, 0.015, -0.02),
    z2=(0.09, 0.04, -0.06, 0.03, -0.02, 0.01),
    Lam=(0.3, -0.2, 0.1, 0.4, -0.3, 0.2),
    Gam=(2.0, 1.5, 3.0),
    w1=(0.1, -0.05),
    w2=(0.3, -0.2),
)
# channels whose trigger is made to fire at t_k (the others hold their previous u_a)
FIRE = (True, False, True, False, True, False)


def sig(x: float, n: float) -> float:
    """sig(x)^n = sign(x)|x|^n."""
    return math.copysign(abs(x) ** n, x) if x != 0 else 0.0


def g_i(P) -> tuple[float, ...]:
    return (P["a"] / P["Ix"], P["a"] / P["Iy"], 1.0 / P["Iz"]) + (1.0 / P["m"],) * 3


def fuzzy_S(x1: float, x2: float, centers, width: float) -> float:
    """phi^T phi of a two-input fuzzy system over the explicit rule grid: Gaussian memberships
    exp(-(x - c)^2 / (2 w^2)), product inference, normalised by the sum of the rule strengths."""
    mu1 = [math.exp(-(x1 - c) ** 2 / (2 * width ** 2)) for c in centers]
    mu2 = [math.exp(-(x2 - c) ** 2 / (2 * width ** 2)) for c in centers]
    w = [a * b for a, b in itertools.product(mu1, mu2)]
    total = sum(w)
    return sum((wi / total) ** 2 for wi in w)


def conversion(u4: float, u5: float, u6: float, psi: float, P) -> tuple[float, float, float]:
    """End of Sect. 3.2 with the thrust floor and the tilt limit (controller_fmu/README.md)."""
    mg = P["m"] * P["g"]
    U4 = u4 + mg
    if P["thrust_floor"] > 0:
        U4 = max(U4, P["thrust_floor"] * mg)
    tau_T = math.sqrt(U4 ** 2 + u5 ** 2 + u6 ** 2)
    lim = P["tilt_max"]
    phi_d = math.asin((u5 * math.sin(psi) - u6 * math.cos(psi)) / tau_T)
    theta_d = math.atan((u5 * math.cos(psi) + u6 * math.sin(psi)) / U4)
    return tau_T, min(max(phi_d, -lim), lim), min(max(theta_d, -lim), lim)


def channel_laws(i, P, S, eta_d, eta_d_dot, scheme="FTCFB"):
    """Laws of channel i (0-based) at the constructed state: a dict of every intermediate."""
    n = P["n1"] / P["n2"]
    g = g_i(P)[i]
    s = STATE
    z1, z2 = (0.0, 0.0) if scheme == "DSC" else (s["z1"][i], s["z2"][i])  # DSC: no compensation
    v1 = ETA[i] - eta_d
    zeta1 = v1 - z1
    alpha1 = -P["p1"][i] * v1 + eta_d_dot - P["q1"][i] * sig(zeta1, n)  # (5)/(18)
    alpha1c = s["eps1"][i]
    # alpha1c_dot: eps2 of filter (4) (FTCFB, CFB); (alpha1 - alpha1c)/R for DSC
    alpha1c_dot = (alpha1 - alpha1c) / P["R"][i] if scheme == "DSC" else s["eps2"][i]
    v2 = ETA_DOT[i] - alpha1c
    zeta2 = v2 - z2
    terms = {  # the bracket of (11)/(22), term by term
        "p2 v2": P["p2"][i] * v2,
        "q2 sig(zeta2)^n": P["q2"][i] * sig(zeta2, n),
        "v1": v1,
        "-alpha1c_dot": -alpha1c_dot,
        "zeta2": zeta2,
        "g Lambda_hat": g * s["Lam"][i],
    }
    if i < 3:
        terms["fuzzy"] = zeta2 * s["Gam"][i] * S[i] / (2 * P["h"][i] ** 2)
    alpha2 = sum(terms.values()) / (g * P["rho_c"][i])  # (11)/(22)
    mu, kappa, s1 = P["mu"][i], P["kappa"][i], P["s1"][i]
    beta = -(1 + mu) * (alpha2 * math.tanh(zeta2 * alpha2 / kappa) + s1 * math.tanh(zeta2 * s1 / kappa))  # (15)
    return dict(v1=v1, zeta1=zeta1, alpha1=alpha1, alpha1c=alpha1c, z1=z1, z2=z2, v2=v2, zeta2=zeta2,
                terms=terms, alpha2=alpha2, beta=beta, g=g)


def previous_u_a(beta: float, mu: float, s2: float, fire: bool) -> float:
    """A held u_a for which (16) fires (or holds) at beta, well away from the threshold."""
    if fire:  # |beta - u| = d with d (1 - mu) = 2 (mu |beta| + s2): above mu |u| + s2
        return beta - 2 * (mu * abs(beta) + s2) / (1 - mu)
    return beta + 0.5 * s2  # |beta - u| = s2/2 < mu |u| + s2


def expected(P, scheme="FTCFB"):
    """The whole evaluate() at the constructed state, channel by channel, from the README."""
    S = [fuzzy_S(ETA_DOT[1], ETA_DOT[2], P["centers"], P["fuzzy_width"]),  # f_1(theta_dot, psi_dot)
         fuzzy_S(ETA_DOT[0], ETA_DOT[2], P["centers"], P["fuzzy_width"]),  # f_2(phi_dot, psi_dot)
         fuzzy_S(ETA_DOT[0], ETA_DOT[1], P["centers"], P["fuzzy_width"])]  # f_3(phi_dot, theta_dot)
    ch = [None] * 6
    u_prev = [0.0] * 6
    u_a = [0.0] * 6
    for i in (3, 4, 5):  # position first: its u_a feeds the conversion
        ch[i] = channel_laws(i, P, S, REF[i - 2], REF_DOT[i - 2], scheme)
        u_prev[i] = previous_u_a(ch[i]["beta"], P["mu"][i], P["s2"][i], FIRE[i])
        u_a[i] = ch[i]["beta"] if FIRE[i] else u_prev[i]  # (26)-(27)
    tau_T, phi_d, theta_d = conversion(u_a[3], u_a[4], u_a[5], ETA[2], P)
    eta_d = [phi_d, theta_d, REF[0], REF[1], REF[2], REF[3]]
    eta_d_dot = [STATE["w2"][0], STATE["w2"][1], REF_DOT[0], REF_DOT[1], REF_DOT[2], REF_DOT[3]]
    for i in (0, 1, 2):
        ch[i] = channel_laws(i, P, S, eta_d[i], eta_d_dot[i], scheme)
        u_prev[i] = previous_u_a(ch[i]["beta"], P["mu"][i], P["s2"][i], FIRE[i])
        u_a[i] = ch[i]["beta"] if FIRE[i] else u_prev[i]
    return dict(ch=ch, S=S, u_prev=u_prev, u_a=u_a, tau_T=tau_T, eta_d=eta_d, eta_d_dot=eta_d_dot)


def constructed(scheme="FTCFB", **over):
    """(Controller in the constructed state with the held u_a of `expected`, its output at t_k,
    the expectation, the parameter dict)."""
    P = {**PARAMS, "scheme": scheme, **over}
    cp = ControllerParameters(**P)
    P["centers"] = cp.fuzzy_centers
    exp = expected(P, scheme)
    ctrl = Controller(cp)
    ctrl.commit(ctrl.evaluate(0.0, ETA, ETA_DOT, REF, REF_DOT))  # past the first sample
    X = np.zeros(N_STATES)
    for sl, key in ((EPS1, "eps1"), (EPS2, "eps2"), (Z1, "z1"), (Z2, "z2"), (LAM, "Lam"), (GAM, "Gam"),
                    (W1, "w1"), (W2, "w2")):
        X[sl] = STATE[key]
    if scheme == "DSC":
        X[EPS2] = X[Z1] = X[Z2] = 0.0  # no second filter state and no compensation
    ctrl.X = X
    ctrl.u_a = np.array(exp["u_prev"])
    out = ctrl.evaluate(T, ETA, ETA_DOT, REF, REF_DOT)
    return ctrl, out, exp, P


def approx(x):
    return pytest.approx(x, rel=REL, abs=1e-15)


# ----------------------------------------------------------------------------- state layout
def test_state_layout():
    """The layout above, from public behaviour: a fresh controller starts its filters at alpha1
    and the differentiator at (phi_d, theta_d) of the first sample, z and the estimates at 0
    (README "Initial state"); Lambda_hat and Gamma_hat read their slices of X."""
    ctrl = Controller(ControllerParameters(**PARAMS))
    out = ctrl.evaluate(0.0, ETA, ETA_DOT, REF, REF_DOT)
    X = ctrl.X
    assert X.shape == (N_STATES,) == (61,)
    np.testing.assert_array_equal(X[EPS1], out.alpha1)
    np.testing.assert_array_equal(X[W1], out.eta_d[:2])
    assert not X[EPS2].any() and not X[Z1].any() and not X[Z2].any() and not X[LAM].any()
    assert not X[GAM].any() and not X[W2].any()
    np.testing.assert_array_equal(X[DV], ETA_DOT)  # the observer starts at the measured rates
    assert not X[DH].any() and not X[DU].any() and not X[EF].any()
    ctrl.X = np.arange(N_STATES, dtype=float)
    np.testing.assert_array_equal(ctrl.Lambda_hat, np.arange(24, 30))
    np.testing.assert_array_equal(ctrl.Gamma_hat, np.arange(30, 33))


# ----------------------------------------------------------------------------- algebra at t_k
@pytest.fixture(scope="module")
def ftcfb():
    return constructed()


def test_every_alpha2_term_is_significant(ftcfb):
    """At the constructed state no term of (11)/(22) is negligible, so a flipped or dropped term
    changes alpha2 by far more than the tolerance: at least 1e-4 of the bracket (the v1 term
    too). Both trigger outcomes occur, and the tilt limit is not active (checked separately)."""
    _, out, exp, P = ftcfb
    for i, c in enumerate(exp["ch"]):
        bracket = sum(c["terms"].values())
        for name, term in c["terms"].items():
            assert abs(term) > 1e-4 * abs(bracket), (i, name, term, bracket)
        assert abs(c["v1"]) > 0.01, (i, c["v1"])
    assert out.events.any() and not out.events.all()
    assert max(abs(exp["eta_d"][0]), abs(exp["eta_d"][1])) < P["tilt_max"] - 0.05


def test_alpha1_eq_5_and_18(ftcfb):
    """alpha1 = -p1 v1 + eta_d_dot - q1 sig(v1 - z1)^n, with eta_d of the conversion (attitude)
    or the reference (position), and v1 = eta - eta_d."""
    _, out, exp, _ = ftcfb
    assert out.v1.tolist() == approx([c["v1"] for c in exp["ch"]])
    assert out.alpha1.tolist() == approx([c["alpha1"] for c in exp["ch"]])
    assert out.eta_d.tolist() == approx(exp["eta_d"])
    assert out.eta_d_dot.tolist() == approx(exp["eta_d_dot"])


def test_alpha2_eq_11_and_22(ftcfb):
    """alpha2 = (p2 v2 + q2 sig(zeta2)^n + v1 - alpha1c_dot + zeta2 + [zeta2 Gamma_hat phi^T phi
    / (2 h^2)] + g Lambda_hat) / (g rho_c), the bracket for attitude only; zeta2 = eta_dot -
    alpha1c - z2."""
    _, out, exp, _ = ftcfb
    assert out.zeta2.tolist() == approx([c["zeta2"] for c in exp["ch"]])
    assert out.alpha2.tolist() == approx([c["alpha2"] for c in exp["ch"]])


def test_alpha2_v1_term_has_a_plus_sign(ftcfb):
    """The v1 term enters (11) with +1/(g rho_c): the same state with v1 of the opposite sign in
    that term alone would give alpha2 - 2 v1/(g rho_c), which is what a sign flip produces."""
    _, out, exp, _ = ftcfb
    for i, c in enumerate(exp["ch"]):
        flipped = c["alpha2"] - 2 * c["v1"] / (c["g"] * PARAMS["rho_c"][i])
        assert out.alpha2[i] == approx(c["alpha2"])
        assert abs(out.alpha2[i] - flipped) > 1e3 * REL * abs(c["alpha2"])


def test_fuzzy_basis_norm_over_the_rule_grid(ftcfb):
    """phi^T phi of f_1(theta_dot, psi_dot), f_2(phi_dot, psi_dot), f_3(phi_dot, theta_dot) over
    the explicit 5 x 5 rule grid (Sect. 2.2), in (1/25, 1]."""
    _, out, exp, _ = ftcfb
    assert out.fuzzy_S.tolist() == approx(exp["S"])
    assert all(1 / 25 < s <= 1 for s in exp["S"])


def test_beta_eq_15_and_25(ftcfb):
    """beta = -(1 + mu)(alpha2 tanh(zeta2 alpha2 / kappa) + s1 tanh(zeta2 s1 / kappa))."""
    _, out, exp, _ = ftcfb
    assert out.beta.tolist() == approx([c["beta"] for c in exp["ch"]])


def test_trigger_eq_16_and_27(ftcfb):
    """A channel transmits iff |beta - u_a| >= mu |u_a| + s2 (u_a the held value); then u_a =
    beta, otherwise it keeps its held value exactly."""
    _, out, exp, P = ftcfb
    for i in range(6):
        b, u = exp["ch"][i]["beta"], exp["u_prev"][i]
        assert (abs(b - u) >= P["mu"][i] * abs(u) + P["s2"][i]) is FIRE[i]
    assert out.events.tolist() == list(FIRE)
    for i in range(6):
        if FIRE[i]:
            assert out.u_a[i] == approx(exp["ch"][i]["beta"])
        else:
            assert out.u_a[i] == exp["u_prev"][i]


def test_conversion_uses_the_transmitted_u_a(ftcfb):
    """tau_T, phi_d, theta_d come from the transmitted (u_a_4, u_a_5, u_a_6) and the measured psi;
    a held position channel contributes its held value, not beta."""
    _, out, exp, _ = ftcfb
    assert out.tau_T == approx(exp["tau_T"])
    assert [out.eta_d[0], out.eta_d[1]] == approx(exp["eta_d"][:2])
    assert not FIRE[3] and out.u_a[3] != out.beta[3]


def test_conversion_from_beta_when_asked():
    """attitude_reference = "intermediate": the conversion uses beta_4..6 instead."""
    _, out, exp, P = constructed(attitude_reference="intermediate")
    tau_T, phi_d, theta_d = conversion(*(exp["ch"][i]["beta"] for i in (3, 4, 5)), ETA[2], P)
    assert out.tau_T == approx(tau_T)
    assert [out.eta_d[0], out.eta_d[1]] == approx([phi_d, theta_d])


def test_split_conversion_references_from_beta_thrust_from_the_held_input():
    """attitude_reference = "split": phi_d, theta_d from beta_4..6, tau_T from the held u_a_4..6
    (the constructed sample holds z, so the two differ)."""
    _, held, exp, _ = constructed()
    _, out, exp_b, P = constructed(attitude_reference="split")
    _, phi_d, theta_d = conversion(*(exp_b["ch"][i]["beta"] for i in (3, 4, 5)), ETA[2], P)
    assert out.tau_T == approx(held.tau_T) and out.tau_T == approx(exp["tau_T"])
    assert [out.eta_d[0], out.eta_d[1]] == approx([phi_d, theta_d])
    assert [out.eta_d[0], out.eta_d[1]] != approx([held.eta_d[0], held.eta_d[1]])


@pytest.mark.parametrize("u_pos,psi,floor,what", [
    ((1.5, 2.0, -1.2), 0.4, 0.1, "nominal"),
    ((-20.0, 0.8, 0.5), 0.3, 0.1, "thrust floor: u4 + m g = 1.58 N < 0.1 m g = 2.158 N"),
    ((-20.0, 0.8, 0.5), 0.3, 0.0, "no floor: the paper's formula with u4 + m g = 1.58 N"),
    ((-30.0, 0.8, 0.5), 0.3, 0.0, "no floor, u4 + m g < 0: theta_d = atan(./negative)"),
    ((0.0, 100.0, -10.0), 1.0, 0.1, "tilt limit on phi_d and theta_d"),
    ((0.0, -100.0, 10.0), 1.0, 0.1, "tilt limit, negative"),
])
def test_attitude_conversion_thrust_floor_and_tilt_limit(u_pos, psi, floor, what):
    """U4 = u4 + m g (>= thrust_floor m g when thrust_floor > 0), tau_T = sqrt(U4^2 + u5^2 +
    u6^2), phi_d = asin((u5 sin psi - u6 cos psi) / tau_T) and theta_d = atan((u5 cos psi +
    u6 sin psi) / U4), each bounded by +-tilt_max."""
    P = {**PARAMS, "thrust_floor": floor}
    ctrl = Controller(ControllerParameters(**P))
    got = ctrl.attitude_reference(u_pos, psi)
    want = conversion(*u_pos, psi, P)
    assert list(got) == approx(list(want)), what
    mg = P["m"] * P["g"]
    if "thrust floor" in what:
        U4 = P["thrust_floor"] * mg
        assert got[0] == approx(math.sqrt(U4 ** 2 + u_pos[1] ** 2 + u_pos[2] ** 2))
    if "tilt limit" in what:
        assert abs(got[1]) == approx(P["tilt_max"]) and abs(got[2]) == approx(P["tilt_max"])
        assert math.copysign(1, got[1]) == math.copysign(1, u_pos[1] * math.sin(psi) - u_pos[2] * math.cos(psi))


# ----------------------------------------------------------------------------- dynamics over [t_k, t_k + h]
def expected_derivative(exp, P, scheme="FTCFB"):
    """dX/dt from the README's filter (4), compensation (6)/(12)/(19)/(23), adaptive laws
    (13)/(14)/(24) and the phi_d/theta_d differentiator, at the constructed state."""
    n = P["n1"] / P["n2"]
    s = STATE
    d = np.zeros(N_STATES)
    for i, c in enumerate(exp["ch"]):
        R, L1, L2 = P["R"][i], P["L1"][i], P["L2"][i]
        e1, e2, a1 = c["alpha1c"], (0.0 if scheme == "DSC" else s["eps2"][i]), c["alpha1"]
        if scheme == "FTCFB":  # (4)
            d[EPS1][i], d[EPS2][i] = e2, (-L1 * math.atan(e1 - a1) - L2 * math.atan(R * e2)) / R ** 2
        elif scheme == "CFB":  # (4) linearised: atan x ~ x
            d[EPS1][i], d[EPS2][i] = e2, (-L1 * (e1 - a1) - L2 * R * e2) / R ** 2
        else:  # DSC: R alpha1c' = alpha1 - alpha1c
            d[EPS1][i], d[EPS2][i] = (a1 - e1) / R, 0.0
        z1, z2 = c["z1"], c["z2"]
        r1, r2 = (P["r1"][i], P["r2"][i]) if scheme == "FTCFB" else (0.0, 0.0)
        if scheme != "DSC":  # (6), (12), (19), (23)
            d[Z1][i] = -P["p1"][i] * z1 + z2 + (e1 - a1) - r1 * sig(z1, n)
            d[Z2][i] = -P["p2"][i] * z2 - z1 - r2 * sig(z2, n)
        d[LAM][i] = P["k1"][i] * c["g"] * c["zeta2"] - P["l1"][i] * s["Lam"][i]  # (13), (24)
        if i < 3:  # (14)
            d[GAM][i] = P["k2"][i] * c["zeta2"] ** 2 * exp["S"][i] / (2 * P["h"][i] ** 2) - P["l2"][i] * s["Gam"][i]
    for j in (0, 1):  # filter (4) on phi_d, theta_d with R_d, L1_d, L2_d
        w1, w2, target = s["w1"][j], s["w2"][j], exp["eta_d"][j]
        d[W1][j] = w2
        d[W2][j] = (-P["L1_d"] * math.atan(w1 - target) - P["L2_d"] * math.atan(P["R_d"] * w2)) / P["R_d"] ** 2
    return d


def _check_blocks(got, want):
    for name, sl in (("eps1'", EPS1), ("eps2'", EPS2), ("z1'", Z1), ("z2'", Z2), ("Lambda_hat'", LAM),
                     ("Gamma_hat'", GAM), ("w1'", W1), ("w2'", W2)):
        assert got[sl].tolist() == approx(want[sl].tolist()), name


def test_derivative_filter_compensation_and_adaptive_laws(ftcfb):
    """Controller.derivative at the constructed state: eps1' = eps2, eps2' = (-L1 atan(eps1 -
    alpha1) - L2 atan(R eps2)) / R^2; z1' = -p1 z1 + z2 + (alpha1c - alpha1) - r1 sig(z1)^n,
    z2' = -p2 z2 - z1 - r2 sig(z2)^n; Lambda_hat' = k1 g zeta2 - l1 Lambda_hat; Gamma_hat' =
    k2 zeta2^2 phi^T phi / (2 h^2) - l2 Gamma_hat; the differentiator on (phi_d, theta_d)."""
    ctrl, out, exp, P = ftcfb
    got = ctrl.derivative(ctrl.X.copy(), out)
    want = expected_derivative(exp, P)
    _check_blocks(got, want)
    assert np.all(np.abs(want[LAM]) > 1e-3) and np.all(np.abs(want[Z1]) > 1e-3)


@pytest.mark.parametrize("scheme", ["CFB", "DSC"])
def test_baseline_equations(scheme):
    """CFB: the linearised filter and the compensation without r-terms; DSC: the first-order
    filter R alpha1c' = alpha1 - alpha1c, alpha1c_dot = (alpha1 - alpha1c)/R in alpha2, and no
    compensation (z = 0). Everything else as in FTCFB."""
    ctrl, out, exp, P = constructed(scheme)
    assert out.alpha2.tolist() == approx([c["alpha2"] for c in exp["ch"]])
    assert out.beta.tolist() == approx([c["beta"] for c in exp["ch"]])
    got = ctrl.derivative(ctrl.X.copy(), out)
    _check_blocks(got, expected_derivative(exp, P, scheme))
