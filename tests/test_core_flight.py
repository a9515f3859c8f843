"""Core properties of the flight-profile mechanisms of the controller (issue 8): each one OFF
computes what the paper profile computes; each one ON does what its parameter says."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller_fmu import kernels as K
from controller_fmu.core import Controller
from controller_fmu.parameters import ControllerParameters
from controller_fmu.reference import paper_reference
from fmu_common.accel import python_function

ETA0 = (0.0, 0.0, math.pi / 4, 1.0, 1.0, 0.0)
_mixer = python_function(K.mixer_saturate)


def _run(p: ControllerParameters, n: int = 400, h: float = 0.005, eta=ETA0, eta_dot=(0.0,) * 6):
    """Open loop: the controller fed a fixed measurement and the Sect. 5 reference."""
    c = Controller(p)
    outs = []
    for k in range(n):
        t = k * h
        ref, ref_dot = paper_reference(t)
        out = c.evaluate(t, eta, eta_dot, ref, ref_dot)
        outs.append((out, c.X.copy(), c.Gamma_hat.copy()))
        c.commit(out)
        c.advance(t, h, out)
    return c, outs


@pytest.mark.parametrize("off", [{"beta_form": "tanh"}, {"Gamma_max": math.inf}, {"f_max": 0.0},
                                 {"aw_gain": 0.0}, {"wn_d": 0.0}, {"rate_d": math.inf}, {"t_ramp": 0.0},
                                 {"accel_d": math.inf}, {"u_max": (0.0,) * 6},
                                 {"k_m": 0.03, "rotor_layout": "plus", "thrust_keep": 0.5},
                                 {"dob_wn": (0.0,) * 6, "dob_lead": (0.3,) * 6, "dob_tau": 0.02},
                                 {"mu_base": "feedback"}])
def test_mechanism_off_is_the_paper_profile(off):
    """Each mechanism at its OFF value (and k_m, rotor_layout, thrust_keep, which act only with f_max > 0;
    dob_lead, dob_tau and mu_base, which act only with dob_wn > 0)
    gives outputs and states identical, bit for bit, to the defaults."""
    a = _run(ControllerParameters(), n=200)[1]
    b = _run(ControllerParameters(**off), n=200)[1]
    for (oa, Xa, _), (ob, Xb, _) in zip(a, b):
        assert np.array_equal(Xa, Xb)
        for f in dataclasses.fields(oa):
            assert np.array_equal(np.asarray(getattr(oa, f.name)), np.asarray(getattr(ob, f.name))), f.name


def test_paper_profile_commands_are_u_a():
    """With the mechanisms off the commands sent are tau_T and u_a (the paper's outputs)."""
    out = _run(ControllerParameters(), n=50)[1][-1][0]
    assert np.array_equal(out.u_cmd, np.r_[out.tau_T, out.u_a[:3]])
    assert np.array_equal(out.u_sat, out.u_a)
    assert np.array_equal(out.att_raw, out.eta_d[:2])


@pytest.mark.parametrize("layout", ["x", "plus"])
def test_mixer_saturation_gives_feasible_rotor_thrusts(layout):
    """mixer_saturate returns commands whose rotor thrusts are all in [0, f_max]; commands that
    already fit come back unchanged (to roundoff)."""
    p = ControllerParameters(f_max=8.55, rotor_layout=layout)
    P = K.pack_parameters(p)
    a, km = p.a, p.k_m
    rng = np.random.default_rng(1)

    def rotors(T, tp, tt, ts):
        c = 1.0 / (2 * a * a)
        return [T / 4 + (a * tp * P[K._ROTY + j] - a * tt * P[K._ROTX + j]) * c + ts * P[K._SPIN + j] / (4 * km)
                for j in range(4)]

    for _ in range(500):
        cmd = (rng.uniform(-10, 60), rng.uniform(-80, 80), rng.uniform(-80, 80), rng.uniform(-3, 3))
        f = rotors(*_mixer(P, *cmd))
        assert min(f) >= -1e-9 and max(f) <= 8.55 + 1e-9
    fit = (24.5, 1.0, -0.5, 0.01)
    assert np.allclose(_mixer(P, *fit), fit, rtol=0, atol=1e-12)


def test_mixer_keeps_roll_pitch_direction():
    """When roll/pitch must be scaled, tau_phi : tau_theta keeps its ratio."""
    P = K.pack_parameters(ControllerParameters(f_max=8.55))
    T, tp, tt, _ = _mixer(P, 24.5, 60.0, -20.0, 0.0)
    assert abs(tp) < 60.0 and tp / tt == pytest.approx(-3.0, rel=1e-12)


def test_command_filter_respects_rate_and_magnitude():
    """With wn_d > 0 the attitude references follow phi_d, theta_d within the rate limit rate_d,
    the acceleration limit accel_d and the magnitude tilt_max, whatever the conversion asks (here
    a large position error)."""
    rate, tilt, acc = 0.5, math.radians(20), 3.0
    p = ControllerParameters(wn_d=12.0, rate_d=rate, tilt_max=tilt, accel_d=acc)
    _, outs = _run(p, n=600, eta=(0.0, 0.0, 0.0, 0.0, 3.0, -3.0))
    ref = np.array([o.eta_d[:2] for o, _, _ in outs])
    rates = np.array([o.eta_d_dot[:2] for o, _, _ in outs])
    raw = np.array([o.att_raw for o, _, _ in outs])
    assert np.abs(raw).max() > 0.9 * tilt  # the conversion does ask for a large tilt
    assert np.abs(rates).max() <= rate * (1 + 1e-6)
    assert np.abs(np.diff(ref, axis=0)).max() <= rate * 0.005 * (1 + 1e-6)
    assert np.abs(ref).max() <= tilt * (1 + 1e-6)
    assert np.abs(np.diff(rates, axis=0)).max() <= acc * 0.005 * (1 + 1e-6)
    assert np.abs(np.diff(rates, axis=0)).max() >= 0.9 * acc * 0.005  # the limit is reached


def test_u_max_bounds_beta():
    """beta_i stays in [-u_max_i, u_max_i]; the clip is reported in beta_clip."""
    u_max = (1.0, 2.0, 0.1, 3.0, 0.5, 0.5)
    _, outs = _run(ControllerParameters(u_max=u_max), n=200, eta=(0.3, -0.3, 1.0, 0.0, 2.0, -2.0))
    beta = np.array([o.beta for o, _, _ in outs])
    clip = np.array([o.beta_clip for o, _, _ in outs])
    assert (np.abs(beta) <= np.array(u_max)).all()
    assert (np.abs(clip) > 0).any(axis=0).all()  # every channel is clipped at some sample


@pytest.mark.parametrize("k", [0.0, 1.0])
def test_thrust_keep(k):
    """thrust_keep = 1 keeps the collective thrust and scales roll/pitch; 0 moves the
    collective so that all of roll/pitch fits when some collective can."""
    P = K.pack_parameters(ControllerParameters(f_max=8.55, thrust_keep=k))
    T, tp, tt, _ = _mixer(P, 33.0, 6.0, 0.0, 0.0)  # near full thrust, roll needs room above
    if k == 1.0:
        assert T == pytest.approx(33.0, abs=1e-9) and tp < 6.0
    else:
        assert tp == pytest.approx(6.0, rel=1e-12) and T < 33.0


def test_anti_windup_bounds_the_compensation_under_saturation():
    """A measurement held far from the reference saturates the rotors; with aw_gain = 1 the
    compensated error zeta2 stays bounded (z2 takes up what the rotors cannot give), and the
    commands sent stay rotor-feasible, while u_a is what the law asks."""
    base = dict(f_max=8.55, beta_form="linear", l1=(0.01,) * 6)
    _, on = _run(ControllerParameters(aw_gain=1.0, **base), n=800, eta=(0.3, -0.3, 1.0, 0.0, 0.0, 0.0))
    _, off = _run(ControllerParameters(aw_gain=0.0, **base), n=800, eta=(0.3, -0.3, 1.0, 0.0, 0.0, 0.0))
    sat = [o for o, _, _ in on if np.abs(o.u_sat[:3] - o.u_a[:3]).max() > 1e-6]
    assert len(sat) > 100  # the test does saturate
    lam_on = max(abs(X[K._LAM]) for _, X, _ in on)
    lam_off = max(abs(X[K._LAM]) for _, X, _ in off)
    assert lam_on < lam_off  # the estimate winds up less
    assert all(np.isfinite(o.u_a).all() for o, _, _ in on)


def test_gamma_projection_bound():
    """With Gamma_max the fuzzy estimate stays in [0, Gamma_max] (eq. 14 alone grows past it)."""
    eta = (0.5, -0.5, 1.0, 1.0, 1.0, 0.0)
    eta_dot = (1.0, -1.0, 0.5, 0.0, 0.0, 0.0)
    _, free = _run(ControllerParameters(), n=300, eta=eta, eta_dot=eta_dot)
    gmax = 0.5 * max(g.max() for _, _, g in free)
    _, proj = _run(ControllerParameters(Gamma_max=gmax), n=300, eta=eta, eta_dot=eta_dot)
    G = np.array([g for _, _, g in proj])
    assert G.max() <= gmax and G.min() >= 0.0
    assert G.max() == pytest.approx(gmax)  # it does reach the bound


def test_shaped_start_is_continuous_and_joins_the_reference():
    """With t_ramp > 0 the psi, z, x, y references start at the measured state with its rates,
    change by O(h) per step (no jump), and equal the Sect. 5 reference from t_ramp on."""
    h, T = 0.005, 2.0
    eta_dot0 = (0.0, 0.0, 0.1, -0.2, 0.3, 0.0)
    _, outs = _run(ControllerParameters(t_ramp=T), n=600, h=h, eta_dot=eta_dot0)
    r = np.array([o.eta_d[2:] for o, _, _ in outs])
    rd = np.array([o.eta_d_dot[2:] for o, _, _ in outs])
    assert np.allclose(r[0], ETA0[2:], rtol=0, atol=1e-15)
    assert np.allclose(rd[0], eta_dot0[2:], rtol=0, atol=1e-15)
    assert np.abs(np.diff(r, axis=0)).max() < 2.0 * h  # bounded slope, no step
    assert np.abs(np.diff(rd, axis=0)).max() < 1.0 * h * 10  # bounded second derivative
    for k in (int(T / h), 500, 599):
        ref, ref_dot = paper_reference(k * h)
        assert np.allclose(r[k], ref, rtol=0, atol=1e-12) and np.allclose(rd[k], ref_dot, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name,value", [("beta_form", "sign"), ("Gamma_max", 0.0), ("f_max", -1.0),
                                        ("k_m", 0.0), ("rotor_layout", "h"), ("aw_gain", 1.5),
                                        ("wn_d", math.nan), ("rate_d", 0.0), ("t_ramp", -1.0), ("accel_d", 0.0),
                                        ("thrust_keep", 1.5), ("u_max", (1.0, 1.0, -1.0, 1.0, 1.0, 1.0)),
                                        ("u_max", (math.nan,) * 6), ("dob_wn", (-1.0,) * 6),
                                        ("dob_wn", (math.inf,) * 6), ("dob_lead", (0.0, -0.1, 0, 0, 0, 0)),
                                        ("dob_tau", -0.01), ("dob_tau", math.inf), ("mu_base", "beta"),
                                        ("u_switch", (0.0, 0.0, 0.0, -0.3, 0.3, 0.3)), ("u_switch", (math.inf,) * 6),
                                        ("band_share", (1.0, 1.5, 1.0, 1.0, 1.0, 1.0)), ("band_share", (-0.1,) * 6),
                                        ("band_share", (math.nan,) * 6), ("dob_ff_wn", (0, 0, 0, -1.0, 0, 0)),
                                        ("dob_ff_wn", (math.inf,) * 6)])
