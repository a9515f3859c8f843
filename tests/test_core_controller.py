"""Core tier tests of the controller (controller_fmu.*) and of fmu_common.tables.replace_flat.

No FMI: Controller, its building blocks and the Plant are exercised directly. Channels are
(phi, theta, psi, z, x, y).
"""
from __future__ import annotations

import dataclasses
import math
import re
import warnings

import numpy as np
import pytest

from controller_fmu.core import Controller
from controller_fmu.filters import finite_time_filter
from controller_fmu.fuzzy import basis, basis_square_norm
from controller_fmu.parameters import ControllerParameters
from controller_fmu.reference import paper_reference
from controller_fmu.signals import sig
from controller_fmu.trigger import transmit
from fmu_common.tables import replace_flat
from plant_fmu.dynamics import Plant
from plant_fmu.parameters import PlantParameters

H = 1e-3  # s, communication step of the closed-loop tests


def closed_loop(cp: ControllerParameters, t_end: float, pp: PlantParameters | None = None, record=None, h=None):
    """Sample-and-hold loop Controller <-> Plant(form="channel") on paper_reference.

    record(k, out, u_a_before, transmissions_before, controller) is called after each commit."""
    H_ = H if h is None else h
    ctrl = Controller(cp)
    plant = Plant(pp or PlantParameters(form="channel"))
    v1 = []
    for k in range(int(round(t_end / H_))):
        t = k * H_
        ref, ref_dot = paper_reference(t)
        x = plant.x
        out = ctrl.evaluate(t, x[:6], x[6:], ref, ref_dot)
        u_before, n_before = ctrl.u_a.copy(), ctrl.transmissions.copy()
        ctrl.commit(out)
        if record is not None:
            record(k, out, u_before, n_before, ctrl)
        ctrl.advance(t, H_, out)
        plant.step(t, H_, out.tau_T, out.u_a[:3], out.u_a[3:])
        v1.append(out.v1)
    return ctrl, plant, np.array(v1)


# ----------------------------------------------------------------------------- sig
def test_sig_odd_and_real_for_negative_inputs():
    """sig(x, n) = sign(x)|x|^n: odd, finite (no nan) for negative x, sig(0) = 0, and e.g.
    sig(-32, 3/5) = -8, where (-32.0)**0.6 would be complex/nan."""
    n = 3 / 5
    x = np.linspace(-5.0, 5.0, 101)
    y = sig(x, n)
    assert np.all(np.isfinite(y))
    np.testing.assert_allclose(sig(-x, n), -y, rtol=0, atol=0)
    neg = x[x < 0]
    np.testing.assert_allclose(sig(neg, n), -np.abs(neg) ** n, rtol=1e-15)
    assert sig(0.0, n) == 0.0
    assert sig(-32.0, n) == pytest.approx(-8.0, rel=1e-14)
    assert np.all(np.sign(y) == np.sign(x))


# ----------------------------------------------------------------------------- filter (4)
def _run_filter(signal, dsignal, t_end=6.0, dt=1e-3, R=0.01, L1=8.0, L2=5.0, t_skip=0.5):
    """RK4 of eq. (4) driven by the continuous signal (evaluated at the stage times).

    Starts at eps1 = alpha1(0), eps2 = 0. Returns max errors of eps1 - alpha1 and
    eps2 - alpha1_dot over t >= t_skip, and the final eps1 - alpha1."""
    e1 = np.array(signal(0.0), dtype=float)
    e2 = np.zeros_like(e1)

    def f(t, a, b):
        return finite_time_filter(a, b, np.array(signal(t)), R, L1, L2)

    err1 = np.zeros_like(e1)
    err2 = np.zeros_like(e1)
    n = int(round(t_end / dt))
    for k in range(n):
        t = k * dt
        a1, b1 = f(t, e1, e2)
        a2, b2 = f(t + dt / 2, e1 + dt / 2 * a1, e2 + dt / 2 * b1)
        a3, b3 = f(t + dt / 2, e1 + dt / 2 * a2, e2 + dt / 2 * b2)
        a4, b4 = f(t + dt, e1 + dt * a3, e2 + dt * b3)
        e1 = e1 + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        e2 = e2 + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        tn = (k + 1) * dt
        if tn >= t_skip:
            err1 = np.maximum(err1, np.abs(e1 - np.array(signal(tn))))
            err2 = np.maximum(err2, np.abs(e2 - np.array(dsignal(tn))))
    return err1, err2, e1 - np.array(signal(t_end))


