"""The first-order hold of the transmitted input (controller parameter hold_slope_i,
controller_fmu/kernels.py _commit_hold): between events the input is the last transmitted value
extrapolated with hold_slope times the secant of the last two, the trigger still bounds
beta - u by its band, 0 is the paper's zero-order hold, the slope shrinks where the noise sets
the band, bad values are refused by name, and the x500 finding behind x500.ssv's value holds
(in-process; the FMU tier is tests/test_fmus.py and tests/test_fmu_state.py)."""
from dataclasses import replace

import numpy as np
import pytest

from controller_fmu import kernels as K
from controller_fmu.parameters import ControllerParameters
from fmu_common.accel import python_function
from fmu_common.tables import replace_flat
from orchestration.study.inprocess import error_after, run_inprocess
from orchestration.study.profiles import scenario

ZOH = {f"hold_slope_{i}": 0.0 for i in range(1, 7)}
_commit_hold = python_function(K.commit_hold)


def _record(controller=None, t_stop=3.0):
    """x500 loop at 5 ms through the cores, per sample: t, beta, u_a, events, the observer's
    feed-forward (x500.ssv's mu_base = feedback counts u_a less it) and the band's absolute
    share s2_eff that the sample's trigger used."""
    sc = replace(scenario("x500", controller=controller), t_stop=t_stop)
    rec = {k: [] for k in ("t", "beta", "u_a", "ev", "ff", "s2")}
    ctrls = []

    def sample(t, ctrl, out):
        ff = np.asarray(out._ob[K.O_FF:K.O_FF + 6])  # the kernels' output buffer
        for key, v in (("t", t), ("beta", out.beta), ("u_a", out.u_a), ("ev", out.events), ("ff", ff),
                       ("s2", ctrl.trigger_s2)):
            rec[key].append(np.array(v, dtype=float))
        ctrls[:] = [ctrl]

    run_inprocess(sc, on_sample=sample)
    return {k: np.array(v) for k, v in rec.items()}, ctrls[0].p


def test_between_events_the_input_follows_the_secant_of_the_last_two_transmissions():
    r, p = _record()
    assert all(h == 1.0 for h in p.hold_slope)  # x500.ssv ships the first-order hold
    t, ev, u = r["t"], r["ev"].astype(bool), r["u_a"]
    checked = 0
    for i in range(6):
        sent = np.flatnonzero(ev[:, i])
        assert len(sent) >= 3, i
        for a, b, c in zip(sent[:-2], sent[1:-1], sent[2:]):
            m = (u[b, i] - u[a, i]) / (t[b] - t[a])
            between = np.arange(b + 1, c)
            np.testing.assert_allclose(u[between, i], u[b, i] + m * (t[between] - t[b]), rtol=1e-12, atol=1e-12)
            checked += len(between)
    assert checked > 1000
    # it is a first-order hold, not a held value: somewhere the input moves between events
    steps = np.abs(np.diff(u, axis=0))[~ev[1:]]
    assert steps.max() > 0.0


def test_zero_order_hold_keeps_the_input_and_time_triggering_ignores_the_hold():
    r, _ = _record(controller=ZOH, t_stop=1.0)
    ev, u = r["ev"].astype(bool), r["u_a"]
    assert np.all(np.diff(u, axis=0)[~ev[1:]] == 0.0)
    short = {"t_stop": 2.0}
    a = run_inprocess(replace(scenario("x500", controller={"trigger": "time"}), **short))
    b = run_inprocess(replace(scenario("x500", controller={"trigger": "time", **ZOH}), **short))
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_the_trigger_still_bounds_beta_less_the_extrapolated_input():
    """At every sample that did not transmit, |beta - u| < mu_band min(|u - ff|, u_switch) +
    s2_eff with u the first-order hold's value (the bound that eq. (15)'s inflation relies on),
    and the extrapolation does run into it: events end the hold."""
    r, p = _record()
    mu_band = np.array(p.mu) * np.array(p.band_share)
    u_sw = np.array([x if x > 0 else np.inf for x in p.u_switch])
    assert p.mu_base == "feedback"
    ev = r["ev"].astype(bool)
    gap = np.abs(r["beta"] - r["u_a"])
    band = mu_band * np.minimum(np.abs(r["u_a"] - r["ff"]), u_sw) + r["s2"]
    quiet = ~ev
    quiet[0] = False  # the first sample always transmits
    assert np.all(gap[quiet] < band[quiet])
    # an event fires where beta left the band around the extrapolation of the previous value
    assert ev[1:].sum() > 100


