"""The study runner (orchestration.study.reproduce) on a shortened run: files, Table 2, metrics, report.

Every expectation is recomputed from the raw CSVs the run wrote; nothing numeric is hard-coded,
so the test holds whichever cases diverge (CFB and DSC did at the time of writing).
"""
from __future__ import annotations

import csv

import numpy as np
import pytest

from orchestration.cli import main
from orchestration.study.reproduce import FIGURES, SCHEMES, TRIGGERS, case_name, reproduce, settle_window
from orchestration.study.results import (CHANNELS, channel_bands, channel_metrics, control_effort, read_csv,
                                   settling_time)

pytestmark = pytest.mark.fmu
T_STOP, H = 1.0, 0.001


@pytest.fixture(scope="module")
def study(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    return out, reproduce(out, fmu_dir=fmu_dir, t_stop=T_STOP, h=H, workers=2, progress=False)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _raw(out, info):
    """The case's raw CSV (complete or partial) as written, and its analysed rows [:-1]."""
    name = case_name(info["scheme"], info["trigger"])
    path = out / "raw" / (f"{name}.csv" if info["outcome"] == "ok" else f"{name}_partial.csv")
    assert path.exists(), path
    res = read_csv(path)
    return path, res[:-1]


def _num(text):
    return None if text == "" else float(text)


def test_every_expected_file_exists(study):
    out, summary = study
    expected = ["REPORT.md", "table2.md", "table2.csv", "metrics.md", "metrics.csv", *FIGURES]
    for name in expected:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(summary["cases"]) == {case_name(s, t) for s in SCHEMES for t in TRIGGERS}
    for info in summary["cases"].values():
        assert info["outcome"] in ("ok", "diverged", "stopped"), info["status"]
        _raw(out, info)
        # the other variant of the file is never left behind
        other = "_partial.csv" if info["outcome"] == "ok" else ".csv"
        assert not (out / "raw" / f"{info['name']}{other}").exists()


def test_table2_counts_are_the_event_sums_of_the_raw_csvs(study):
    out, summary = study
    rows = _rows(out / "table2.csv")
    ours = {(r["scheme"], r["trigger"]): r for r in rows if r["source"] == "ours"}
    assert set(ours) == {(s, t) for s in SCHEMES for t in TRIGGERS}
    for info in summary["cases"].values():
        _, res = _raw(out, info)
        row = ours[(info["scheme"], info["trigger"])]
        assert int(row["samples"]) == len(res)
        assert row["status"] == info["status"]
        for i, ch in enumerate(CHANNELS, start=1):
            assert int(row[ch]) == int(np.sum(res[f"controller.event_{i}"] > 0.5)), (info["name"], ch)
        if info["trigger"] == "time":  # every analysed sample transmits
            assert all(int(row[ch]) == len(res) for ch in CHANNELS)
            if info["outcome"] == "ok":
                assert all(int(row[ch]) == round(T_STOP / H) for ch in CHANNELS)
        if info["outcome"] == "ok":
            assert len(res) == round(T_STOP / H)
    paper = [r for r in rows if r["source"] == "paper"]
    assert {r["trigger"] for r in paper} == {"event", "time"}


def test_metrics_csv_equals_recomputation_from_raw(study):
    out, summary = study
    rows = {(r["scheme"], r["trigger"], r["channel"]): r for r in _rows(out / "metrics.csv")}
    assert len(rows) == len(SCHEMES) * len(TRIGGERS) * 6
    t_settle = settle_window(T_STOP)
    bands = channel_bands()
    for info in summary["cases"].values():
        _, res = _raw(out, info)
        ref = channel_metrics(res, t_settle=t_settle)
        t = res["time"]
        for i, ch in enumerate(CHANNELS, start=1):
            row = rows[(info["scheme"], info["trigger"], ch)]
            assert row["status"] == info["status"]
            for key in ("iae", "ise", "max_abs_after", "rms_after", "min_inter_event", "mean_inter_event"):
                want, got = ref[ch][key], _num(row[key])
                assert (got is None) == (want is None), (info["name"], ch, key)
                if want is not None:
                    assert got == pytest.approx(want, rel=1e-12, abs=1e-15), (info["name"], ch, key)
            assert int(row["transmissions"]) == ref[ch]["transmissions"]
            # max error after convergence, recomputed without channel_metrics
            after = np.abs(res[f"controller.v1_{i}"][t >= t_settle])
            if after.size:
                assert _num(row["max_abs_after"]) == pytest.approx(after.max(), rel=1e-12)
            e2, e1 = control_effort(t, res[f"controller.u_a_{i}"], h=H)
            assert _num(row["effort_u2"]) == pytest.approx(e2, rel=1e-12)
            assert _num(row["effort_abs"]) == pytest.approx(e1, rel=1e-12)
            settle = settling_time(t, res[f"controller.v1_{i}"], bands[ch]) if info["outcome"] == "ok" else None
            assert _num(row["settling_time"]) == (pytest.approx(settle) if settle is not None else None)


def test_report_names_every_case_with_its_status(study):
    out, summary = study
    text = (out / "REPORT.md").read_text()
    for info in summary["cases"].values():
        assert f"| {info['scheme']} {info['trigger']} | {info['status']} |" in text
    for s in SCHEMES:
        assert s in text
    assert text.count("**Verdict:") == 3
    for name in FIGURES:
        assert f"({name})" in text


def test_settling_time_definition():
    t = np.arange(6) * 0.1
    assert settling_time(t, np.array([1.0, 0.0, 1.0, 0.01, 0.0, 0.02]), 0.05) == pytest.approx(0.3)
    assert settling_time(t, np.zeros(6), 0.05) == 0.0
    assert settling_time(t, np.array([0, 0, 0, 0, 0, 1.0]), 0.05) is None
    assert settling_time(t, np.array([0, 0, np.nan, 0, 0, 0]), 0.05) == pytest.approx(0.3)


def test_cli_reproduce_exits_zero_and_prints_summary(fmu_dir, tmp_path, capsys):
    code = main(["--fmu-dir", str(fmu_dir), "reproduce", "--output", str(tmp_path / "r"), "--stop-time", "0.05",
                 "--workers", "2", "--schemes", "FTCFB,CFB", "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0
    assert (tmp_path / "r" / "REPORT.md").is_file()
    assert "FTCFB event" in printed and "CFB time" in printed and "report:" in printed


def test_comparison_study_runs_in_its_own_setting(fmu_dir, tmp_path):
    """The scheme comparison runs with its own step and controller overrides, in its own folder,
    and the main report carries its claim (3') and case statuses."""
    setting = {"h": 0.0005, "controller": {"thrust_floor": 0.0}, "schemes": ("FTCFB", "CFB"),
               "triggers": ("event",)}
    out = reproduce(tmp_path, fmu_dir=fmu_dir, t_stop=0.2, h=H, schemes=("FTCFB",), triggers=("event",),
                    workers=2, progress=False, comparison=setting)
    sub = out["comparison"]
    assert (tmp_path / "comparison" / "REPORT.md").exists()
    assert set(sub["cases"]) == {"FTCFB_event", "CFB_event"}
    for info in sub["cases"].values():
        path, res = _raw(tmp_path / "comparison", info)
        if info["outcome"] == "ok":
            assert len(res) == round(0.2 / 0.0005)  # the comparison's own step
    report = (tmp_path / "REPORT.md").read_text()
    assert "Scheme comparison" in report and sub["claims"][2]["verdict"] in report
    for info in sub["cases"].values():
        assert f"| {info['scheme']} {info['trigger']} | {info['status']} |" in report


def test_report_gives_both_profiles_over_perturbed_runs(fmu_dir, tmp_path):
    """With spread_runs > 0, REPORT.md tabulates the paper profile (this study's step) and the
    flight profile (its own 5 ms) as median [min, max] over that many perturbed runs per mode,
    and spread/<profile>/spread.json holds them."""
    import json

    out = reproduce(tmp_path, fmu_dir=fmu_dir, t_stop=0.2, h=H, schemes=("FTCFB",), triggers=("event",),
                    workers=2, progress=False, spread_runs=2)
    report = (tmp_path / "REPORT.md").read_text()
    assert "## Counts and errors over perturbed runs" in report
    for profile, h in (("paper", H), ("flight", 0.005)):
        data = json.loads((tmp_path / "spread" / profile / "spread.json").read_text())
        assert data["runs"] == 2 and data["h"] == h and data["profile"] == profile
        assert set(data["modes"]) == {"event", "time"}
        assert f"### {profile}" in report and f"{profile} profile: 2 runs per trigger mode" in report
        assert out["spread"][profile]["modes"]["event"]["finished"] == 2
