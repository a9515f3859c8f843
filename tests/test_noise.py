"""Measurement noise in the in-process closed loop (orchestration/study/noise.py, inprocess.py):
off means the noiseless loop, the noise has the statistics asked for, the reported errors are
the true ones, bad settings are refused by name, and the README's two findings on noise hold."""
import math
from dataclasses import replace

import numpy as np
import pytest

from controller_fmu.reference import paper_reference
from orchestration.study.inprocess import run_inprocess
from orchestration.study.noise import N_MEASURED, MeasurementNoise
from orchestration.study.profiles import scenario

L3 = MeasurementNoise.levels(1e-3, 1e-3, 5e-3, 5e-3)  # rad, m, rad/s, m/s (docs/FLIGHT.md)


def _short(profile="flight", t_stop=1.0, **controller):
    return replace(scenario(profile, controller=controller or None), t_stop=t_stop)


def test_noise_off_is_the_noiseless_loop():
    sc = _short()
    a, b = run_inprocess(sc), run_inprocess(sc, MeasurementNoise(seed=7))
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert np.array_equal(a["error"], a["v1"])


def test_seed_fixes_the_run_and_changes_it():
    sc = _short()
    a, b = run_inprocess(sc, replace(L3, seed=1)), run_inprocess(sc, replace(L3, seed=1))
    c = run_inprocess(sc, replace(L3, seed=2))
    assert np.array_equal(a["error"], b["error"]) and np.array_equal(a["n_tx"], b["n_tx"])
    assert not np.array_equal(a["error"], c["error"])


@pytest.mark.parametrize("tc", [0.0, 0.02])
def test_noise_statistics(tc):
    h, n = 0.005, 40000
    sd = tuple(1e-3 * (k + 1) for k in range(N_MEASURED))
    s = MeasurementNoise(sd, tc=tc, seed=3).sampler(h)
    w = np.array([s.next() for _ in range(n)])
    np.testing.assert_allclose(w.std(0), sd, rtol=0.05)
    assert np.all(np.abs(w.mean(0)) < 0.05 * np.array(sd))
    lag1 = [np.corrcoef(w[:-1, i], w[1:, i])[0, 1] for i in range(N_MEASURED)]
    np.testing.assert_allclose(lag1, math.exp(-h / tc) if tc else 0.0, atol=0.03)


def test_reported_errors_are_true_not_measured():
    sc = _short(t_stop=9.0)
    r = run_inprocess(sc, L3)
    late = r["time"] >= sc.controller["t_ramp"]  # after the shaped start, eta_d of psi, z, x, y is the reference
    ref = np.array([paper_reference(t)[0] for t in r["time"][late]])  # psi_d, z_d, x_d, y_d
    true = r["eta"][late, 2:] - ref
    np.testing.assert_allclose(r["error"][late, 2:], true, rtol=0, atol=1e-12)
    # and the controller did see the noise: its own error differs from the true one by the sd
    assert 0.9e-3 < np.std(r["v1"][late, 3:] - true[:, 1:]) < 1.1e-3


@pytest.mark.parametrize("kwargs, words", [
    ({"sd": (0.0,) * 11}, ["11 entries", "12"]),
    ({"sd": (0.0, 0.0, -1e-3) + (0.0,) * 9}, ["psi", "-0.001", "rad", "[0, inf)"]),
    ({"sd": (0.0,) * 10 + (math.nan, 0.0)}, ["x_dot", "nan", "m/s", "[0, inf)"]),
    ({"tc": -0.1}, ["tc", "-0.1", "s", "[0, inf)"]),
    ({"tc": math.inf}, ["tc", "inf"]),
    ({"seed": -1}, ["seed", "-1"]),
    ({"seed": 1.5}, ["seed", "1.5"]),
])
def test_bad_noise_settings_are_named(kwargs, words):
    with pytest.raises(ValueError) as e:
        MeasurementNoise(**kwargs)
    for w in words:
        assert w in str(e.value)


TABLE2 = np.array([712, 1636, 367, 271, 246, 260])
L1 = MeasurementNoise.levels(1e-4, 1e-4, 5e-4, 5e-4)


def test_x500_dob_ff_wn_keeps_the_trigger_under_table_2_at_l1():
    """README and docs/FLIGHT.md ("Measurement noise"): with L1 white noise, x500.ssv (dob_ff_wn
    50 rad/s on z, x, y) transmits under Table 2 on every channel; without the low-pass the x
    trigger fires more than twice Table 2's count (medians over 10 seeds: 187 with it, 851 without)."""
    with_ff = run_inprocess(scenario("x500"), L1)["n_tx"]
    assert np.all(with_ff <= TABLE2), with_ff
    off = run_inprocess(scenario("x500", controller={f"dob_ff_wn_{i}": 0.0 for i in range(1, 7)}), L1)["n_tx"]
    assert off[4] > 2 * TABLE2[4], off


def test_findings_on_noise_at_l3():
    """README ("Known limits") and docs/FLIGHT.md: with L3 white noise the x500's trigger floods
    (x: measured about 1250 transmissions, Table 2: 246) while its errors hold, and the flight
    profile on paper_x saturates its mixer most of the time (measured about 87 %)."""
    r = run_inprocess(scenario("x500"), L3)
    after = r["time"] >= 12.0
    assert r["n_tx"][4] > 2 * TABLE2[4]
    assert np.abs(r["error"][after, 3:]).max() < 0.05
    r = run_inprocess(scenario("flight"), L3)
    assert r["saturated"][r["time"] >= 2.0].mean() > 0.5