def _hold_kernel(du, dt, s2_eff, s2=0.1, k=4.0, slope=1.0):
    """_commit_hold on one channel that transmitted beta = u0 + du, dt after u0 was sent, with
    the noise estimate set so that the absolute threshold is s2_eff."""
    P = K.pack_parameters(ControllerParameters(noise_k=(k,) * 6, s2=(s2,) * 6, s1=(3 * s2,) * 6,
                                               hold_slope=(slope,) * 6))
    A, ob = [0.0] * K.N_AUX, [0.0] * K.N_OUT
    A[K.A_Q] = s2_eff * K.D2_MEDIAN / k
    A[K.A_HU], A[K.A_HT] = 1.0, 2.0
    ob[K.O_BETA] = 1.0 + du
    _commit_hold(P, A, ob, [True] + [False] * 5, 2.0 + dt)
    assert A[K.A_HU] == 1.0 + du and A[K.A_HT] == 2.0 + dt
    return A[K.A_HM]


def test_slope_is_hold_slope_times_the_secant_and_shrinks_where_noise_sets_the_band():
    assert _hold_kernel(0.3, 0.1, s2_eff=0.05) == pytest.approx(3.0)  # band at s2: the secant
    assert _hold_kernel(0.3, 0.1, s2_eff=0.05, slope=0.5) == pytest.approx(1.5)
    # the noise lifts the band to 0.12: a secant of 0.3 keeps 1 - (0.24 / 0.3)^2 of its slope
    assert _hold_kernel(0.3, 0.1, s2_eff=0.12) == pytest.approx((1 - (0.24 / 0.3) ** 2) * 3.0)
    assert _hold_kernel(-0.2, 0.1, s2_eff=0.12) == 0.0  # within twice the band: noise, no slope
    # the first transmission has no secant
    P = K.pack_parameters(ControllerParameters(hold_slope=(1.0,) * 6))
    A, ob = [0.0] * K.N_AUX, [0.0] * K.N_OUT
    A[K.A_HT] = -np.inf
    ob[K.O_BETA] = 5.0
    _commit_hold(P, A, ob, [True] * 6, 0.0)
    assert A[K.A_HM] == 0.0 and A[K.A_HU] == 5.0


def test_first_order_hold_on_the_x500_sends_less_and_errs_less():
    """docs/evidence/flight/DESIGN_x500.md #11: on the nominal x500 flight at 5 ms the hold cuts
    the transmissions by more than a fifth and no channel's error after 12 s grows (the 1e-9
    spreads in docs/FLIGHT.md give the medians)."""
    a = run_inprocess(scenario("x500"))
    b = run_inprocess(scenario("x500", controller=ZOH))
    ea, eb = error_after(a), error_after(b)
    assert np.all(ea <= eb), (ea, eb)
    assert a["n_tx"].sum() < 0.8 * b["n_tx"].sum(), (a["n_tx"], b["n_tx"])


@pytest.mark.parametrize("start, words", [
    ({"hold_slope_3": 1.5}, ["hold_slope_3", "1.5", "[0, 1]"]),
    ({"hold_slope_6": -0.1}, ["hold_slope_6", "-0.1", "[0, 1]"]),
    ({"hold_slope_1": float("nan")}, ["hold_slope_1", "nan"]),
])
def test_bad_hold_slope_is_named(start, words):
    with pytest.raises(ValueError) as e:
        replace_flat(ControllerParameters(), start)
    for w in words:
        assert w in str(e.value)
