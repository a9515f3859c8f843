"""Campaigns: spec parsing and the ledger (core tier), the spec checked against the FMUs, and
small campaigns on a local dask cluster of two worker processes on loopback (FMU tier):
complete, consistent with single runs, resilient to a killed worker, resumable, and a Ctrl-C
of the real command that loses nothing."""
from __future__ import annotations

import csv
import functools
import json
import logging
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cloudpickle
import numpy as np
import pytest

from orchestration.campaign import case as case_mod
from orchestration.campaign.ledger import FRAGMENTS, Ledger, LedgerBusy, read_rows, repair
from orchestration.campaign.report import outcome_legend, summarise
from orchestration.campaign.runner import (RESULTS, CampaignError, read_results, resume_key, run_campaign,
                                           run_case)
from orchestration.campaign.spec import METRICS, SpecError, check_against_fmus, load_spec, parse_spec
from orchestration.fmi.build import CONTROLLER, PLANT, SPECS, fmu_path

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the crash runners below go to workers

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


def _spec(tmp_path, t_stop=0.3, rho="[1.0, 0.6]", name="small.toml"):
    path = tmp_path / name
    path.write_text(SPEC.format(t_stop=t_stop, rho=rho))
    return load_spec(path)


def _fmus(fmu_dir):
    return {"plant": fmu_path(PLANT, fmu_dir), "controller": fmu_path(CONTROLLER, fmu_dir)}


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
    (("h = 0.001", "h = -1"), r"h = -1.0 s is outside the valid range \(0, t_stop\]"),
    (('name = "rho"\ntargets = ["plant.rho_*"]', 'name = "rho"\ntargets = ["rotor.rho_1"]'), "plant.NAME or controller.NAME"),
    (("values = [1.0, 0.6]", "values = []"), "empty 'values'"),
    (("t_stop = 0.3", 't_stop = 0.3\nmode = "sweep"'), r"mode = 'sweep' is not one of"),
    (("t_settle = 0.2", "t_setle = 0.2"), r"\[campaign\] has unknown key\(s\) 't_setle' \(did you mean 't_settle'\?\)"),
    (("t_settle = 0.2", "t_settle = 0.3"), r"t_settle = 0.3 s is outside the valid range \[0, t_stop\) = \[0, 0.3\)"),
    (("t_settle = 0.2", 'metrics = ["max_abs", "iae"]'), r"metrics = \['max_abs', 'iae'\]: each must be one of"),
    (("values = [1.0, 0.5]", 'values = ["FTCFB", 0.5]'), r"value 'FTCFB': scale = true needs numbers"),
    (("values = [1.0, 0.6]", "values = [1.0, 1.0]"), r"values \[1.0, 1.0\] repeat a value"),
])
def test_bad_spec_is_refused_with_the_field(edit, message):
    text = SPEC.format(t_stop=0.3, rho="[1.0, 0.6]").replace(*edit)
    assert text != SPEC.format(t_stop=0.3, rho="[1.0, 0.6]")
    with pytest.raises(SpecError, match=message):
        parse_spec(text, source="x.toml")


def test_profile_override_is_the_spec_with_that_profile():
    """`quadfmu campaign SPEC --profile P` (and feasibility): the spec with [campaign] profile = P,
    named P_REST; docs/evidence/campaigns/x500_*/ and x500_exact_*/ came from copies of
    campaigns/flight_*.toml edited that way, which this replaces."""
    text = (Path(__file__).resolve().parents[1] / "campaigns" / "flight_rotor_loss.toml").read_text()
    for profile in ("x500", "x500_exact"):
        by_hand = parse_spec(text.replace('profile = "flight"', f'profile = "{profile}"')
                             .replace('name = "flight_rotor_loss"', f'name = "{profile}_rotor_loss"'))
        over = parse_spec(text, profile=profile)
        assert over == by_hand and over.name == f"{profile}_rotor_loss" and over.profile == profile
        assert over.base_controller != parse_spec(text).base_controller
    assert parse_spec(text, profile="flight") == parse_spec(text)
    assert parse_spec(SPEC.format(t_stop=0.3, rho="[1.0]"), profile="flight").name == "flight_small"
    with pytest.raises(SpecError, match=r"--profile 'nope' is not one of \('paper', 'flight'"):
        parse_spec(text, profile="nope")