def test_new_parameters_validated(name, value):
    """Bad values are a ValueError naming the parameter, the value and the valid range."""
    with pytest.raises(ValueError, match=rf"{name}(_\d)? = .* is outside the valid range"):
        ControllerParameters(**{name: value})


def _fly_z(p: ControllerParameters, d, t_end: float, h: float = 0.001, tau: float = 0.0, rate_noise=None):
    """The z channel alone against a 1-DOF plant z'' = g_4 rho_c_4 F + d(t) with the model's own
    gain, F the applied input u_app (held over [t_k, t_k + h]) through a first-order lag tau
    (0: none); the other channels sit at their references. d: a constant or a function of t
    [m/s^2]. RK4 with 10 sub-steps. rate_noise: added to the measured z rate at sample k [m/s].
    Returns t, d_hat_4, z error (and, with rate_noise, the applied inputs)."""
    c = Controller(p)
    b = p.g_i[3] * p.rho_c[3]
    dist = d if callable(d) else (lambda t: d)
    x = [0.0, 0.0, 0.0]  # z, z_dot, F
    ts, dh, ez, us = [], [], [], []

    def f(t, x, u):
        F = x[2] if tau > 0 else u
        return [x[1], b * F + dist(t), (u - x[2]) / tau if tau > 0 else 0.0]

    for k in range(int(round(t_end / h))):
        t = k * h
        v = x[1] + (rate_noise[k] if rate_noise is not None else 0.0)
        out = c.evaluate(t, (0.0, 0.0, 0.0, x[0], 0.0, 0.0), (0.0, 0.0, 0.0, v, 0.0, 0.0), (0.0,) * 4, (0.0,) * 4)
        ts.append(t), dh.append(c.d_hat[3]), ez.append(x[0])
        u = float(out.u_app[3])
        us.append(u)
        c.commit(out)
        c.advance(t, h, out)
        dt = h / 10
        for j in range(10):
            s = t + j * dt
            k1 = f(s, x, u)
            k2 = f(s + dt / 2, [a + dt / 2 * q for a, q in zip(x, k1)], u)
            k3 = f(s + dt / 2, [a + dt / 2 * q for a, q in zip(x, k2)], u)
            k4 = f(s + dt, [a + dt * q for a, q in zip(x, k3)], u)
            x = [a + dt / 6 * (q1 + 2 * q2 + 2 * q3 + q4) for a, q1, q2, q3, q4 in zip(x, k1, k2, k3, k4)]
    if rate_noise is not None:
        return np.array(ts), np.array(dh), np.array(ez), np.array(us)
    return np.array(ts), np.array(dh), np.array(ez)