@pytest.fixture(scope="module")
def filter_errors():
    # channel 0: sine, channel 1: ramp 0.5 t, both through one vectorised filter
    return _run_filter(lambda t: (math.sin(t), 0.5 * t), lambda t: (math.cos(t), 0.5))


def test_finite_time_filter_tracks_sine_and_its_derivative(filter_errors):
    """Eq. (4), R = 0.01, L1 = 8, L2 = 5, RK4 with dt = 1 ms, alpha1 = sin t, after t = 0.5 s
    (the filter poles have real part -L2/(2R) = -250 1/s, so the start-up transient is gone).
    Linearised, eq. (4) is 1/(1 + (L2 R/L1) s + (R^2/L1) s^2): at 1 rad/s both eps1 - alpha1 and
    eps2 - alpha1_dot have amplitude ~ L2 R/L1 = 6.25e-3. Measured max errors: 6.2498e-3 (eps1)
    and 6.2495e-3 (eps2), the same at dt = 0.5 ms and 0.2 ms. Tolerance 8e-3 (~1.3x margin);
    a lower bound 5e-3 checks the lag is really the filter's and not a pass-through."""
    err1, err2, _ = filter_errors
    assert 5e-3 < err1[0] < 8e-3
    assert 5e-3 < err2[0] < 8e-3


def test_finite_time_filter_ramp_lag_and_exact_slope(filter_errors):
    """alpha1 = 0.5 t: eps2 converges to the slope 0.5 (measured max error after 0.5 s:
    8e-14, tolerance 1e-9) and eps1 lags by the steady-state value (L2 R/L1)*0.5 = 3.125e-3
    (measured 3.12498e-3: atan(R*eps2) = atan(0.005) ~ 0.005 and L1*atan(e) = L2*atan(R*0.5),
    i.e. e = tan(atan(0.005)*5/8) = 3.12498e-3; tolerance 1e-6 on the lag)."""
    err1, err2, final = filter_errors
    lag = math.tan(math.atan(0.01 * 0.5) * 5.0 / 8.0)
    assert err2[1] < 1e-9
    assert final[1] == pytest.approx(-lag, abs=1e-6)
    assert err1[1] < 3.2e-3


# ----------------------------------------------------------------------------- fuzzy
CENTERS = ControllerParameters().fuzzy_centers
WIDTH = ControllerParameters().fuzzy_width


@pytest.mark.parametrize("n_inputs", [1, 2, 3])
def test_fuzzy_factorised_norm_equals_rule_grid(n_inputs):
    """basis_square_norm (factorised) equals phi.phi of the explicit rule grid basis() for
    random inputs, and lies in [1/N, 1] with N = n_centres^n_inputs rules."""
    rng = np.random.default_rng(1234 + n_inputs)
    N = len(CENTERS) ** n_inputs
    xs = rng.uniform(-4.0, 4.0, size=(50, n_inputs))
    s_vec = basis_square_norm(xs, CENTERS, WIDTH)
    assert s_vec.shape == (50,)
    for x, s in zip(xs, s_vec):
        phi = basis(x, CENTERS, WIDTH)
        assert phi.shape == (N,)
        assert phi.sum() == pytest.approx(1.0, rel=1e-12)
        assert s == pytest.approx(float(phi @ phi), rel=1e-12)
        assert 1.0 / N - 1e-15 <= s <= 1.0 + 1e-15