def test_summary_says_what_each_outcome_means_with_the_profiles_bands(tmp_path):
    # summary.md's legend: the bands case.py judges by (the paper's for the paper profile, issue
    # 8's six for the rotor profiles) and what "bounded" allows, so a case far off reads as such
    paper = outcome_legend(_spec(tmp_path))
    assert paper.startswith("Outcomes: converged = every error after t_settle = 0.2 s within its band "
                            "(psi 0.05 rad, z 0.1 m, x 0.1 m, y 0.1 m); bounded = ran to the end inside")
    flight = outcome_legend(parse_spec(SPEC.format(t_stop=0.3, rho="[1.0]"), profile="flight"))
    assert "(phi 0.05 rad, theta 0.05 rad, psi 0.05 rad, z 0.05 m, x 0.05 m, y 0.05 m)" in flight
    assert "however far" in flight and "position within 100 m" in flight
    # the limits it names are the scenario's
    from orchestration.study.scenario import LIMITS
    assert {(lim.name.split(".")[1], lim.bound) for lim in LIMITS} == {
        *(("phi", math.pi / 2), ("theta", math.pi / 2), ("psi", math.pi)), *((p, 100.0) for p in ("z", "x", "y")),
        *((f"{c}_dot", 1e3) for c in ("phi", "theta", "psi", "z", "x", "y"))}
    # the committed summaries carry it (rewritten from their results.csv, nothing else changed)
    committed = Path(__file__).resolve().parents[1] / "docs/evidence/campaigns"
    for name, legend in (("flight_all_rotors", flight), ("bias_amplitude", paper)):
        text = (committed / name / "summary.md").read_text()
        assert legend.replace("0.2 s", "12 s") in text.splitlines()


def test_metrics_are_the_keys_of_channel_metrics():
    from orchestration.study.results import channel_metrics

    n = 5
    fields = [("time", float)] + [(f"controller.{v}_{i}", float) for v in ("v1", "event", "n_tx") for i in range(1, 7)]
    res = np.zeros(n, dtype=fields)
    res["time"] = np.arange(n) * 0.1
    assert set(channel_metrics(res, t_settle=0.0)["phi"]) == set(METRICS)


# ----------------------------------------------------------------------------- ledger (core tier)
def _row(i):
    return {"case_id": f"c{i}", "outcome": "converged", "value": i}


def test_ledger_repairs_a_half_written_line_and_appends_after_it(tmp_path, caplog):
    """The issue's case: the ledger ends in a half line; the next row must not be glued to it."""
    path = tmp_path / RESULTS
    full = "".join(json.dumps(_row(i)) + "\n" for i in range(3))
    cut = json.dumps(_row(3))[:17]
    path.write_text(full + cut)
    with caplog.at_level(logging.WARNING, logger="orchestration.campaign.ledger"):
        with Ledger(tmp_path) as led:
            led.append(_row(4))
    assert "half-written line" in caplog.text
    assert path.read_text() == full + json.dumps(_row(4)) + "\n"
    assert [r["case_id"] for r in read_rows(path)] == ["c0", "c1", "c2", "c4"]
    assert (tmp_path / FRAGMENTS).read_text() == cut + "\n"
    assert repair(path) == b""  # a whole ledger is left alone


def test_second_writer_of_a_ledger_is_refused(tmp_path):
    with Ledger(tmp_path):
        with pytest.raises(LedgerBusy, match=r"results.jsonl is in use by another campaign run"):
            Ledger(tmp_path)
    Ledger(tmp_path).close()  # free again once the first one closed


def test_ledger_of_one_half_line_is_emptied(tmp_path):
    path = tmp_path / RESULTS
    path.write_text('{"case_id": "c0", "outc')
    assert repair(path) == b'{"case_id": "c0", "outc'
    assert path.read_bytes() == b""


