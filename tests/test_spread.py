"""Median and spread over perturbed runs (orchestration/study/spread.py), through the real FMUs."""
from __future__ import annotations

import json

import numpy as np
import pytest

from orchestration.study.scenario import Scenario
from orchestration.study.spread import markdown, perturbations, spread, write


def test_perturbations_are_seeded_and_bounded():
    a = perturbations(10, 1e-9, seed=3)
    assert a.shape == (10, 6)
    assert np.all(np.abs(a) <= 1e-9) and np.all(a != 0.0)
    assert np.array_equal(a, perturbations(10, 1e-9, seed=3))
    assert not np.array_equal(a, perturbations(10, 1e-9, seed=4))


@pytest.mark.parametrize("runs, eps, seed", [(0, 1e-9, 0), (2, -1.0, 0), (2, float("nan"), 0),
                                             (10 ** 9, 1e-9, 0), (2, 1e-9, -5)])
def test_perturbations_refuse_bad_values(runs, eps, seed):
    """Each names the value and the valid range: a billion runs once ran out of memory with a
    traceback, a negative seed gave numpy's "expected non-negative integer"."""
    with pytest.raises(ValueError, match="outside the valid range"):
        perturbations(runs, eps, seed=seed)


@pytest.mark.fmu
def test_spread_zero_for_identical_runs_and_nonzero_when_perturbed(fmu_dir, tmp_path):
    """eps = 0: the runs are the same loop, so min = max (the FMU loop is deterministic).
    eps = 1e-3 (far above roundoff): at least one count moves within 1 s."""
    base = Scenario(t_stop=1.0)
    same = spread(base, fmu_dir=str(fmu_dir), runs=2, eps=0.0, triggers=("event",), workers=2)
    moved = spread(base, fmu_dir=str(fmu_dir), runs=2, eps=1e-3, triggers=("event",), workers=2)
    for out in (same, moved):
        assert out["modes"]["event"]["finished"] == 2
    tx = {ch: v["transmissions"] for ch, v in same["modes"]["event"]["channels"].items()}
    assert all(s["min"] == s["max"] and s["min"] > 1 for s in tx.values())
    moved_tx = [v["transmissions"] for v in moved["modes"]["event"]["channels"].values()]
    assert any(s["min"] != s["max"] for s in moved_tx)
    js, md = write(moved, tmp_path)
    assert json.loads(js.read_text())["runs"] == 2
    assert "median [min, max]" in md.read_text() and md.read_text() == markdown(moved)


@pytest.mark.fmu
def test_a_diverging_run_is_reported_as_stopped_not_finished(fmu_dir):
    """spread records no plant state, but a crossed limit still stops the run
    (run_closed_loop records every limit's signal): a roll rate of 200 rad/s at t = 0 is
    'stopped', with the time and the reason, not a 'finished' run with huge errors."""
    from orchestration.study.spread import run_one

    base = Scenario(t_stop=0.3, plant={"eta_dot0_1": 200.0})
    r = run_one(base, np.zeros(6), str(fmu_dir), t_settle=0.1)
    assert r["ok"] is False and 0.0 <= r["time"] < 0.3, r
    assert "diverged" in r["why"] or "tipped" in r["why"], r


def test_an_fmu_error_comes_back_whole_from_a_worker_process():
    """spread's workers raised FmuError (a refused start value), which could not be unpickled in the
    parent: BrokenProcessPool and a traceback instead of the FMU's message (exit 2)."""
    import pickle

    from orchestration.fmi.fmuinstance import FmuError

    e = FmuError("controller", "fmi2ExitInitializationMode", 0.0, ["ValueError: mu_1 = 5.0"], 3)
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is FmuError and str(back) == str(e) and back.fmu_message == e.fmu_message
