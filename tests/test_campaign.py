"""Campaigns: spec parsing (core tier) and a small campaign on a local dask cluster of two
worker processes on loopback (FMU tier): complete, consistent with single runs, resilient to a
killed worker, resumable."""
from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time

import cloudpickle
import pytest

from orchestration.fmi.build import SPECS, fmu_path
from orchestration.campaign.runner import RESULTS, read_results, run_campaign, run_case
from orchestration.campaign.report import summarise
from orchestration.campaign.spec import load_spec, parse_spec

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the crash runner below goes to workers

SPEC = """
[campaign]
name = "small"
t_stop = {t_stop}
h = 0.001
t_settle = 0.2

[[vary]]
name = "rho"
targets = ["plant.rho_*"]
values = {rho}

[[vary]]
name = "s2_scale"
targets = ["controller.s2_*"]
scale = true
values = [1.0, 0.5]
"""


def _spec(tmp_path, t_stop=0.3, rho="[1.0, 0.6]"):
    path = tmp_path / "small.toml"
    path.write_text(SPEC.format(t_stop=t_stop, rho=rho))
    return load_spec(path)


# ----------------------------------------------------------------------------- spec (core tier)
def test_grid_expands_targets_and_scales_defaults(tmp_path):
    cases = _spec(tmp_path).cases()
    assert len(cases) == 4
    c = next(c for c in cases if c.axes == {"rho": 0.6, "s2_scale": 0.5})
    assert c.plant == {f"rho_{i}": 0.6 for i in range(1, 7)}
    assert c.controller == {"s2_1": 1.0, "s2_2": 1.0, "s2_3": 1.0, "s2_4": 0.5, "s2_5": 0.5, "s2_6": 0.5}
    assert len({c.id for c in cases}) == 4
    assert [c.id for c in cases] == [c.id for c in _spec(tmp_path).cases()]  # stable ids


def test_random_mode_is_seeded_and_within_bounds():
    text = """
[campaign]
name = "r"
t_stop = 1.0
h = 0.001
mode = "random"
samples = 7
seed = 3
[[vary]]
name = "rho"
targets = ["plant.rho_1"]
low = 0.3
high = 0.9
"""
    a, b = parse_spec(text).cases(), parse_spec(text).cases()
    assert [c.axes for c in a] == [c.axes for c in b]
    assert len(a) == 7 and all(0.3 <= c.axes["rho"] <= 0.9 for c in a)
    assert parse_spec(text.replace("seed = 3", "seed = 4")).cases()[0].axes != a[0].axes


@pytest.mark.parametrize("edit, message", [
    (("h = 0.001", "h = -1"), r"h = -1.0 s is outside"),
    (('name = "rho"\ntargets = ["plant.rho_*"]', 'name = "rho"\ntargets = ["rotor.rho_1"]'), "plant.NAME or controller.NAME"),
    (("values = [1.0, 0.6]", "values = []"), "empty 'values'"),
    (("t_stop = 0.3", 't_stop = 0.3\nmode = "sweep"'), r"mode = 'sweep' is not one of"),
])
def test_bad_spec_is_refused_with_the_field(edit, message):
    text = SPEC.format(t_stop=0.3, rho="[1.0, 0.6]").replace(*edit)
    with pytest.raises(ValueError, match=message):
        parse_spec(text)


# ----------------------------------------------------------------------------- campaigns (FMU tier)
def _blobs(fmu_dir):
    return {fmu_path(s, fmu_dir).name: fmu_path(s, fmu_dir).read_bytes() for s in SPECS}


def _single(spec, case, fmu_dir):
    payload = {"id": case.id, "axes": case.axes, "plant": case.plant, "controller": case.controller}
    return run_case(payload, t_stop=spec.t_stop, h=spec.h, t_settle=spec.t_settle, metrics=spec.metrics,
                    fmu_blobs=_blobs(fmu_dir))


def _same_metrics(a, b):
    keys = [k for k in a if k.startswith(("max_abs_after_", "iae_", "transmissions_"))]
    assert keys
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}
    assert a["outcome"] == b["outcome"]