def test_reading_skips_and_reports_invalid_lines(tmp_path, caplog):
    path = tmp_path / RESULTS
    path.write_text(json.dumps(_row(0)) + "\nnot json\n[1, 2]\n" + json.dumps(_row(1)) + "\n")
    with caplog.at_level(logging.WARNING, logger="orchestration.campaign.ledger"):
        rows = read_rows(path)
    assert [r["case_id"] for r in rows] == ["c0", "c1"]
    assert "line 2 is not a result row" in caplog.text and "line 3 is not a result row" in caplog.text


def test_resume_key_changes_with_every_setting_that_changes_a_row(tmp_path, monkeypatch):
    base = _spec(tmp_path)
    key = resume_key(base, "fmu-a")
    text = SPEC.format(t_stop=0.3, rho="[1.0, 0.6]")
    others = [parse_spec(text.replace("t_settle = 0.2", "t_settle = 0.1")),
              parse_spec(text.replace("t_settle = 0.2", 't_settle = 0.2\nmetrics = ["iae"]'))]
    assert all(resume_key(s, "fmu-a") != key for s in others)
    assert resume_key(base, "fmu-b") != key
    assert resume_key(base, "fmu-a", code="other-code") != key
    assert resume_key(parse_spec(text), "fmu-a") == key  # the same spec from elsewhere resumes


def test_code_version_covers_the_code_that_runs_a_case():
    mods = set(case_mod.RESULT_MODULES)
    assert {"orchestration.fmi.master", "orchestration.study.scenario", "orchestration.study.results",
            "orchestration.campaign.case"} <= mods
    assert len(case_mod.code_version()) == 12


# ----------------------------------------------------------------------------- spec vs the FMUs
BAD = """
[campaign]
name = "bad"
t_stop = 1.0
h = 0.001
{base}
[[vary]]
name = "{axis}"
targets = {targets}
values = {values}
"""


@pytest.mark.fmu
@pytest.mark.parametrize("targets, values, base, message", [
    ('["controller.nosuch_param"]', "[1.0]", "",
     r"bad\.toml: \[\[vary\]\] #1 \('ax'\) target 'controller.nosuch_param': controller.nosuch_param is not a "
     r"parameter of the controller FMU \(EventTriggeredController.fmu\)"),
    ('["controller.mu_*"]', '["high", "low"]', "",
     r"bad\.toml: \[\[vary\]\] #1 \('ax'\): value 'high' for controller.mu_1 has type str; the FMU "
     r"parameter is Real, so it must be a number"),
    ('["controller.mu_*"]', "[0.3, 2.0]", "",
     r"bad\.toml: axis 'ax', case ax=2.0: controller parameter mu_1 = 2.0 is outside the valid range \(0, 1\)"),
    ('["controller.mu_*"]', "[0.3, 0.6]", "",  # s1 = 5 needs s2/(1 - mu) < 5: mu = 0.6 gives 5
     r"case ax=0.6: controller parameter s1_1 = 5.0 is outside the valid range \(s2/\(1 - mu\), inf\) = \(5, inf\)"),
    ('["controller.scheme"]', '["FTCFB", "PID"]', "",
     r"axis 'ax', case ax='PID': controller parameter scheme = 'PID' is outside the valid range \('FTCFB', 'CFB', 'DSC'\)"),
    ('["controller.n_sub"]', "[1, 2.5]", "",
     r"value 2.5 for controller.n_sub has type float; the FMU parameter is Integer, so it must be an integer"),
    ('["plant.rho_1"]', "[0.5]", "[base]\nplant = { rho7 = 1.0 }",
     r"\[base\]: plant.rho7 is not a parameter of the plant FMU \(QuadrotorPlant.fmu\); close names: rho_"),
    ('["plant.rho_1"]', "[0.5]", "[base]\nplant = { d_scale = -1.0 }",
     r"\[base\], case ax=0.5: plant parameter d_scale = -1.0 is outside the valid range \[0, inf\)"),
    ('["plant.rho_1"]', "[1.5]", "",
     r"axis 'ax', case ax=1.5: plant parameter rho_1 = 1.5 is outside the valid range \(0, 1\]"),
    ('["controller.internal_reference"]', "[1]", "",
     r"value 1 for controller.internal_reference has type int; the FMU parameter is Boolean, so it must be true or false"),
])
def test_spec_is_checked_against_the_fmus_before_running(fmu_dir, tmp_path, targets, values, base, message):
    path = tmp_path / "bad.toml"
    path.write_text(BAD.format(axis="ax", targets=targets, values=values, base=base))
    with pytest.raises(SpecError, match=message):
        check_against_fmus(load_spec(path), _fmus(fmu_dir))