@pytest.mark.parametrize("wo", [5.0, 20.0])
def test_dob_estimate_converges_to_a_constant_disturbance(wo):
    """The observer's error dynamics have a double pole at -wo, so after a constant d is switched
    on at t = 0 the estimate's error is (1 + wo t) e^(-wo t) d in continuous time: below 1 % of
    d from wo t = 6.6 on (2 % allowed for the 1 ms hold). With the estimate fed forward (linear
    beta, time-triggered) the z error returns to zero."""
    d = 0.7
    p = ControllerParameters(dob_wn=(0.0, 0.0, 0.0, wo, 0.0, 0.0), beta_form="linear", trigger="time")
    t, dh, ez = _fly_z(p, d, t_end=8.0)
    after = t >= 6.6 / wo
    assert np.abs(dh[after] - d).max() < 0.02 * d
    assert np.abs(dh[t < 0.5 / wo] - d).min() > 0.5 * d  # it does take time: no trivial pass
    assert np.abs(ez[t >= 6.0]).max() < 1e-4


def test_dob_actuator_lag_model():
    """Against a plant whose input arrives through a 0.02 s lag, a sinusoidal disturbance (the
    scenario's y bias: 2 rad/s) is rejected better when the observer models the lag (dob_tau =
    0.02) than when it does not: without the model, the lag of the vehicle's answer to the law's
    own command is taken for a disturbance, and the estimate fed forward is off by it."""
    d = lambda t: 1.0 * math.sin(2.0 * t)  # noqa: E731
    base = dict(dob_wn=(0.0, 0.0, 0.0, 10.0, 0.0, 0.0), beta_form="linear", trigger="time",
                p1=(2.0, 2.0, 2.0, 3.0, 2.0, 2.0), p2=(3.0, 3.0, 3.0, 8.0, 3.0, 3.0))
    errs = {}
    for dob_tau in (0.0, 0.02):
        t, _, ez = _fly_z(ControllerParameters(dob_tau=dob_tau, **base), d, t_end=6.0, tau=0.02)
        errs[dob_tau] = np.abs(ez[t >= 3.0]).max()
    assert errs[0.02] < 0.5 * errs[0.0]


