"""results.py (CSV, metrics, summary, tables) and plots.py on a synthetic result.

The synthetic run has known answers: v1_i = a_i cos(2 pi t) sampled at h = 0.01 s over 0..20 s
(whole periods, so max, RMS and ISE after/over whole periods are known in closed form) and
hand-written event patterns with known inter-event times. Files go only into tmp_path.
"""
import json
import math

import numpy as np
import pytest
from matplotlib.figure import Figure

from orchestration.study import plots
from orchestration.study import results as results_module
from orchestration.study.results import (CHANNELS, PAPER_TABLE2, atomic_path, channel_metrics, format_table,
                                   read_csv, savefig_atomic, summary, transmission_rows, write_csv)

H, N = 0.01, 2001
AMPL = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
# Channel 1: irregular events (sample indices); channels 2..5: periodic; channel 6: one event.
EVENTS_1 = [0, 3, 10, 11, 50, 200, 2000]
PERIOD = {2: 7, 3: 20, 4: 50, 5: 400}
EVENTS_6 = [0]


def _event_indices(i):
    if i == 1:
        return EVENTS_1
    if i == 6:
        return EVENTS_6
    return list(range(0, N, PERIOD[i]))


def make_result(*, full=True):
    t = np.arange(N) * H
    names = ["time"]
    names += [f"plant.{c}" for c in CHANNELS]
    names += [f"controller.{c}_d" for c in CHANNELS]
    names += [f"controller.v1_{i}" for i in range(1, 7)]
    if full:
        names += [f"plant.{c}_dot" for c in CHANNELS]
        for base in ("u_a", "beta", "event", "n_tx", "Lambda_hat"):
            names += [f"controller.{base}_{i}" for i in range(1, 7)]
        names += [f"controller.Gamma_hat_{j}" for j in range(1, 4)]
        names += ["controller.tau_T"]
    r = np.zeros(N, dtype=[(n, np.float64) for n in names])
    r["time"] = t
    for i, c in enumerate(CHANNELS, start=1):
        ref = 0.5 * np.sin(0.3 * t + i)
        v1 = AMPL[i - 1] * np.cos(2 * np.pi * t)
        r[f"controller.{c}_d"] = ref
        r[f"controller.v1_{i}"] = v1
        r[f"plant.{c}"] = ref + v1
        if full:
            ev = np.zeros(N)
            ev[_event_indices(i)] = 1.0
            beta = -2.0 * v1
            r[f"controller.beta_{i}"] = beta
            r[f"controller.event_{i}"] = ev
            r[f"controller.n_tx_{i}"] = np.cumsum(ev)
            # Zero-order hold of beta at the events, as the trigger does.
            held = np.maximum.accumulate(np.where(ev > 0, np.arange(N), 0))
            r[f"controller.u_a_{i}"] = beta[held]
            r[f"controller.Lambda_hat_{i}"] = 1.0 - np.exp(-t / (i + 1))
    if full:
        for j in range(1, 4):
            r[f"controller.Gamma_hat_{j}"] = 0.1 * j * np.tanh(t)
        r["controller.tau_T"] = 19.6 + 0.1 * np.sin(t)
    return r


@pytest.fixture(scope="module")
def result():
    return make_result()


# --------------------------------------------------------------------------- CSV

def test_csv_round_trip_is_exact(result, tmp_path):
    r = result.copy()
    # Values that need all 17 digits, extremes and non-finite ones must survive too.
    r["controller.tau_T"][:5] = [1.0 / 3.0, 1e-300, -0.0, np.nan, -np.inf]
    path = write_csv(r, tmp_path / "run.csv")
    back = read_csv(path)
    assert back.dtype.names == r.dtype.names
    for n in r.dtype.names:
        assert np.array_equal(back[n], r[n], equal_nan=True), n