@pytest.mark.fmu
def test_shipped_specs_pass_the_fmu_check(fmu_dir):
    root = Path(__file__).resolve().parents[1] / "campaigns"
    specs = sorted(root.glob("*.toml"))
    assert len(specs) >= 4
    for path in specs:
        spec = load_spec(path)
        assert len(check_against_fmus(spec, _fmus(fmu_dir))) == len(spec.cases()) > 0


@pytest.mark.fmu
def test_bad_spec_runs_nothing_and_writes_nothing(fmu_dir, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD.format(axis="ax", targets='["controller.nosuch_param"]', values="[1.0]", base=""))
    with pytest.raises(SpecError):
        run_campaign(load_spec(path), tmp_path / "out", fmu_dir=fmu_dir, n_workers=1, quiet=True)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kw, message", [
    ({"n_workers": -1}, r"--workers \(n_workers\) = -1 is outside the valid range \(integers >= 1\)"),
    ({"n_workers": 0}, r"--workers \(n_workers\) = 0 is outside"),
    ({"max_cases": 0}, r"--max-cases \(max_cases\) = 0 is outside"),
])
def test_bad_arguments_are_refused_before_anything_runs(tmp_path, kw, message):
    with pytest.raises(CampaignError, match=message):
        run_campaign(_spec(tmp_path), tmp_path / "out", fmu_dir=tmp_path / "nofmus", quiet=True, **kw)
    assert not (tmp_path / "nofmus").exists()


def test_output_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "out").write_text("x")
    with pytest.raises(CampaignError, match=r"output folder \(-o\) '.*out' is an existing file"):
        run_campaign(_spec(tmp_path), tmp_path / "out", fmu_dir=tmp_path / "nofmus", quiet=True)


# ----------------------------------------------------------------------------- campaigns (FMU tier)
def _blobs(fmu_dir):
    return {fmu_path(s, fmu_dir).name: fmu_path(s, fmu_dir).read_bytes() for s in SPECS}


def _single(spec, case, fmu_dir):
    payload = {"id": case.id, "axes": case.axes, "plant": case.plant, "controller": case.controller}
    return run_case(payload, t_stop=spec.t_stop, h=spec.h, t_settle=spec.t_settle, metrics=spec.metrics,
                    fmu_blobs=_blobs(fmu_dir), token="single")


def _same_metrics(a, b):
    keys = [k for k in a if k.startswith(("max_abs_after_", "iae_", "transmissions_"))]
    assert keys
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}
    assert a["outcome"] == b["outcome"]


# a converged, an event- and a time-triggered case, one whose FMU refuses its parameters (the
# instance is fatal and must not be reused) and one that crosses a limit at once (given back)
_REUSE_CASES = [
    ("ok", {"rho_1": 1.0}, {}),
    ("time", {"rho_4": 0.7}, {"trigger": "time", "mu_1": 0.3}),
    ("refused", {}, {"mu_1": 2.0}),
    ("diverged", {"eta_dot0_1": 200.0}, {}),
    ("ok", {"rho_1": 1.0}, {}),  # again, after every other kind
    ("fault", {"rho_1": 0.6, "rho_3": 0.8}, {"s2_1": 0.5}),
]
_ALL_METRICS = ("max_abs_after", "rms_after", "iae", "ise", "transmissions", "min_inter_event",
                "mean_inter_event", "n_tx_final")