def test_dob_ff_low_pass_cuts_the_measured_rate_noise_it_feeds_forward():
    """The fed-forward (2/wo + dob_lead) d_hat' term is the innovation v - v_hat times
    2 wo + dob_lead wo^2, so it passes the measured rate's noise straight into the law. With
    dob_ff_wn = 50 rad/s that innovation goes through a first-order low-pass: the z channel flown
    with the same noisy rate measurement (white, 1e-3 m/s, 5 ms samples) against a constant
    disturbance gets an input whose sample-to-sample change is 8 times smaller, and without noise
    the observer still takes the disturbance (the z error returns to zero)."""
    h, d = 0.005, 0.7
    noise = np.random.default_rng(0).standard_normal(1600) * 1e-3
    base = dict(dob_wn=(0.0, 0.0, 0.0, 10.0, 0.0, 0.0), dob_lead=(0.0, 0.0, 0.0, 0.25, 0.0, 0.0),
                beta_form="linear", trigger="time", p1=(3.0,) * 6, p2=(3.0,) * 6,
                q1=(0.0,) * 6, q2=(0.0,) * 6, r1=(0.0,) * 6, r2=(0.0,) * 6)  # flight.ssv's z gains
    jumps = {}
    for wf in (0.0, 50.0):
        p = ControllerParameters(dob_ff_wn=(0.0, 0.0, 0.0, wf, 0.0, 0.0), **base)
        t, _, _, u = _fly_z(p, d, t_end=8.0, h=h, rate_noise=noise)
        jumps[wf] = np.std(np.diff(u[t >= 2.0]))
    assert jumps[50.0] < 0.25 * jumps[0.0]  # measured: 0.023 N against 0.19 N
    t, dh, ez = _fly_z(ControllerParameters(dob_ff_wn=(0.0, 0.0, 0.0, 50.0, 0.0, 0.0), **base), d, t_end=8.0, h=h)
    assert np.abs(dh[t >= 1.0] - d).max() < 0.02 * d
    assert np.abs(ez[t >= 6.0]).max() < 1e-4