@pytest.mark.fmu
def test_small_campaign_complete_and_consistent_with_single_runs(fmu_dir, tmp_path):
    spec = _spec(tmp_path)
    rows = run_campaign(spec, tmp_path / "out", fmu_dir=fmu_dir, n_workers=2, quiet=True)
    cases = spec.cases()
    assert [r["case_id"] for r in rows] == [c.id for c in cases]
    assert len(read_results(tmp_path / "out")) == 4
    assert len({r["worker_pid"] for r in rows}) >= 1
    for case in cases[:2]:
        _same_metrics(next(r for r in rows if r["case_id"] == case.id), _single(spec, case, fmu_dir))
    report = summarise(spec, rows, tmp_path / "out")
    assert (tmp_path / "out" / "summary.md").exists() and (tmp_path / "out" / "success_map.png").stat().st_size > 0
    assert sum(report["counts"].values()) == 4


@pytest.mark.fmu
def test_killed_worker_loses_nothing(fmu_dir, tmp_path):
    """One worker is SIGKILLed while cases run; the nanny replaces it, its case is rescheduled,
    and every case ends with the same result as a single run."""
    spec = _spec(tmp_path, t_stop=1.5, rho="[1.0, 0.9, 0.8]")
    killed = []

    def kill_one(client):
        def later():
            time.sleep(1.5)  # cases are running by now (each takes about 1 s of wall time)
            pids = client.run(os.getpid)
            pid = sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
        threading.Thread(target=later, daemon=True).start()

    rows = run_campaign(spec, tmp_path / "out", fmu_dir=fmu_dir, n_workers=2, quiet=True, on_started=kill_one)
    assert killed, "the worker was not killed"
    assert len(rows) == len(spec.cases()) == 6
    assert all(r["outcome"] != "failed" for r in rows)
    case = spec.cases()[0]
    _same_metrics(next(r for r in rows if r["case_id"] == case.id), _single(spec, case, fmu_dir))


def crash_on_low_rho(case, **kw):
    """A runner whose worker dies every time it gets the rho = 0.6 cases."""
    if case["axes"]["rho"] == 0.6:
        os._exit(13)
    return run_case(case, **kw)


@pytest.mark.fmu
def test_case_that_crashes_its_worker_is_recorded_failed(fmu_dir, tmp_path):
    spec = _spec(tmp_path)
    rows = run_campaign(spec, tmp_path / "out", fmu_dir=fmu_dir, n_workers=2, quiet=True, runner=crash_on_low_rho)
    assert len(rows) == 4
    for r in rows:
        if r["rho"] == 0.6:
            assert r["outcome"] == "failed" and "worker crashed" in r["message"]
        else:
            assert r["outcome"] != "failed"


@pytest.mark.fmu
def test_interrupted_campaign_resumes_without_rerunning(fmu_dir, tmp_path):
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    first = run_campaign(spec, out, fmu_dir=fmu_dir, n_workers=2, quiet=True, max_cases=2)
    assert len(first) == 2
    before = (out / RESULTS).read_text().splitlines()
    rows = run_campaign(spec, out, fmu_dir=fmu_dir, n_workers=2, quiet=True)
    lines = (out / RESULTS).read_text().splitlines()
    assert len(rows) == 4 and len(lines) == 4
    assert lines[:2] == before  # the finished cases were neither rerun nor rewritten
    assert {json.loads(x)["case_id"] for x in lines} == {c.id for c in spec.cases()}


@pytest.mark.fmu
def test_results_of_other_fmu_code_are_not_reused(fmu_dir, tmp_path):
    """Rows written by FMUs built from other code do not count as finished: the cases run again."""
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    run_campaign(spec, out, fmu_dir=fmu_dir, n_workers=2, quiet=True, max_cases=2)
    path = out / RESULTS
    stale = [dict(json.loads(x), fmu_version="older-code") for x in path.read_text().splitlines()]
    path.write_text("".join(json.dumps(r) + "\n" for r in stale))
    rows = run_campaign(spec, out, fmu_dir=fmu_dir, n_workers=2, quiet=True)
    assert len(rows) == 4 and all(r["fmu_version"] != "older-code" for r in rows)
    assert len(path.read_text().splitlines()) == 2 + 4  # the old rows stay, nothing is deleted
