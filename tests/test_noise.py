"""Measurement noise (plant_fmu/sensors.py, the plant's sd_eta / sd_eta_dot / noise_tc /
noise_seed): off means the noiseless loop, the noise has the statistics asked for, the reported
errors are the true ones, bad settings are refused by name, the controller's noise-aware
trigger (noise_k) finds the noise and leaves a noiseless flight alone, and the README's findings
on noise hold (in-process, orchestration/study/inprocess.py; the FMU tier is in tests/test_fmus.py)."""
import math
from dataclasses import replace

import numpy as np
import pytest

from controller_fmu import kernels as K
from controller_fmu.parameters import ControllerParameters
from controller_fmu.reference import paper_reference
from fmu_common.accel import python_function
from fmu_common.tables import replace_flat
from orchestration.study.inprocess import error_after, run_inprocess
from orchestration.study.profiles import scenario
from plant_fmu.dynamics import Plant
from plant_fmu.parameters import PlantParameters
from plant_fmu.sensors import N_MEASURED, noise_parameters

L1 = noise_parameters(1e-4, 1e-4, 5e-4, 5e-4)  # rad, m, rad/s, m/s (docs/FLIGHT.md)
L3 = noise_parameters(1e-3, 1e-3, 5e-3, 5e-3)
TABLE2 = np.array([712, 1636, 367, 271, 246, 260])
FF_OFF = {f"dob_ff_wn_{i}": 0.0 for i in range(1, 7)}
NK_OFF = {f"noise_k_{i}": 0.0 for i in range(1, 7)}  # x500.ssv's noise-aware trigger off
_noise_estimate = python_function(K.noise_estimate)


def _short(profile="flight", t_stop=1.0, plant=None, **controller):
    return replace(scenario(profile, plant=plant, controller=controller or None), t_stop=t_stop)


def test_noise_off_is_the_noiseless_loop():
    a = run_inprocess(_short())
    b = run_inprocess(_short(plant={**noise_parameters(0, 0, 0, 0), "noise_seed": 7, "noise_tc": 0.1}))
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert np.array_equal(a["error"], a["v1"])
    p = Plant(PlantParameters())
    assert p.sensor is None and p.measured == p.x


def test_seed_fixes_the_run_and_changes_it():
    a, b = (run_inprocess(_short(plant={**L3, "noise_seed": 1})) for _ in range(2))
    c = run_inprocess(_short(plant={**L3, "noise_seed": 2}))
    assert np.array_equal(a["error"], b["error"]) and np.array_equal(a["n_tx"], b["n_tx"])
    assert not np.array_equal(a["error"], c["error"])


@pytest.mark.parametrize("tc", [0.0, 0.02])
def test_noise_statistics(tc):
    """measured - x over 40,000 steps of 5 ms: the sd asked for, zero mean, and the lag-1
    correlation exp(-h/tc) (0 for white noise)."""
    h, n = 0.005, 40000
    sd = tuple(1e-3 * (k + 1) for k in range(N_MEASURED))
    start = {**{f"sd_eta_{i}": sd[i - 1] for i in range(1, 7)}, **{f"sd_eta_dot_{i}": sd[i + 5] for i in range(1, 7)},
             "noise_tc": tc, "noise_seed": 3, "d_scale": 0.0}
    p = Plant(replace_flat(PlantParameters(), start))
    w = []
    for k in range(n):
        w.append(np.array(p.measured) - np.array(p.x))
        p.step(k * h, h, p.p.m * p.p.g, (0.0, 0.0, 0.0))
    w = np.array(w)
    np.testing.assert_allclose(w.std(0), sd, rtol=0.05)
    assert np.all(np.abs(w.mean(0)) < 0.05 * np.array(sd))
    lag1 = [np.corrcoef(w[:-1, i], w[1:, i])[0, 1] for i in range(N_MEASURED)]
    np.testing.assert_allclose(lag1, math.exp(-h / tc) if tc else 0.0, atol=0.03)


def test_reported_errors_are_true_not_measured():
    sc = _short(t_stop=9.0, plant=L3)
    r = run_inprocess(sc)
    late = r["time"] >= sc.controller["t_ramp"]  # after the shaped start, eta_d of psi, z, x, y is the reference
    ref = np.array([paper_reference(t)[0] for t in r["time"][late]])  # psi_d, z_d, x_d, y_d
    true = r["eta"][late, 2:] - ref
    np.testing.assert_allclose(r["error"][late, 2:], true, rtol=0, atol=1e-12)
    # and the controller did see the noise: its own error differs from the true one by the sd
    assert 0.9e-3 < np.std(r["v1"][late, 3:] - true[:, 1:]) < 1.1e-3


@pytest.mark.parametrize("start, words", [
    ({"sd_eta_3": -1e-3}, ["sd_eta_3", "-0.001", "[0, inf)"]),
    ({"sd_eta_dot_5": math.nan}, ["sd_eta_dot_5", "nan", "finite"]),
    ({"noise_tc": -0.1}, ["noise_tc", "-0.1", "[0, inf)"]),
    ({"noise_tc": math.inf}, ["noise_tc", "inf"]),
    ({"noise_seed": -1}, ["noise_seed", "-1", "[0, 2^31)"]),
    ({"noise_seed": 1.5}, ["noise_seed", "1.5"]),
])
def test_bad_noise_settings_are_named(start, words):
    with pytest.raises(ValueError) as e:
        replace_flat(PlantParameters(), start)
    for w in words:
        assert w in str(e.value)