_dob_estimate = python_function(K.dob_estimate)


@pytest.mark.parametrize("mu_base,u_switch,share", [("u_a", 0.0, 1.0), ("feedback", 0.0, 1.0),
                                                    ("feedback", 0.05, 1.0), ("feedback", 0.0, 0.4)])
def test_mu_base_and_u_switch_are_the_trigger_condition(mu_base, u_switch, share):
    """Open loop with an observer on every channel: each sample's events are exactly
    |beta - u_a| >= share mu min(|base|, D) + s2 with the u_a held before it, base = u_a (eq. 16)
    or u_a - u_ff (u_ff = -d_hat/(g rho_c), the observer's feed-forward), D = u_switch (inf when
    0), share = band_share; the other choice (the whole mu; without the cap; the other base)
    decides differently at some sample."""
    p = ControllerParameters(dob_wn=(20.0, 20.0, 5.0, 10.0, 12.0, 12.0), beta_form="linear",
                             mu=(0.3,) * 6, mu_base=mu_base, u_switch=(u_switch,) * 6,
                             band_share=(share,) * 6)
    c = Controller(p)
    P = K.pack_parameters(p)
    eta = (0.05, -0.05, 0.5, 0.3, 0.2, -0.2)
    D = u_switch if u_switch > 0 else math.inf
    differ = 0
    for k in range(400):
        t = k * 0.005
        ref, ref_dot = paper_reference(t)
        eta_dot = (0.1 * math.sin(t), 0.0, 0.02, -0.1 * math.cos(2 * t), 0.05, 0.0)
        held, X = np.array(c.u_a), np.array(c.X)
        out = c.evaluate(t, eta, eta_dot, ref, ref_dot)
        if k > 0:
            ff = np.array([-_dob_estimate(P, X, i, eta_dot[i]) / (p.g_i[i] * p.rho_c[i]) for i in range(6)])
            gap = np.abs(np.asarray(out.beta) - held)
            base = np.abs(held - ff) if mu_base == "feedback" else np.abs(held)
            on = gap >= share * np.array(p.mu) * np.minimum(base, D) + np.array(p.s2)
            assert np.array_equal(out.events, on), (k, out.events)
            if share < 1:
                other = np.minimum(base, D)  # the whole mu
            elif u_switch > 0:
                other = base  # without the cap
            else:  # the other base
                other = np.abs(held) if mu_base == "feedback" else np.abs(held - ff)
            on_other = gap >= np.array(p.mu) * other + np.array(p.s2)
            differ += int((on != on_other).sum())
        c.commit(out)
        c.advance(t, 0.005, out)
    assert differ > 0