def _case_row(fmu_dir, name, plant, controller, *, reuse, token, metrics=_ALL_METRICS, t_stop=0.3):
    payload = {"id": name, "axes": {}, "plant": plant, "controller": controller}
    row = run_case(payload, t_stop=t_stop, h=0.001, t_settle=0.1, metrics=metrics, fmu_blobs=_blobs(fmu_dir),
                   token=token, reuse=reuse)
    return {k: v for k, v in row.items() if k not in ("wall_s", "worker_pid")}


@pytest.mark.fmu
def test_reused_instances_give_the_rows_of_fresh_ones(fmu_dir):
    """One pair of instances reset (fmi2Reset) between cases gives every case the row of a fresh
    pair, whatever ran before it (a fault, another trigger, a refusal, a divergence); a fatal
    instance is replaced, a healthy one is kept."""
    expected = {}
    for name, plant, controller in _REUSE_CASES:
        expected[name] = _case_row(fmu_dir, name, plant, controller, reuse=False, token="fresh")
    assert expected["refused"]["outcome"] == "fmu_error" and "mu_1" in expected["refused"]["message"]
    assert expected["diverged"]["outcome"] == "diverged"
    assert expected["ok"]["transmissions_phi"] != expected["time"]["transmissions_phi"]
    assert not case_mod._POOLS.get("fresh")
    try:
        seen = []
        for name, plant, controller in _REUSE_CASES:
            assert _case_row(fmu_dir, name, plant, controller, reuse=True, token="reused") == expected[name], name
            pool = case_mod._POOLS["reused"]
            seen.append({key: id(inst) for key, inst in pool._idle.items()})
        ctrl = [s.get(next((k for k in s if k[1] == "controller"), None)) for s in seen]
        plant = [s.get(next((k for k in s if k[1] == "plant"), None)) for s in seen]
        # the controller that refused was closed, not given back, and the next case opened a new
        # one; the plant instance (never involved in a failure) is the same from first to last
        assert ctrl[0] == ctrl[1] and ctrl[2] is None and ctrl[3] not in (None, ctrl[0])
        assert len(set(ctrl[3:])) == 1
        assert None not in plant and len(set(plant)) == 1
    finally:
        case_mod.remove_run_folder("reused")
        case_mod.remove_run_folder("fresh")
    assert "reused" not in case_mod._POOLS


