"""orchestration.study.least_error: the least error with foresight, a linear program.

The LP itself is checked on a double integrator whose optimum is worked out by hand; the
linearised vehicle on the healthy case (b = 0) and on the rotor-loss cases whose verdicts
docs/FLIGHT.md quotes."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orchestration.cli import main
from orchestration.study import feasibility as F
from orchestration.study import least_error as L
from orchestration.study import profiles


def _double_integrator(h: float, t: np.ndarray):
    """e'' = u, forward Euler: x = (e, e')."""
    steps = len(t) - 1
    Ad = np.tile(np.array([[1.0, h], [0.0, 1.0]]), (steps, 1, 1))
    Bd = np.tile(np.array([[0.0], [h]]), (steps, 1, 1))
    return Ad, Bd


def test_lp_finds_the_hand_optimum_of_a_forced_run():
    # e'' <= -sigma on a run of length D, free elsewhere (|u| <= 10), free initial state: the best
    # plan enters the run at e = -sigma D^2/16 with e' = sigma D/2, so e peaks at +sigma D^2/16
    # in the middle and returns to -sigma D^2/16 at the end: b = sigma D^2/16
    h, sigma, D = 0.01, 0.1, 2.0
    t = np.arange(0.0, 6.0 + 1e-9, h)
    Ad, Bd = _double_integrator(h, t)
    run = (t[:-1] >= 2.0) & (t[:-1] < 2.0 + D)
    lo = np.full((len(t) - 1, 1), -10.0)
    hi = np.where(run, -sigma, 10.0)[:, None]
    status, b, x, _, _ = L.min_max_lp(Ad, Bd, lo, hi, np.ones(len(t), bool), (0,), np.inf)
    assert status == "ok"
    assert b == pytest.approx(sigma * D ** 2 / 16, rel=0.02)
    assert np.abs(x[:, 0]).max() <= b * (1 + 1e-6)
    # watched only after the run: the plan recovers in between, nothing is forced
    status, b, _, _, _ = L.min_max_lp(Ad, Bd, lo, hi, t >= 5.0, (0,), np.inf)
    assert status == "ok" and b == pytest.approx(0.0, abs=1e-9)
    # a limit below what the run forces at every instant: no plan
    status, b, _, _, _ = L.min_max_lp(Ad, Bd, lo, hi, np.ones(len(t), bool), (0,), 0.5 * sigma * D ** 2 / 16)
    assert status == "infeasible" and b is None


def _flight(**over) -> dict:
    return {**profiles.scenario("flight").plant_parameters(), **over}


def _x500(**over) -> dict:
    return {**profiles.scenario("x500").plant_parameters(), **over}


def test_healthy_vehicle_tracks_with_zero_error():
    clean = _flight(**{f"b_amp_{i}": 0.0 for i in range(1, 7)}, **{f"d_amp_{i}": 0.0 for i in range(1, 7)},
                    **{f"rho_r_{j}": 1.0 for j in range(1, 5)})
    r = L.least_error(F.plant_parameters(clean), t_stop=8.0, t_settle=4.0)
    assert r.status == "ok" and r.b == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("vehicle, rotors, below", [(_flight, (0.7,) * 4, True), (_flight, (0.65,) * 4, False),
                                                     (_flight, (0.6, 1.0, 1.0, 1.0), True), (_x500, (0.7,) * 4, True)])
def test_rotor_loss_verdicts_quoted_in_flight_md(vehicle, rotors, below):
    # docs/FLIGHT.md, robustness: every rotor at 0.7 and one rotor at 0.6 leave room under the
    # 0.05 target with foresight (0.012, 0.028), and so does the x500 with every rotor at 0.7
    # (0.024); every rotor at 0.65 does not (0.15)
    plant = vehicle(**{f"rho_r_{j + 1}": v for j, v in enumerate(rotors)})
    r = L.least_error(F.plant_parameters(plant), t_stop=20.0, t_settle=12.0)
    assert r.status == "ok"
    assert (r.b < 0.05) is below
    assert r.b > 1e-3  # exact tracking does not fit (feasibility.check), so some error is forced


def test_solver_time_limit_is_reported_not_hidden():
    plant = _flight(**{f"rho_r_{j}": 0.7 for j in range(1, 5)})
    r = L.least_error(F.plant_parameters(plant), t_stop=20.0, t_settle=12.0, time_limit=1e-3)
    assert r.status == "solver failed" and r.b is None
    assert r.summary().startswith("LP solver failed: ") and "time limit" in r.summary().lower()


def test_where_the_simplex_gives_no_answer_the_interior_point_method_decides(monkeypatch):
    # one rotor at 0.4: exact tracking forces a yaw error >= 1.8 rad (feasibility), so no plan
    # keeps every error within 0.3. HiGHS's dual simplex stops there with "Not Set" (scipy 1.15.3
    # to 1.17.1; docs/evidence/campaigns/flight_rotor_loss/feasibility.txt before solve_lp), and
    # the interior-point method says so (in scipy 1.14.1 both end in "Error": pyproject's floor)
    plant = F.plant_parameters(_flight(rho_r_1=0.4, rho_r_2=1.0, rho_r_3=1.0, rho_r_4=1.0))
    r = L.least_error(plant, t_stop=20.0, t_settle=12.0)
    assert r.status == "leaves the linear region"
    # the fallback itself: the simplex made to fail on the forced run of the first test, where
    # it gave b; the interior-point method gives the same b
    t = np.arange(0.0, 6.0 + 1e-9, 0.05)
    Ad, Bd = _double_integrator(0.05, t)
    lo = np.full((len(t) - 1, 1), -10.0)
    hi = np.where((t[:-1] >= 2.0) & (t[:-1] < 4.0), -0.1, 10.0)[:, None]
    status, b, _, _, by_ipm = L.min_max_lp(Ad, Bd, lo, hi, np.ones(len(t), bool), (0,), np.inf)
    assert status == "ok" and not by_ipm
    linprog = L.linprog

    def simplex_fails(c, *, method, **kw):
        res = linprog(c, method=method, **kw)
        if method == "highs":
            res.status, res.message = 4, "(HiGHS Status 0: Not Set)"
        return res
    monkeypatch.setattr(L, "linprog", simplex_fails)
    status, b_ipm, _, msg, by_ipm = L.min_max_lp(Ad, Bd, lo, hi, np.ones(len(t), bool), (0,), np.inf)
    assert status == "ok" and by_ipm and b_ipm == pytest.approx(b, rel=1e-6)
    assert msg.startswith("interior point: ") and msg.endswith("(after the dual simplex: (HiGHS Status 0: Not Set))")
    r = L.least_error(plant, t_stop=20.0, t_settle=12.0)
    assert r.interior_point and r.summary() == ("no plan keeps every error within 0.3 (rad, m) at all instants "
                                                "(linearised LP; by the interior-point method, the dual simplex "
                                                "gave no answer)")


def test_bad_input_names_the_value_and_range(capsys, tmp_path):
    with pytest.raises(ValueError, match=r"h = -0.1 is outside the valid range \(0, inf\)"):
        L.least_error(F.plant_parameters(_flight()), t_stop=20.0, t_settle=12.0, h=-0.1)
    with pytest.raises(ValueError, match=r"t_settle = 30.0 is outside the valid range \[0, 20\)"):
        L.least_error(F.plant_parameters(_flight()), t_stop=20.0, t_settle=30.0)
    with pytest.raises(SystemExit) as e:
        main(["feasibility", "campaigns/flight_all_rotors.toml", "--least-error", "0"])
    assert e.value.code == 2
    assert "'0' is outside the valid range (0, 1] s" in capsys.readouterr().err


def test_cli_adds_the_least_error_per_case(capsys, tmp_path):
    spec = tmp_path / "one.toml"
    spec.write_text((Path("campaigns/flight_all_rotors.toml").read_text()
                     .replace("values = [1.0, 0.9, 0.8, 0.7, 0.65, 0.6, 0.55, 0.5]", "values = [0.8]")))
    assert main(["feasibility", str(spec), "--least-error", "0.1", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["lp"]["status"] == "ok" and row["lp"]["h"] == 0.1
    assert row["lp"]["b"] == pytest.approx(0.0, abs=1e-9)  # 0.8 fits the rotors (feasibility)