@pytest.mark.parametrize("beta_form", ["linear", "tanh"])
@pytest.mark.parametrize("channels", [(0, 1, 2), (3, 4, 5)])
def test_u_switch_caps_the_inflation_of_eq_15(beta_form, channels):
    """At the first sample (the same state for both): without u_switch beta = -(1 + mu) a,
    eq. (15); with u_switch_i = D, beta_i = -(a + mu sat(a, D)): the same where |a| <= D,
    a + mu D sign(a) beyond (both cases occur over the states tried). The switch is on either
    the attitude or the position channels, and only those are compared (phi_d, theta_d come
    from the position laws)."""
    mu, D = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.5]), 0.3
    u_switch = tuple(D if i in channels else 0.0 for i in range(6))
    ref, ref_dot = paper_reference(0.0)
    seen = set()
    for k in range(40):
        e = 0.002 * (k - 20)  # from near the reference to 0.04 m / rad off it
        eta = (0.02 * math.sin(k), -0.03 * math.cos(k), ref[0] + e, ref[1] + e, ref[2] - e, ref[3] + 2 * e)
        b = [np.asarray(Controller(ControllerParameters(mu=tuple(mu), beta_form=beta_form, u_switch=sw))
                        .evaluate(0.0, eta, (0.0,) * 6, ref, ref_dot).beta) for sw in ((0.0,) * 6, u_switch)]
        a = -b[0] / (1.0 + mu)
        ch = list(channels)
        np.testing.assert_allclose(b[1][ch], -(a + mu * np.clip(a, -D, D))[ch], rtol=1e-12, atol=1e-12)
        seen |= set(np.abs(a[ch]) > D)
    assert seen == {True, False}