def test_fuzzy_far_inputs_finite():
    """Far from the centres (1e3 rad/s, where the plain memberships underflow to 0/0) the
    factorised norm stays finite and in [1/N, 1]; there one rule dominates, so it tends to 1."""
    N = len(CENTERS) ** 2
    far = np.array([[1e3, -1e3], [1e3, 0.3], [-5e2, 1e3]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow / invalid-value warnings either
        s = basis_square_norm(far, CENTERS, WIDTH)
    assert np.all(np.isfinite(s))
    assert np.all((s >= 1.0 / N) & (s <= 1.0))
    assert s[0] == pytest.approx(1.0, abs=1e-12)
    # moderately far (8 rad/s) the rule grid is still computable and the two agree
    x = np.array([8.0, -7.5])
    assert basis_square_norm(x, CENTERS, WIDTH) == pytest.approx(
        float(basis(x, CENTERS, WIDTH) @ basis(x, CENTERS, WIDTH)), rel=1e-10)


# ----------------------------------------------------------------------------- trigger
@pytest.mark.parametrize("u_a,beta,fires", [
    (2.0, 4.0, True),            # |beta - u_a| = 2 = mu|u_a| + s2: at the threshold fires
    (2.0, 4.0 - 1e-9, False),    # just below
    (2.0, 4.0 + 1e-9, True),     # just above
    (2.0, 0.0, True),            # below u_a, at the threshold
    (2.0, 1e-9, False),
    (-2.0, -4.0, True),
    (-2.0, -4.0 + 1e-9, False),
    (-2.0, -0.5, False),
    (0.0, 1.0, True),            # u_a = 0: threshold s2 = 1
    (0.0, 1.0 - 1e-12, False),
])
def test_transmit_threshold(u_a, beta, fires):
    """transmit fires exactly when |beta - u_a| >= mu|u_a| + s2 (mu = 0.5, s2 = 1)."""
    assert bool(transmit(np.array([beta]), np.array([u_a]), 0.5, 1.0, False)[0]) is fires


def test_transmit_first_sample_always():
    """On the first sample every channel transmits, even with beta == u_a."""
    beta = np.array([0.0, 1.0, -3.0])
    assert transmit(beta, beta.copy(), 0.5, 1.0, True).tolist() == [True, True, True]
    assert transmit(beta, beta.copy(), 0.5, 1.0, False).tolist() == [False, False, False]


# ----------------------------------------------------------------------------- Controller
def _outputs_equal(a, b) -> bool:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if not np.array_equal(np.asarray(x), np.asarray(y)):
            return False
    return True


def test_evaluate_is_pure():
    """evaluate() is an output function: called twice at the same sample it returns identical
    outputs and leaves X, u_a and the transmission counters unchanged (both on the first,
    initialising call and mid-run)."""
    ctrl = Controller(ControllerParameters())
    plant = Plant(PlantParameters(form="channel"))
    for k in range(60):
        t = k * H
        ref, ref_dot = paper_reference(t)
        x = plant.x
        a = ctrl.evaluate(t, x[:6], x[6:], ref, ref_dot)
        X, u_a, n = ctrl.X.copy(), ctrl.u_a.copy(), ctrl.transmissions.copy()
        b = ctrl.evaluate(t, x[:6], x[6:], ref, ref_dot)
        assert _outputs_equal(a, b)
        assert np.array_equal(ctrl.X, X)
        assert np.array_equal(ctrl.u_a, u_a) and np.array_equal(ctrl.transmissions, n)
        ctrl.commit(a)
        ctrl.advance(t, H, a)
        plant.step(t, H, a.tau_T, a.u_a[:3], a.u_a[3:])


@pytest.fixture(scope="module")
def event_run():
    """2 s event-triggered closed loop (paper defaults, channel plant, h = 1 ms), recorded."""
    rows = []

    def rec(k, out, u_before, n_before, ctrl):
        rows.append((k, out.events.copy(), out.beta.copy(), out.u_a.copy(), u_before, n_before,
                     ctrl.u_a.copy(), ctrl.transmissions.copy()))

    ctrl, plant, v1 = closed_loop(ControllerParameters(), 2.0, record=rec)
    return ctrl, plant, v1, rows


def test_event_trigger_condition_recomputed(event_run):
    """Event mode, 2 s: at every step a channel transmits iff k = 0 or
    |beta - u_a_prev| >= mu|u_a_prev| + s2 (recomputed here from beta and the previous u_a);
    on every channel more than the first transmission and fewer than one per step; the loop
    stays finite."""
    ctrl, plant, v1, rows = event_run
    cp = ControllerParameters()
    mu, s2 = np.array(cp.mu), np.array(cp.s2)
    for k, events, beta, _, u_prev, _, _, _ in rows:
        expected = np.ones(6, bool) if k == 0 else np.abs(beta - u_prev) >= mu * np.abs(u_prev) + s2
        assert np.array_equal(events, expected), (k, events, expected)
    n_steps = len(rows)
    assert n_steps == 2000
    assert np.all(ctrl.transmissions < n_steps)
    assert np.all(ctrl.transmissions > 1)  # every channel transmits again after the forced first sample
    assert np.all(np.isfinite(v1)) and all(math.isfinite(v) for v in plant.x)


def test_commit_counts_events_and_holds_u_a(event_run):
    """commit() adds 1 to the counter of exactly the channels whose event fired, latches
    u_a = beta on them and holds the previous u_a on the others; both cases occur."""
    *_, rows = event_run
    held = fired = 0
    for _, events, beta, out_u, u_prev, n_prev, u_after, n_after in rows:
        assert np.array_equal(n_after - n_prev, events.astype(np.int64))
        assert np.array_equal(u_after, np.where(events, beta, u_prev))
        assert np.array_equal(u_after, out_u)
        held += int((~events).sum())
        fired += int(events.sum())
    assert held > 0 and fired > 6


def test_time_triggered_transmits_every_step():
    """trigger = "time": every channel transmits at every step and u_a = beta."""
    seen = []

    def rec(k, out, u_before, n_before, ctrl):
        assert out.events.all()
        assert np.array_equal(out.u_a, out.beta)
        seen.append(k)

    ctrl, _, v1 = closed_loop(ControllerParameters(trigger="time"), 0.3, record=rec)
    assert len(seen) == 300
    assert ctrl.transmissions.tolist() == [300] * 6
    assert np.all(np.isfinite(v1))


# the baselines are run from a start on the reference (psi, z, x, y = 0, 0, 0, 1 at t = 0)
ON_REFERENCE = PlantParameters(form="channel", eta0=(0.0, 0.0, 0.0, 0.0, 0.0, 1.0))


@pytest.fixture(scope="module")
def scheme_runs():
    return {s: closed_loop(ControllerParameters(scheme=s), 1.0, pp=ON_REFERENCE)[2]
            for s in ("FTCFB", "CFB", "DSC")}


@pytest.mark.parametrize("scheme", ["CFB", "DSC"])
def test_baselines_finite_and_distinct(scheme_runs, scheme):
    """CFB and DSC, 1 s closed loop started on the reference (Sect. 5 gains otherwise): all
    tracking errors stay finite and bounded, and differ from FTCFB (other filter/compensation)."""
    v1 = scheme_runs[scheme]
    assert np.all(np.isfinite(v1))
    assert np.abs(v1).max() < 2.0
    assert np.abs(v1 - scheme_runs["FTCFB"]).max() > 1e-2


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="known (docs/DEPARTURES.md): at h = 1 ms the baselines' linear (CFB) and "
                          "first-order (DSC) filters pass the fast start-up variation of alpha1 straight "
                          "into alpha1c_dot and the attitude loop diverges within 0.1 s; FTCFB's atan "
                          "filter bounds it. At h = 0.5 ms with thrust_floor = 0 all three run (next test)")
@pytest.mark.parametrize("scheme", ["CFB", "DSC"])
def test_baselines_finite_in_paper_scenario(scheme):
    """CFB and DSC in the paper's Sect. 5 scenario (eta0 = [0, 0, pi/4, 1, 1, 0]), 1 s at 1 ms: finite."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        _, _, v1 = closed_loop(ControllerParameters(scheme=scheme), 1.0)
    assert np.all(np.isfinite(v1))


@pytest.mark.parametrize("scheme", ["CFB", "DSC"])
def test_baselines_run_the_paper_scenario_at_half_a_millisecond(scheme):
    """The same 1 s at h = 0.5 ms with the paper's conversion (thrust_floor = 0), the setting of
    the scheme comparison: bounded, and the position errors shrink from their 1 m start."""
    _, _, v1 = closed_loop(ControllerParameters(scheme=scheme, thrust_floor=0.0), 1.0, h=0.0005)
    assert np.all(np.isfinite(v1))
    assert np.abs(v1[-1, 3:]).max() < 0.5


def test_ftcfb_finite_in_paper_scenario(event_run):
    """The proposed scheme survives the same 2 s of the paper scenario with bounded errors."""
    _, _, v1, _ = event_run
    assert np.abs(v1[-1]).max() < 0.5


# ----------------------------------------------------------------------------- validation
def _raises_naming(name: str, value, **kw):
    with pytest.raises(ValueError) as info:
        ControllerParameters(**kw)
    msg = str(info.value)
    assert name in msg, msg
    assert repr(value) in msg, msg


@pytest.mark.parametrize("mu", [0.0, 1.0, 1.5, -0.2])
def test_validation_mu(mu):
    """mu_i must lie in the open interval (0, 1)."""
    _raises_naming("mu_1", mu, mu=(mu,) + (0.5,) * 5)


@pytest.mark.parametrize("rho", [0.0, -0.5, 1.5])
def test_validation_rho_c_names_its_own_range(rho):
    """rho_c_i, the effectiveness the controller assumes, lies in (0, 1], and the message says so
    (0 once named the range of the positive gains, (0, inf))."""
    with pytest.raises(ValueError, match=re.escape(f"rho_c_1 = {rho!r} is outside the valid range (0, 1]")):
        ControllerParameters(rho_c=(rho,) + (0.8,) * 5)


@pytest.mark.parametrize("s1", [4.0, 3.0])
def test_validation_s1_above_s2_over_one_minus_mu(s1):
    """s1 > s2/(1 - mu) is required (mu = 0.5, s2 = 2 -> bound 4, itself excluded)."""
    _raises_naming("s1_2", s1, s1=(5.0, s1, 5.0, 5.0, 5.0, 5.0))
    ControllerParameters(s1=(5.0, 4.0 + 1e-9, 5.0, 5.0, 5.0, 5.0))


def test_validation_n1_even():
    """n1, n2 must be positive odd integers."""
    _raises_naming("n1", 4, n1=4, n2=5)
    _raises_naming("n2", 6, n1=5, n2=6)


@pytest.mark.parametrize("n1,n2", [(1, 3), (5, 5), (7, 5)])
def test_validation_fraction_range(n1, n2):
    """n = n1/n2 must lie in (1/2, 1)."""
    _raises_naming("n1/n2", n1 / n2, n1=n1, n2=n2)


@pytest.mark.parametrize("name,value", [("scheme", "PID"), ("trigger", "sometimes")])
def test_validation_unknown_modes(name, value):
    """An unknown scheme or trigger mode is rejected by name."""
    _raises_naming(name, value, **{name: value})


# ----------------------------------------------------------------------------- replace_flat
def test_replace_flat_changes_one_entry():
    """replace_flat({'rho_1': 0.5}) changes rho[0] only; every other field is unchanged."""
    base = PlantParameters()
    new = replace_flat(base, {"rho_1": 0.5})
    assert new.rho == (0.5,) + base.rho[1:]
    for f in dataclasses.fields(base):
        if f.name != "rho":
            assert getattr(new, f.name) == getattr(base, f.name), f.name
    both = replace_flat(ControllerParameters(), {"mu_4": 0.3, "mu_6": 0.2, "scheme": "CFB"})
    assert both.mu == (0.5, 0.5, 0.5, 0.3, 0.5, 0.2) and both.scheme == "CFB"


@pytest.mark.parametrize("key", ["rho_0", "rho_7"])
def test_replace_flat_rejects_bad_index(key):
    """An index outside 1..6 is a ValueError naming the flat name."""
    with pytest.raises(ValueError, match=re.escape(key)):
        replace_flat(PlantParameters(), {key: 0.5})


@pytest.mark.parametrize("key", ["rhoo_1", "nonexistent", "m_1"])
def test_replace_flat_rejects_unknown_name(key):
    """Unknown names (and an index on a scalar field) are rejected (KeyError naming the key)."""
    with pytest.raises(KeyError, match=re.escape(key)):
        replace_flat(PlantParameters(), {key: 0.5})


def test_replace_flat_validates():
    """The rebuilt dataclass is validated: an out-of-range value is a ValueError."""
    with pytest.raises(ValueError, match="rho_1"):
        replace_flat(PlantParameters(), {"rho_1": 1.5})


def test_initial_state_follows_the_last_sample_before_the_first_commit():
    """A master may read the outputs at t0 before it has set the real inputs (e.g. from start
    values): the filters start from the sample that is actually committed, not the first one read."""
    ref, ref_dot = paper_reference(0.0)
    eta, eta_dot = [0, 0, math.pi / 4, 1, 1, 0], [0.0] * 6
    fresh = Controller(ControllerParameters())
    expected = fresh.evaluate(0.0, eta, eta_dot, ref, ref_dot)
    c = Controller(ControllerParameters())
    c.evaluate(0.0, [0.0] * 6, [0.0] * 6, ref, ref_dot)  # start values: a vehicle at the origin
    got = c.evaluate(0.0, eta, eta_dot, ref, ref_dot)
    np.testing.assert_array_equal(got.u_a, expected.u_a)
    np.testing.assert_array_equal(c.X, fresh.X)