def test_x500_dob_ff_wn_keeps_the_trigger_under_table_2_at_l1():
    """README and docs/FLIGHT.md ("Measurement noise"): with L1 white noise, x500.ssv (dob_ff_wn
    50 rad/s on z, x, y) transmits under Table 2 on every channel (measured, seed 0: 398, 539,
    166, 95, 99, 91; every one of the 10 seeds in docs/evidence/noise/ as well); without the
    low-pass the x trigger fires more than twice Table 2's count. Both with the noise-aware
    trigger off."""
    with_ff = run_inprocess(scenario("x500", plant=L1, controller=NK_OFF))["n_tx"]
    assert np.all(with_ff <= TABLE2), with_ff
    off = run_inprocess(scenario("x500", plant=L1, controller={**FF_OFF, **NK_OFF}))["n_tx"]
    assert off[4] > 2 * TABLE2[4], off


def test_findings_on_noise_at_l3():
    """README ("Known limits") and docs/FLIGHT.md: with L3 white noise (seed 0), x500.ssv
    (noise_k 4 on the attitude, 8 on z, x, y) keeps every channel under Table 2 and the errors
    within the targets (and over 10 seeds every run); with its noise-aware
    trigger off the x trigger floods (median 1724 transmissions, Table 2: 246) while the errors
    hold; the flight profile on paper_x saturates its mixer most of the time (median 87 %)."""
    for controller, floods in ((None, False), (NK_OFF, True)):
        r = run_inprocess(scenario("x500", plant=L3, controller=controller))
        assert error_after(r).max() < 0.05
        if floods:
            assert r["n_tx"][4] > 2 * TABLE2[4], r["n_tx"]
        else:
            assert np.all(r["n_tx"] <= TABLE2), r["n_tx"]
    r = run_inprocess(scenario("flight", plant=L3))
    assert r["saturated"][r["time"] >= 2.0].mean() > 0.5


def _track(beta, h=0.005, k=4.0, tau=0.1, s2=0.1):
    """The noise-aware trigger's estimate (kernels.noise_estimate) fed the sequence beta (n, 6):
    its sd estimate q / D2_MEDIAN after every sample."""
    P = K.pack_parameters(ControllerParameters(noise_k=(k,) * 6, noise_tau=tau, s2=(s2,) * 6,
                                               s1=(3 * s2,) * 6))
    A, ob = [0.0] * K.N_AUX, [0.0] * K.N_OUT
    for i in range(6):
        A[K.A_Q + i] = 0.01 * s2 * K.D2_MEDIAN / k  # where kernels.initialize starts it
    out = np.empty_like(beta)
    for j, row in enumerate(beta):
        ob[K.O_BETA:K.O_BETA + 6] = row.tolist()
        _noise_estimate(P, A, ob, j * h)
        out[j] = np.array(A[K.A_Q:K.A_Q + 6]) / K.D2_MEDIAN
    return out


def test_noise_estimate_finds_the_sd_of_white_noise_on_a_moving_signal():
    """On a 1 Hz swing of amplitude 1 plus white noise of sd
    0.01..0.3, the estimate settles within 15 % of the sd in 2 s; 2 % of samples 50 times off
    (a transient, the jump of an event; each spoils three second differences) move it by less
    than 15 %; without noise it stays under the swing's curvature, a tenth of the smallest sd."""
    rng = np.random.default_rng(0)
    t = 0.005 * np.arange(4000)
    sd = np.array([0.01, 0.03, 0.1, 0.3, 0.05, 0.2])
    smooth = np.sin(2 * np.pi * t)[:, None] * np.ones(6)
    noise = rng.standard_normal((len(t), 6)) * sd
    est = _track(smooth + noise)
    late = t >= 2.0
    np.testing.assert_allclose(np.median(est[late], 0), sd, rtol=0.15)
    spikes = (rng.random((len(t), 6)) < 0.02) * 50 * sd * rng.choice((-1, 1), (len(t), 6))
    np.testing.assert_allclose(np.median(_track(smooth + noise + spikes)[late], 0), np.median(est[late], 0), rtol=0.15)
    # without noise it sees only the curvature, h^2 |beta''| <= 0.005^2 (2 pi)^2 = 1e-3
    assert _track(smooth)[late].max() < 0.005 ** 2 * (2 * np.pi) ** 2 < 0.1 * sd.min()


def test_noise_aware_trigger_leaves_the_noiseless_x500_flight_unchanged():
    """docs/evidence/flight/DESIGN_x500.md #10: without noise the x500's band never lifts above s2
    in its nominal flight at 5 ms, so x500.ssv with noise_k flies exactly as with it off."""
    a = run_inprocess(scenario("x500"))
    b = run_inprocess(scenario("x500", controller=NK_OFF))
    assert np.array_equal(a["n_tx"], b["n_tx"]) and np.array_equal(a["error"], b["error"])


@pytest.mark.parametrize("start, words", [
    ({"noise_k_2": -1.0}, ["noise_k_2", "-1.0", "[0, inf)"]),
    ({"noise_k_6": math.inf}, ["noise_k_6", "inf"]),
    ({"noise_tau": 0.0}, ["noise_tau", "0.0", "(0, inf)"]),
])
def test_bad_noise_aware_trigger_settings_are_named(start, words):
    with pytest.raises(ValueError) as e:
        replace_flat(ControllerParameters(), start)
    for w in words:
        assert w in str(e.value)
