"""orchestration.study.receding: the least error without foresight, a receding-horizon plan.

The loop is checked on a double integrator with an unannounced forced run, where both answers
are worked out by hand (knowing only the present, and with foresight); then on the vehicle."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orchestration.cli import main
from orchestration.study import feasibility as F
from orchestration.study import least_error as L
from orchestration.study import profiles
from orchestration.study import receding as R

H_GRID, SIGMA, D, U_MAX = 0.05, 0.1, 2.0, 10.0


def _forced_run():
    """e'' = u - f, u in [-U_MAX, U_MAX], forward Euler at H_GRID on [0, 6] s; f = U_MAX + SIGMA on
    [2, 2 + D) s (so e'' <= -SIGMA there), 0 elsewhere."""
    t = np.arange(0.0, 6.0 + 1e-9, H_GRID)
    steps = len(t) - 1
    Ad = np.tile(np.array([[1.0, H_GRID], [0.0, 1.0]]), (steps, 1, 1))
    Bd = np.tile(np.array([[0.0], [H_GRID]]), (steps, 1, 1))
    run = (t[:-1] >= 2.0 - 1e-9) & (t[:-1] < 2.0 + D - 1e-9)
    f = np.where(run, U_MAX + SIGMA, 0.0)[:, None]
    lo, hi = np.full((steps, 1), -U_MAX), np.full((steps, 1), U_MAX)
    return Ad, Bd, f, lo, hi


def _index(t: float) -> int:
    return int(round(t / H_GRID))


def test_the_present_alone_lets_the_run_push_the_error_by_hand():
    # knowing only the present, the plan holds e = 0 until the run starts, then can do no better
    # than e'' = -SIGMA: e falls SIGMA D^2/2 over the run, and stopping e' = -SIGMA D at U_MAX
    # adds (SIGMA D)^2/(2 U_MAX); with foresight it enters the run at -SIGMA D^2/16 moving up and
    # stays within SIGMA D^2/16 (test_least_error's hand optimum), 8 times less
    Ad, Bd, f, lo, hi = _forced_run()
    x, missed, _, _ = R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=60, predict="present")
    assert missed == 0
    by_hand = SIGMA * D ** 2 / 2 + (SIGMA * D) ** 2 / (2 * U_MAX)
    assert np.abs(x[:, 0]).max() == pytest.approx(by_hand, rel=0.05)  # forward Euler at 0.05 s: +1.5 %
    assert np.abs(x[_index(2.0), 0]) < 1e-9  # nothing moves before the run: the plan did not know
    x, _, _, _ = R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=60, predict="foresight")
    assert np.abs(x[:, 0]).max() == pytest.approx(SIGMA * D ** 2 / 16, rel=0.1)
    # a horizon shorter than the run sees too little of it, even with foresight
    x, _, _, _ = R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=20, predict="foresight")
    assert np.abs(x[:, 0]).max() > 3 * SIGMA * D ** 2 / 16


def test_at_rest_with_a_prediction_the_inputs_meet_the_plan_is_zero_without_the_lp(monkeypatch):
    # before the run (2 s) the present, f = 0, fits the inputs' range: the loop takes u = 0 there
    # without the LP, and the LP would have given exactly that at each of those 40 instants
    Ad, Bd, f, lo, hi = _forced_run()
    before = _index(2.0)
    for k in range(before):
        u, by_ipm = R.plan_first_input(Ad[k:k + 60], Bd[k:k + 60], lo[k:k + 60] - f[k], hi[k:k + 60] - f[k],
                                       np.zeros(2), (0,))
        assert u.tolist() == [0.0] and not by_ipm
    states = []
    lp = R.plan_first_input
    monkeypatch.setattr(R, "plan_first_input", lambda *a, **kw: states.append(a[4].copy()) or lp(*a, **kw))
    x, _, _, _ = R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=60, predict="present")
    assert len(states) == len(f) - before and not x[:before + 1].any()
    assert not states[0].any() and all(s.any() for s in states[1:])  # the run's first instant is at rest


def test_plans_the_simplex_gives_no_answer_to_come_from_the_interior_point_method(monkeypatch):
    # least_error.solve_lp: the dual simplex made to fail at every instant, the interior-point
    # method plans each one instead, counted, to the same loop
    Ad, Bd, f, lo, hi = _forced_run()
    x, missed, _, by_ipm = R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=60, predict="present")
    assert missed == 0 and by_ipm == 0
    linprog = L.linprog

    def simplex_fails(c, *, method, **kw):
        res = linprog(c, method=method, **kw)
        if method == "highs":
            res.status = 4
        return res
    monkeypatch.setattr(L, "linprog", simplex_fails)
    x_ipm, missed, _, by_ipm = R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=60, predict="present")
    assert missed == 0 and by_ipm == len(f) - _index(2.0)  # every instant from the run's start on
    assert np.abs(x_ipm[:, 0]).max() == pytest.approx(np.abs(x[:, 0]).max(), rel=1e-4)


def test_the_learned_prediction_forecasts_sinusoids_and_keeps_to_its_range():
    # an autoregressive model of order 2 with a constant holds a sinusoid and an offset exactly
    t = np.arange(0.0, 4.0, H_GRID)
    both = np.column_stack([3.0 * np.sin(1.3 * t) + 1.0, 2.0 * np.cos(0.4 * t + 0.5) - 4.0])
    wide = np.full(2, -1e3), np.full(2, 1e3)
    forecast, fell = R.learned_prediction(both[:21], 40, 2, *wide)
    assert fell == 0
    assert np.abs(forecast - both[20:60]).max() < 1e-8 * np.abs(both).max()
    # two sinusoids (order 4) over a window shorter than either period
    two = (np.sin(t) + 0.5 * np.cos(2.0 * t))[:, None]
    forecast, _ = R.learned_prediction(two[:16], 40, 4, *wide)
    assert np.abs(forecast - two[15:55]).max() < 1e-6
    # a forecast that leaves the range it is given is not used: the present is held
    grow = (1.1 ** np.arange(21.0))[:, None]  # 6.7 now, 15.9 in 9 steps
    forecast, fell = R.learned_prediction(grow, 10, 1, np.zeros(1), np.full(1, 15.0))
    assert fell == 1 and (forecast == grow[-1]).all()
    forecast, fell = R.learned_prediction(grow, 10, 1, np.zeros(1), np.full(1, 16.0))
    assert fell == 0 and forecast[-1, 0] == pytest.approx(1.1 ** 29)


def test_a_learned_prediction_of_a_periodic_shortfall_does_what_foresight_does():
    # e'' = u - f with f = 1.2 U_MAX sin t: every half period the input falls short. Holding the
    # present, the plan meets each shortfall as it comes; with the true future it moves e ahead of
    # it. The learned prediction (order 2 fits a sinusoid) sees that future once it has a window
    # of 0.5 s, and from then on its plan gets what foresight's gets.
    t = np.arange(0.0, 9.0 + 1e-9, H_GRID)
    steps = len(t) - 1
    Ad = np.tile(np.array([[1.0, H_GRID], [0.0, 1.0]]), (steps, 1, 1))
    Bd = np.tile(np.array([[0.0], [H_GRID]]), (steps, 1, 1))
    f = (1.2 * U_MAX * np.sin(t[:-1]))[:, None]
    lo, hi = np.full((steps, 1), -U_MAX), np.full((steps, 1), U_MAX)
    err = {}
    for predict in ("present", "learned", "foresight"):
        x, missed, fell, _ = R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=40, predict=predict, window=10, order=2)
        assert missed == 0
        err[predict] = np.abs(x[t >= 6.0, 0]).max()
        if predict == "learned":
            assert fell == 10  # the first 10 instants had no window yet
    assert err["learned"] == pytest.approx(err["foresight"], rel=0.01)
    assert err["present"] > 10 * err["learned"]


def _flight(**over) -> dict:
    return {**profiles.scenario("flight").plant_parameters(), **over}


def test_healthy_vehicle_tracks_with_zero_error():
    clean = _flight(**{f"b_amp_{i}": 0.0 for i in range(1, 7)}, **{f"d_amp_{i}": 0.0 for i in range(1, 7)},
                    **{f"rho_r_{j}": 1.0 for j in range(1, 5)})
    r = R.receding_error(F.plant_parameters(clean), t_stop=6.0, t_settle=3.0, horizon=0.5)
    assert r.b == pytest.approx(0.0, abs=1e-9) and r.missed == 0 and r.t_exit is None


def test_every_rotor_at_07_is_not_met_knowing_only_the_present():
    # docs/FLIGHT.md, robustness: every rotor at 0.7 on paper_x is met with foresight (least_error
    # 0.012, tests/test_least_error.py) and not by a plan that knows the state and the present
    # exactly and holds the present over its 2 s horizon (0.30, x and y): exact until 17 s, then
    # the errors grow (with limit 0.25 the instant they pass it is reported)
    plant = F.plant_parameters(_flight(**{f"rho_r_{j}": 0.7 for j in range(1, 5)}))
    blind = R.receding_error(plant, t_stop=20.0, t_settle=12.0, horizon=2.0, predict="present", limit=0.25)
    assert blind.missed == 0
    assert 0.25 < blind.b < 0.3
    assert 17.0 < blind.t_exit < 20.0
    assert blind.summary() == (f"least error without foresight: an error passes 0.25 (rad, m) at t = {blind.t_exit:.2f} s, "
                               "where the linearisation stops holding (receding horizon 2 s, prediction 'present', h 0.05 s)")


def test_every_rotor_at_07_comes_near_the_target_with_a_learned_prediction(monkeypatch):
    # the same case and plan with the present replaced by a forecast fitted to the past 3 s (12
    # lags, which runs faster than the default 4 s and 16; docs/FLIGHT.md: 0.052 there, 0.050
    # with the default): most of the 0.25-0.3 that holding the present leaves goes
    monkeypatch.setattr(R, "LEARN_WINDOW", 3.0)
    monkeypatch.setattr(R, "LEARN_ORDER", 12)
    plant = F.plant_parameters(_flight(**{f"rho_r_{j}": 0.7 for j in range(1, 5)}))
    learned = R.receding_error(plant, t_stop=20.0, t_settle=12.0, horizon=2.0, predict="learned")
    assert learned.missed == 0 and learned.t_exit is None
    assert learned.b < 0.1
    assert learned.learn == (3.0, 12) and learned.fallbacks >= 60  # 3 s of 0.05 s instants without a window


def test_bad_input_names_the_value_and_range(capsys):
    Ad, Bd, f, lo, hi = _forced_run()
    with pytest.raises(ValueError, match=r"predict = 'psychic' is not one of \('present', 'linear', 'learned', "
                                         r"'foresight'\)"):
        R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=5, predict="psychic")
    with pytest.raises(ValueError, match=r"window = 4, order = 2: a learned prediction needs integers order >= 1 "
                                         r"and window >= 2 order \+ 1"):
        R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=5, predict="learned", window=4, order=2)
    with pytest.raises(ValueError, match=r"past has 4 rows; the fit of 2 lags needs at least 6"):
        R.learned_prediction(f[:4], 5, 2, lo[0], hi[0])
    with pytest.raises(ValueError, match=r"horizon = 0 is outside the valid range \(integers >= 1\)"):
        R.receding_run(Ad, Bd, f, lo, hi, (0,), horizon=0)
    with pytest.raises(ValueError, match=r"horizon = 0.01 is outside the valid range \[h, inf\) = \[0.05, inf\) s"):
        R.receding_error(F.plant_parameters(_flight()), t_stop=20.0, t_settle=12.0, horizon=0.01)
    with pytest.raises(SystemExit) as e:
        main(["feasibility", "campaigns/flight_all_rotors.toml", "--causal", "30"])
    assert e.value.code == 2
    assert "'30' is outside the valid range [0.05, 20] s" in capsys.readouterr().err
    assert main(["feasibility", "campaigns/flight_all_rotors.toml", "--prediction", "linear"]) == 2
    assert "--prediction linear needs --causal" in capsys.readouterr().err


def test_cli_adds_the_causal_error_per_case(capsys, tmp_path):
    spec = tmp_path / "one.toml"
    spec.write_text((Path("campaigns/flight_all_rotors.toml").read_text()
                     .replace("values = [1.0, 0.9, 0.8, 0.7, 0.65, 0.6, 0.55, 0.5]", "values = [0.8]")
                     .replace("t_stop = 20.0", "t_stop = 4.0").replace("t_settle = 12.0", "t_settle = 2.0")))
    assert main(["feasibility", str(spec), "--causal", "0.5", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["causal"]["horizon"] == 0.5 and row["causal"]["prediction"] == "present"
    assert row["causal"]["missed"] == 0 and row["causal"]["fallbacks"] == 0
    assert row["causal"]["b"] == pytest.approx(0.0, abs=1e-9)  # 0.8 fits the rotors (feasibility)
    assert row["causal"]["summary"].startswith("least error without foresight 0 rad or m (phi 0, theta 0, ")
    assert main(["feasibility", str(spec), "--causal", "0.5", "--prediction", "linear"]) == 0
    assert "prediction 'linear'" in capsys.readouterr().out
    # 4 s of 0.05 s instants, none with a 4 s window of past yet: the present is held at every one
    assert main(["feasibility", str(spec), "--causal", "0.5", "--prediction", "learned"]) == 0
    assert "prediction 'learned', h 0.05 s; fitted to the last 4 s, 16 lags, the present held at 80 instants" in (
        capsys.readouterr().out)