@pytest.mark.parametrize("interruption", [KeyboardInterrupt, OSError])
def test_interrupted_csv_write_leaves_the_old_file_and_no_temporary(result, tmp_path, monkeypatch, interruption):
    """write_csv interrupted half-way (Ctrl-C, a full disk): the final name keeps the previous
    complete file, and the temporary file is gone."""
    path = write_csv(result[:10], tmp_path / "run.csv")
    before = path.read_bytes()
    real = np.savetxt

    def half_then_fail(fh, data, **kw):
        real(fh, data[: len(data) // 2], **kw)
        fh.flush()
        raise interruption("interrupted half-way")

    monkeypatch.setattr(results_module.np, "savetxt", half_then_fail)
    with pytest.raises(interruption):
        write_csv(result, path)
    assert path.read_bytes() == before
    assert sorted(q.name for q in tmp_path.iterdir()) == ["run.csv"]


def test_atomic_path_renames_only_a_complete_file(result, tmp_path):
    target = tmp_path / "sub" / "fig.png"
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent and tmp.suffix == ".png" and tmp != target
        tmp.write_bytes(b"x")
        assert not target.exists()  # nothing under the final name until the block ends
    assert target.read_bytes() == b"x"
    savefig_atomic(plots.plot_errors(result), target, dpi=50)  # the format comes from the suffix
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(q.name for q in target.parent.iterdir()) == ["fig.png"]


def test_csv_loadable_by_genfromtxt_and_pandas(result, tmp_path):
    path = write_csv(result, tmp_path / "run.csv")
    g = np.genfromtxt(path, delimiter=",", names=True, deletechars=set())
    assert g.dtype.names == result.dtype.names
    assert np.array_equal(g["controller.v1_3"], result["controller.v1_3"])
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(path)
    assert list(df.columns) == list(result.dtype.names)
    assert np.array_equal(df["time"].to_numpy(), result["time"])


def test_csv_single_row(result, tmp_path):
    back = read_csv(write_csv(result[:1], tmp_path / "one.csv"))
    assert back.shape == (1,) and back.dtype.names == result.dtype.names


# --------------------------------------------------------------------------- metrics

def test_error_metrics_match_closed_form(result):
    m = channel_metrics(result, t_settle=12.0)
    assert list(m) == list(CHANNELS)
    t = result["time"]
    for i, c in enumerate(CHANNELS, start=1):
        a = AMPL[i - 1]
        # t = 12.0 .. 20.0 is 801 samples over 8 whole periods; cos = +-1 at the integers.
        assert m[c]["max_abs_after"] == pytest.approx(a, rel=1e-12)
        # sum of cos^2 over 8 periods of 100 samples is 400, plus cos^2(2 pi 20) = 1.
        assert m[c]["rms_after"] == pytest.approx(a * math.sqrt(401 / 801), rel=1e-12)
        # Trapezoid of a periodic signal over whole periods is exact: int a^2 cos^2 = 10 a^2.
        assert m[c]["ise"] == pytest.approx(10 * a * a, rel=1e-12)
        # |cos| has kinks at the zero crossings, so the trapezoid is only close here.
        assert m[c]["iae"] == pytest.approx(40 * a / math.pi, rel=1e-3)
        v1 = result[f"controller.v1_{i}"]
        y = np.abs(v1)  # the trapezoid rule written out (results.py calls np.trapezoid)
        assert m[c]["iae"] == pytest.approx(float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))), rel=1e-12)


def test_event_metrics_match_known_pattern(result):
    m = channel_metrics(result)
    gaps1 = np.diff(np.array(EVENTS_1) * H)
    assert m["phi"]["transmissions"] == len(EVENTS_1) == m["phi"]["n_tx_final"]
    assert m["phi"]["min_inter_event"] == pytest.approx(0.01, rel=1e-9)
    assert m["phi"]["mean_inter_event"] == pytest.approx(gaps1.mean(), rel=1e-12)
    assert m["phi"]["mean_inter_event"] == pytest.approx(20.0 / 6, rel=1e-12)
    for i, period in PERIOD.items():
        c = CHANNELS[i - 1]
        assert m[c]["transmissions"] == len(range(0, N, period))
        assert m[c]["min_inter_event"] == pytest.approx(period * H, rel=1e-9)
    # One event only: no inter-event time, reported as None (not NaN).
    assert m["y"]["transmissions"] == 1
    assert m["y"]["min_inter_event"] is None and m["y"]["mean_inter_event"] is None