@pytest.mark.fmu
@pytest.mark.parametrize("metrics", [_ALL_METRICS, ("max_abs_after", "iae", "transmissions"), ("iae",)])
def test_recording_only_what_a_row_needs_gives_the_row_of_a_full_recording(fmu_dir, monkeypatch, metrics):
    """A case records only the signals of its limits and metrics (case.recorded); its row is the
    row of a run that records every output."""
    try:
        for name, plant, controller in _REUSE_CASES:
            lean = _case_row(fmu_dir, name, plant, controller, reuse=False, token="lean", metrics=metrics)
            with monkeypatch.context() as m:
                m.setattr(case_mod, "recorded", lambda metrics: None)  # None: every output
                full = _case_row(fmu_dir, name, plant, controller, reuse=False, token="lean", metrics=metrics)
            assert lean == full, name
    finally:
        case_mod.remove_run_folder("lean")


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith((case_mod.FOLDER_PREFIX, "fmuinst_")))


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """A temp folder of this test's own, for the campaign's parent and (through TMPDIR) its workers."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


@pytest.mark.fmu
def test_small_campaign_complete_consistent_and_leaves_no_fmu_copies(fmu_dir, tmp_path, private_tmp):
    spec = _spec(tmp_path)
    rows = run_campaign(spec, tmp_path / "out", fmu_dir=fmu_dir, n_workers=2, quiet=True)
    assert _leftovers(private_tmp) == []  # the workers' FMU copies and extractions are gone
    cases = spec.cases()
    assert [r["case_id"] for r in rows] == [c.id for c in cases]
    assert len(read_results(tmp_path / "out")) == 4
    for case in cases[:2]:
        _same_metrics(next(r for r in rows if r["case_id"] == case.id), _single(spec, case, fmu_dir))
    report = summarise(spec, rows, tmp_path / "out")
    assert (tmp_path / "out" / "summary.md").exists() and (tmp_path / "out" / "success_map.png").stat().st_size > 0
    assert sum(report["counts"].values()) == 4
    assert not [p for p in (tmp_path / "out").iterdir() if ".tmp" in p.name]


def kill_own_worker_once(case, *, marker, victim, **kw):
    """A runner whose worker process SIGKILLs itself the first time it gets case `victim`
    (the marker file records the killed pid), and runs every case normally otherwise."""
    if case["id"] == victim and not os.path.exists(marker):
        with open(marker, "w") as fh:
            fh.write(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return run_case(case, **kw)


@pytest.mark.fmu
def test_killed_worker_case_is_rescheduled_and_finishes(fmu_dir, tmp_path, private_tmp):
    """Deterministic: the victim case kills its worker while in flight; the scheduler reschedules
    it, it finishes on another worker process, the ledger has it once, with the result of a
    single run, and no other case is affected."""
    spec = _spec(tmp_path, t_stop=0.5, rho="[1.0, 0.8]")
    victim = spec.cases()[1]
    marker = tmp_path / "killed.pid"
    seen = {}

    def grab_scheduler(client):
        seen["scheduler"] = client.cluster.scheduler  # the LocalCluster's scheduler runs in this process

    runner = functools.partial(kill_own_worker_once, marker=str(marker), victim=victim.id)
    rows = run_campaign(spec, tmp_path / "out", fmu_dir=fmu_dir, n_workers=2, quiet=True, runner=runner,
                        on_started=grab_scheduler)
    killed = int(marker.read_text())
    lines = read_results(tmp_path / "out")
    assert sorted(r["case_id"] for r in lines) == sorted(c.id for c in spec.cases())  # each case once
    row = next(r for r in rows if r["case_id"] == victim.id)
    assert row["outcome"] != "failed" and row["worker_pid"] != killed
    # the scheduler's own record: the victim was processing when its worker died, then ran again
    story = [t for t in seen["scheduler"].transition_log if victim.id in str(t[0])]
    starts = [t for t in story if t[2] == "processing"]
    assert len(starts) == 2, story
    assert any(t[1] == "processing" and t[2] == "released" and "worker" in str(t[4]) for t in story), story
    assert all(r["outcome"] != "failed" for r in rows)
    _same_metrics(row, _single(spec, victim, fmu_dir))
    assert _leftovers(private_tmp) == []  # the killed worker's FMU copy went with the run folder


def crash_on_low_rho(case, **kw):
    """A runner whose worker dies every time it gets the rho = 0.6 cases."""
    if case["axes"]["rho"] == 0.6:
        os._exit(13)
    return run_case(case, **kw)


@pytest.mark.fmu
def test_case_that_crashes_its_worker_is_recorded_failed_and_retried_on_resume(fmu_dir, tmp_path):
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    rows = run_campaign(spec, out, fmu_dir=fmu_dir, n_workers=2, quiet=True, runner=crash_on_low_rho)
    assert len(rows) == 4
    for r in rows:
        if r["rho"] == 0.6:
            assert r["outcome"] == "failed" and "worker crashed running this case 3 times" in r["message"]
        else:
            assert r["outcome"] != "failed"
    # no result is no breaking point: summary.md names the failed cases apart
    report = summarise(spec, rows, out)
    assert all(c["outcome"] != "failed" for c in report["stops_coping"])
    assert "2 case(s) failed (no result" in (out / "summary.md").read_text()
    # a failed case has no result: the next run runs it (and only it) again
    rows = run_campaign(spec, out, fmu_dir=fmu_dir, n_workers=2, quiet=True)
    assert all(r["outcome"] != "failed" for r in rows)
    lines = read_results(out)
    assert len(lines) == 4 + 2
    assert sorted(r["case_id"] for r in lines[4:]) == sorted(r["case_id"] for r in lines[:4] if r["outcome"] == "failed")


@pytest.mark.fmu
def test_resume_runs_only_the_rest_even_after_a_half_written_line(fmu_dir, tmp_path):
    """A rerun skips the finished cases; a ledger cut mid-line by a hard stop (the issue's report:
    the next row was glued to the fragment, 7 of 8 cases) loses no case either."""
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    first = run_campaign(spec, out, fmu_dir=fmu_dir, n_workers=2, quiet=True, max_cases=2)
    assert len(first) == 2
    path = out / RESULTS
    before = path.read_text().splitlines()
    path.write_text("\n".join(before) + "\n" + before[0][:40])  # a third row, cut short
    rows = run_campaign(spec, out, fmu_dir=fmu_dir, n_workers=2, quiet=True)
    lines = path.read_text().splitlines()
    assert len(rows) == 4 and len(lines) == 4
    assert lines[:2] == before  # the finished cases were neither rerun nor rewritten
    assert {json.loads(x)["case_id"] for x in lines} == {c.id for c in spec.cases()}
    assert (out / FRAGMENTS).read_text() == before[0][:40] + "\n"


@pytest.mark.fmu
def test_rows_of_other_settings_are_not_reused(fmu_dir, tmp_path):
    """Rows written under another resume key (here another t_settle; the key's other parts are
    checked in test_resume_key_changes_with_every_setting_that_changes_a_row) do not count as
    finished: every case runs again, and the old rows stay."""
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    old = run_campaign(spec, out, fmu_dir=fmu_dir, n_workers=2, quiet=True, max_cases=1)
    text = (tmp_path / "small.toml").read_text().replace("t_settle = 0.2", "t_settle = 0.25")
    (tmp_path / "small.toml").write_text(text)
    rows = run_campaign(load_spec(tmp_path / "small.toml"), out, fmu_dir=fmu_dir, n_workers=2, quiet=True)
    assert len(rows) == 4 and len(read_results(out)) == 1 + 4
    assert old[0]["resume_key"] not in {r["resume_key"] for r in rows}
    again = next(r for r in rows if r["case_id"] == old[0]["case_id"])
    assert again["max_abs_after_z"] != old[0]["max_abs_after_z"]  # the new window, not the old row


# ----------------------------------------------------------------------------- Ctrl-C of the real command
SIGINT_SPEC = """
[campaign]
name = "sigint"
t_stop = 1.0
h = 0.001
t_settle = 0.5