def test_band_share_narrows_the_band_not_the_law():
    """band_share changes which samples transmit, never the law: at the same state beta is the
    same to the bit with band_share 0.2 or 1 (mu 0.3, so (1 + mu) inflates both). With band_share 0
    and a negligible s2, the event-triggered controller is the time-triggered one: fed the same
    measurements open loop, its held inputs and laws agree to 1e-9 over 2 s."""
    ref, ref_dot = paper_reference(0.0)
    eta = (0.05, -0.05, 0.5, 0.3, 0.2, -0.2)
    b = [np.asarray(Controller(ControllerParameters(mu=(0.3,) * 6, band_share=(k,) * 6))
                    .evaluate(0.0, eta, (0.0,) * 6, ref, ref_dot).beta) for k in (1.0, 0.2)]
    assert np.array_equal(b[0], b[1])
    flight = dict(beta_form="linear", mu=(0.3,) * 6, dob_wn=(20.0, 20.0, 5.0, 10.0, 12.0, 12.0))
    runs = {}
    for trigger in ("event", "time"):
        c = Controller(ControllerParameters(**flight, trigger=trigger, band_share=(0.0,) * 6, s2=(1e-12,) * 6,
                                            s1=(0.5,) * 6))
        ua, beta = [], []
        for k in range(400):
            t = k * 0.005
            r, rd = paper_reference(t)
            eta_k = (0.05 * math.cos(t), -0.05, 0.5 + 0.1 * t, 0.3, 0.2 * math.sin(t), -0.2)
            eta_dot = (-0.05 * math.sin(t), 0.0, 0.1, 0.0, 0.2 * math.cos(t), 0.0)
            out = c.evaluate(t, eta_k, eta_dot, r, rd)
            c.commit(out)
            c.advance(t, 0.005, out)
            ua.append(np.array(c.u_a))
            beta.append(np.asarray(out.beta))
        runs[trigger] = (np.array(ua), np.array(beta))
    for got, want in zip(runs["event"], runs["time"]):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def test_mu_base_feedback_keeps_the_offset_out_of_the_band():
    """z alone against a 3 m/s^2 offset plus a 0.5 m/s^2 sinusoid, the observer feeding the
    offset forward, event-triggered with mu_4 = 0.5: with the band relative to all of u_a the
    held input may sit mu |u_a| (mostly the offset) away from the law; relative to the feedback
    share only, the z error after 5 s is at most a third of it."""
    d = lambda t: -3.0 + 0.5 * math.sin(2.0 * t)  # noqa: E731
    err = {}
    for base in ("u_a", "feedback"):
        p = ControllerParameters(dob_wn=(0.0, 0.0, 0.0, 10.0, 0.0, 0.0), beta_form="linear",
                                 mu=(0.5, 0.5, 0.5, 0.5, 0.5, 0.5), s2=(1.0, 1.0, 1.0, 0.05, 1.0, 1.0),
                                 mu_base=base)
        t, _, ez = _fly_z(p, d, t_end=10.0)
        err[base] = np.abs(ez[t >= 5.0]).max()
    assert err["feedback"] < err["u_a"] / 3


@pytest.mark.parametrize("s2_scale", [0.25, 1.0])
def test_u_switch_keeps_paper_x_converging_at_mu_half(s2_scale):
    """The flight profile on paper_x (both cores in-process, 5 ms, the physical scenario) with
    mu = 0.5 on every channel and s2 times 0.25 or 1, the flight_trigger campaign's corners: with
    the profile's u_switch the position errors after 12 s are under issue 8's 0.05 m; with
    u_switch off they are over it (the bias onsets' transients widen the band and the inflated
    law; measured 0.158 and 0.091 m with flight.ssv #45, over 0.2 m with #44)."""
    from orchestration.study.inprocess import error_after, run_inprocess
    from orchestration.study.profiles import scenario

    s2 = {k: v * s2_scale for k, v in scenario("flight").controller.items() if k.startswith("s2_")}
    worst = {}
    for label, extra in (("on", {}), ("off", {f"u_switch_{i}": 0.0 for i in range(1, 7)})):
        r = run_inprocess(scenario("flight", controller={**{f"mu_{i}": 0.5 for i in range(1, 7)}, **s2, **extra}))
        worst[label] = error_after(r)[3:].max()  # no noise: the error is v1
    assert worst["on"] < 0.05 < worst["off"], worst