def test_metrics_without_event_fields_and_late_settle():
    m = channel_metrics(make_result(full=False), t_settle=1e3)
    assert m["z"]["transmissions"] is None and m["z"]["max_abs_after"] is None
    assert m["z"]["ise"] == pytest.approx(10 * AMPL[3] ** 2, rel=1e-12)


def test_events_from_counter_when_event_field_missing(result):
    names = [n for n in result.dtype.names if not n.startswith("controller.event_")]
    m = channel_metrics(result[names])
    assert m["phi"]["transmissions"] == len(EVENTS_1)
    assert m["phi"]["min_inter_event"] == pytest.approx(0.01, rel=1e-9)


def test_summary_is_plain_json(result):
    s = summary(result, t_settle=12.0,
                extra={"h": np.float64(H), "n": np.int64(3), "bad": float("nan"), "v": np.arange(3)})
    text = json.dumps(s, allow_nan=False)  # raises on NaN/inf or numpy types
    back = json.loads(text)
    assert back["n_samples"] == N and back["step"] == pytest.approx(H)
    assert back["duration"] == pytest.approx(20.0)
    assert back["extra"] == {"h": H, "n": 3, "bad": None, "v": [0, 1, 2]}
    assert back["channels"]["phi"]["transmissions"] == len(EVENTS_1)


# --------------------------------------------------------------------------- table

def test_format_table_aligned(result):
    rows = transmission_rows(result, time_triggered_count=N)
    assert [r["paper"] for r in rows] == list(PAPER_TABLE2)
    rows[5]["time"] = None
    text = format_table(rows, ["channel", ("event", "event-trig."), ("time", "time-trig."),
                               ("paper", "paper Tab. 2")])
    lines = text.splitlines()
    assert len(lines) == 2 + 6
    assert lines[0].split() == ["channel", "event-trig.", "time-trig.", "paper", "Tab.", "2"]
    assert set(lines[1].replace(" ", "")) == {"-"}
    # Numbers right-aligned: every count ends in the same column as its header.
    end = lines[0].index("event-trig.") + len("event-trig.")
    assert all(ln[:end].endswith(str(r["event"])) for ln, r in zip(lines[2:], rows))
    assert lines[-1].split()[2] == "-"
    assert "1636" in text and "712" in text


def test_format_table_floats():
    text = format_table([{"c": "phi", "e": 1.23456789e-3}, {"c": "z", "e": float("nan")}],
                        [("c", "ch"), ("e", "max|v1|", "{:.3e}")])
    assert "1.235e-03" in text and text.splitlines()[-1].split() == ["z", "-"]


# --------------------------------------------------------------------------- plots

@pytest.mark.parametrize("func,n_axes", [
    (plots.plot_tracking, 6), (plots.plot_errors, 6), (plots.plot_controls, 6),
    (plots.plot_transmissions, 1), (plots.plot_adaptive, 2)])
def test_plot_functions_return_figures(result, func, n_axes):
    fig = func(result)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == n_axes
    # Drawing into a given figure replaces its content instead of adding to it.
    assert func(result, fig=fig) is fig and len(fig.axes) == n_axes


def test_plots_tolerate_missing_fields():
    r = make_result(full=False)
    for func in (plots.plot_tracking, plots.plot_errors, plots.plot_controls,
                 plots.plot_transmissions, plots.plot_adaptive):
        assert isinstance(func(r), Figure)


def test_transmission_bars(result):
    fig = plots.plot_transmissions(result, time_triggered_count=N)
    ax = fig.axes[0]
    assert len(ax.patches) == 18  # ours, time-triggered, paper for each of six channels
    assert len(fig.legends[0].get_texts()) == 3


def test_save_all_writes_pngs(result, tmp_path):
    paths = plots.save_all(result, tmp_path / "fig", prefix="run_", time_triggered_count=N)
    assert len(paths) == 5
    for p in paths:
        assert p.parent == tmp_path / "fig" and p.name.startswith("run_")
        data = p.read_bytes()
        assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"
