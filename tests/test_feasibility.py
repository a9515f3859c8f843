"""orchestration.study.feasibility: the necessary condition on the rotor thrusts of exact tracking.

The expected values are worked out here from the X layout's geometry (zero roll and pitch moment
force diagonal pairs 1-3 and 2-4 to equal thrust, and each pair spins the same way), not read
from the module's output."""
from __future__ import annotations

import math

import numpy as np
import pytest

from orchestration.cli import main
from orchestration.study import feasibility as F
from orchestration.study import profiles

OMEGA = math.pi / 9.0
T_GRID = np.arange(0.0, 20.0 + 1e-9, 0.05)


def _vehicle(**over) -> dict:
    """paper_x with no per-channel fault, bias or disturbance, healthy rotors, then `over`."""
    base = profiles.scenario("flight").plant_parameters()
    clean = {**base, **{f"b_amp_{i}": 0.0 for i in range(1, 7)}, **{f"d_amp_{i}": 0.0 for i in range(1, 7)},
             **{f"rho_r_{j}": 1.0 for j in range(1, 5)}}
    return {**clean, **over}


def _check(plant, t=T_GRID):
    return F.check(F.plant_parameters(plant), t)


def _hover_thrust(p) -> float:
    # the circle's centripetal acceleration has the constant size OMEGA^2 (radius 1 m)
    return math.hypot(p.m * p.g, p.m * OMEGA ** 2)


def test_hover_without_faults_is_feasible():
    r = _check(_vehicle())
    assert r.feasible
    p = F.plant_parameters(_vehicle())
    # every rotor near T/4 of f_max = 8.55: about 3.65 N of slack, and the demand is the trim
    assert r.slack.min() == pytest.approx(p.f_max - _hover_thrust(p) / 4, abs=0.02)
    assert np.allclose(r.demand[:, 0], _hover_thrust(p), rtol=1e-6)
    # no yaw demand but the coupling term (Ix - Iy)/Iz phi' theta' of the circle's slow tilt
    assert np.abs(r.demand[:, 3]).max() < 1e-5


def test_one_rotor_at_half_is_infeasible_in_yaw():
    plant = _vehicle(rho_r_1=0.5)
    p = F.plant_parameters(plant)
    r = _check(plant)
    assert not r.feasible
    first = r.first()
    assert first["channel"] == "yaw" and first["t"] == 0.0
    # rotors 1 and 3 can give at most 0.5 f_max each; 2 and 4 take the rest of T/2 each pair:
    # the yaw moment left is 2 k_m (f_13 - f_24) = 2 k_m (f_max - T/2), 0.040 N m short of zero
    expected = 2 * p.k_m * (_hover_thrust(p) / 2 - 2 * 0.5 * p.f_max)
    assert first["shortfall"] == pytest.approx(expected, abs=5e-4)
    assert expected == pytest.approx(0.040, abs=1e-3)


def test_constant_yaw_shortfall_forces_the_parabola_error():
    plant = _vehicle(rho_r_1=0.5)
    p = F.plant_parameters(plant)
    r = _check(plant)
    sigma = abs(r.shortfall).mean() / p.Iz
    assert np.ptp(np.abs(r.shortfall)) < 0.01 * abs(r.shortfall).mean()  # constant, so the bound is closed-form
    # e'' <= -sigma over D = 20 s: no controller keeps |e| under sigma D^2 / 16
    assert r.least_error()["yaw"] == pytest.approx(sigma * 20.0 ** 2 / 16, rel=0.01)
    assert r.least_error()["thrust"] == 0.0


@pytest.mark.parametrize("factor, feasible", [(1.01, True), (0.99, False)])
def test_one_rotor_just_fits_or_not(factor, feasible):
    p = F.plant_parameters(_vehicle())
    rho_star = _hover_thrust(p) / 4 / p.f_max  # rotor 1 must give its pair's T/4
    r = _check(_vehicle(rho_r_1=factor * rho_star))
    assert r.feasible is feasible
    if not feasible:
        assert set(r.channel[r.slack < 0]) == {"yaw"}


@pytest.mark.parametrize("factor, feasible", [(1.01, True), (0.99, False)])
def test_every_rotor_just_fits_or_not_under_a_steady_downward_bias(factor, feasible):
    # a constant z bias of -3 N from t = 0 (sin with frequency 0, phase pi/2): T must carry it
    B = 3.0
    over = {"b_amp_4": -B, "b_freq_4": 0.0, "b_phase_4": math.pi / 2, "b_onset_4": 0.0}
    p = F.plant_parameters(_vehicle(**over))
    T = math.hypot(p.m * p.g + B, p.m * OMEGA ** 2)
    rho_star = T / 4 / p.f_max
    r = _check(_vehicle(**over, **{f"rho_r_{j}": factor * rho_star for j in range(1, 5)}))
    assert r.feasible is feasible
    if not feasible:
        assert set(r.channel[r.slack < 0]) == {"thrust"}
        # the collective is short by about 4 (rho* - rho) f_max = 1 % of T
        assert abs(r.shortfall[r.slack < 0]).max() == pytest.approx(0.01 * T, rel=0.1)