[[vary]]
name = "mu"
targets = ["controller.mu_*"]
values = [0.1, 0.2, 0.4, 0.5]
"""
SIGINT_TRIES = int(os.environ.get("QUADFMU_SIGINT_TRIES", "3"))  # 10 for the benchmark in the README


def _quadfmu() -> str:
    exe = Path(sys.executable).with_name("quadfmu")
    return str(exe) if exe.exists() else "quadfmu"


def _gone(pgid: int, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


def _check_files(out: Path, n_cases: int) -> list[dict]:
    """No truncated file under a final name: every ledger line whole, every derived file complete."""
    assert not list(out.glob(".*tmp*")), "a temporary file was left behind"
    assert not (out / FRAGMENTS).exists(), "a ledger line was cut"
    rows = []
    if (out / RESULTS).exists():
        data = (out / RESULTS).read_bytes()
        assert data == b"" or data.endswith(b"\n")
        rows = [json.loads(line) for line in data.splitlines()]
    ids = [r["case_id"] for r in rows]
    assert len(ids) == len(set(ids)), "a case is in the ledger twice"
    if (out / "results.csv").exists():
        with open(out / "results.csv", newline="") as fh:
            assert len(list(csv.DictReader(fh))) == n_cases
    if (out / "summary.md").exists():
        assert (out / "summary.md").read_text().rstrip().endswith("the ledger results.jsonl).")
    for png in out.glob("*.png"):
        assert png.read_bytes().endswith(b"IEND\xaeB`\x82"), f"{png.name} is truncated"
    return rows


@pytest.mark.fmu
def test_ctrl_c_of_the_real_command_loses_nothing_and_a_rerun_completes(fmu_dir, tmp_path):
    """SIGINT to the command's whole process group (as a terminal's Ctrl-C) after a random delay:
    exit 130 within seconds, no process left, no truncated file, no case twice; the rerun ends
    with every case once."""
    spec_path = tmp_path / "sigint.toml"
    spec_path.write_text(SIGINT_SPEC)
    n_cases = len(load_spec(spec_path).cases())
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    rng = random.Random(int(os.environ.get("QUADFMU_SIGINT_SEED", "1")))
    report = []
    whole = None  # s, the shortest whole run seen on this machine (a rerun of every case, or a try that finished)
    for k in range(SIGINT_TRIES):
        out = tmp_path / f"out{k}"
        cmd = [_quadfmu(), "--fmu-dir", str(fmu_dir), "campaign", str(spec_path), "-o", str(out), "--workers", "2"]
        # the first SIGINT early (start-up), the others spread over a whole run, one per stratum
        # (so that start-up, cases in flight, and the summary are all hit)
        delay = (rng.uniform(0.5, 3.0) if whole is None else
                 0.5 + (k - 1 + rng.random()) / max(SIGINT_TRIES - 1, 1) * (whole - 0.5))
        t_start = time.monotonic()
        p = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, env=env,
                             # SIGINT at its default even when this pytest ignores it (started in the background)
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        try:
            p.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGINT)
        t0 = time.monotonic()
        output = p.communicate(timeout=60)[0].decode()
        stop_s = time.monotonic() - t0
        assert p.returncode in (130, 0), output
        if p.returncode == 0:  # it finished before the signal: a whole run is at most this long
            whole = min(whole or math.inf, time.monotonic() - t_start)
        assert "Traceback" not in output, output
        if p.returncode == 130:
            assert "interrupted" in output and stop_s < 15, (stop_s, output)
        assert _gone(p.pid, 10), "a process of the campaign outlived it"
        before = _check_files(out, n_cases)
        t1 = time.monotonic()
        r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=180)
        if not before:  # the rerun ran every case
            whole = min(whole or math.inf, time.monotonic() - t1)
        assert r.returncode == 0, r.stdout + r.stderr
        after = _check_files(out, n_cases)
        assert sorted(x["case_id"] for x in after) == sorted(c.id for c in load_spec(spec_path).cases())
        assert after[:len(before)] == before  # the interrupted run's rows are kept as they were
        report.append((round(delay, 2), p.returncode, round(stop_s, 2), len(before)))
    assert _leftovers(tmp_path) == []
    print(f"SIGINT tries (delay s, exit code, s to exit, cases kept of {n_cases}); whole run {whole:.1f} s:", report)


# ----------------------------------------------------------------------------- exit codes of the command
@pytest.mark.parametrize("outcomes, raises, code", [
    (["converged"] * 4, None, 0),
    (["converged", "diverged", "fmu_error", "bounded"], None, 0),  # results, not failures
    (["fmu_error"] * 4, None, 0),  # no case ran to the end: the figures still draw
    (["converged", "failed", "converged", "converged"], None, 1),  # a case without a result
    (["converged"] * 3, None, 1),  # a case lost
    (None, KeyboardInterrupt, 130),
])
def test_exit_code_of_the_command(tmp_path, monkeypatch, outcomes, raises, code):
    """What `quadfmu campaign` returns for what run_campaign gave (run_campaign itself is
    replaced: its own behaviour is tested above)."""
    import orchestration.campaign.runner as runner_mod
    from orchestration.cli import main

    spec = _spec(tmp_path)

    def fake(spec_, out, **kw):
        if raises:
            raise raises
        rows = []
        for k, (c, o) in enumerate(zip(spec_.cases(), outcomes)):
            row = {"case_id": c.id, **c.axes, "outcome": o, "message": None, "t_end": 0.3}
            if o not in ("fmu_error", "failed"):  # a run that started has metrics
                row.update({f"{m}_{ch}": 0.01 * (k + 1) for m in ("max_abs_after", "iae")
                            for ch in case_mod.CHANNELS})
                row.update({f"transmissions_{ch}": 10 + k for ch in case_mod.CHANNELS})
            rows.append(row)
        return rows

    monkeypatch.setattr(runner_mod, "run_campaign", fake)
    assert main(["campaign", str(tmp_path / "small.toml"), "-o", str(tmp_path / "out"), "--quiet"]) == code
    assert spec.cases()