def test_t_from_counts_only_the_window():
    # a yaw bias with a step at 10 s that no rotor split can hold; before it the vehicle fits
    over = {"b_amp_3": 0.5, "b_freq_3": 0.0, "b_phase_3": math.pi / 2, "b_onset_3": 10.0}
    r = _check(_vehicle(**over))
    assert not r.feasible and r.first()["t"] == pytest.approx(10.0)
    r.t_from = 0.0
    assert F.check(F.plant_parameters(_vehicle(**over)), T_GRID[T_GRID < 10.0]).feasible


def test_bad_input_is_refused_with_the_parameter_named():
    with pytest.raises(ValueError, match="actuation = 'channel'"):
        F.check(F.plant_parameters({}), T_GRID)
    with pytest.raises(ValueError, match="t_stuck"):
        _check(_vehicle(t_stuck_2=5.0))
    with pytest.raises(ValueError, match=r"h = 0 s is outside the valid range \(0, inf\)"):
        F.check_start_values(_vehicle(), t_stop=20.0, h=0)
    with pytest.raises(KeyError, match="no_such"):
        F.plant_parameters({"no_such": 1.0})


def test_cli_prints_a_verdict_per_case(capsys):
    assert main(["feasibility", "campaigns/flight_rotor_loss.toml"]) == 0
    out = capsys.readouterr().out
    assert "rho_r_1 = 0.8: exact tracking fits" in out
    assert "rho_r_1 = 0.5: exact tracking does not fit: yaw from t = 0.000 s" in out
    assert main(["feasibility", "campaigns/rho_severity.toml"]) == 2  # the paper's channel plant


def test_cli_writes_each_case_as_it_is_done_and_keeps_them_on_ctrl_c(capsys, monkeypatch):
    # with --least-error and --causal a case takes minutes: each is printed and logged when done,
    # so a Ctrl-C in the third case leaves the first two on stdout
    real, calls = F.check_start_values, []

    def interrupted_third(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(F, "check_start_values", interrupted_third)
    assert main(["feasibility", "campaigns/flight_rotor_loss.toml"]) == 130
    out, err = capsys.readouterr()
    assert "rho_r_1 = 1.0: exact tracking fits" in out and "rho_r_1 = 0.9: exact tracking fits" in out
    assert "rho_r_1 = 0.8" not in out
    assert "feasibility: case 1/8 (rho_r_1 = 1.0) in " in err and "case 2/8 (rho_r_1 = 0.9)" in err
    assert "interrupted" in err


def test_a_roll_bias_beyond_the_rotors_is_infeasible_in_roll_with_its_forced_error():
    p = F.plant_parameters(_vehicle())
    T = _hover_thrust(p)
    # the most roll moment at collective T: rotors 1, 2 (y = +a/sqrt 2) at f_max, 3, 4 share the rest
    tau_max = (2 * p.f_max - (T - 2 * p.f_max)) / math.sqrt(2)
    over = {"b_amp_1": -(tau_max + 1.0), "b_freq_1": 0.0, "b_phase_1": math.pi / 2, "b_onset_1": 0.0}
    r = _check(_vehicle(**over))
    assert not r.feasible and set(r.channel[r.slack < 0]) == {"roll/pitch"}
    assert r.axis_short[:, 0] == pytest.approx(1.0, abs=0.01)  # 1 N in tau_phi units, all along
    # constant shortfall over 20 s: phi'' <= -(a/Ix) 1 N, so max |e| >= (a/Ix) 20^2/16
    assert r.least_error()["roll/pitch"] == pytest.approx(p.a / p.Ix * 20.0 ** 2 / 16, rel=0.02)


def test_the_physical_scenario_verdicts_docs_flight_md_quotes():
    """docs/FLIGHT.md, "Robustness": which issue-8 cases of the physical scenario are infeasible."""
    base = profiles.scenario("flight").plant_parameters()

    def bounds(**rho):
        r = F.check_start_values({**base, **rho}, t_stop=20.0, h=0.005)
        return r.feasible, r.least_error()

    healthy = {f"rho_r_{j}": 1.0 for j in (2, 3, 4)}
    assert bounds(rho_r_1=0.8, **healthy)[0]
    assert bounds(**{f"rho_r_{j}": 0.8 for j in range(1, 5)})[0]  # the scenario itself
    ok, le = bounds(rho_r_1=0.5, **healthy)
    assert not ok and le["yaw"] > 0.05
    ok, le = bounds(rho_r_1=0.6, **healthy)
    assert not ok and max(le.values()) < 0.05  # infeasible at instants, not shown to break 0.05
    ok, le = bounds(**{f"rho_r_{j}": 0.7 for j in range(1, 5)})
    assert not ok and max(le.values()) < 0.05
    ok, le = bounds(**{f"rho_r_{j}": 0.65 for j in range(1, 5)})
    assert not ok and le["roll/pitch"] > 0.05
    ok, le = bounds(**{f"rho_r_{j}": 0.6 for j in range(1, 5)})
    assert not ok and le["thrust"] > 0.05
