"""Reproduce the paper's simulation study (Sect. 5) through the FMUs: runs, figures, tables, report.

reproduce() runs the matrix scheme x trigger in parallel worker processes, writes each run as
soon as it ends (raw/<scheme>_<trigger>.csv, or _partial.csv for a run that stopped early),
then the paper's figures, Table 2, per-channel metrics and REPORT.md with the paper's three
claims judged from the numbers. A run that diverges is an outcome, not an error. The event-
triggered loop is chaotic, so with spread_runs > 0 REPORT.md also gives the counts and errors of
the paper profile and of the flight profile as a median and [min, max] over perturbed runs
(orchestration/study/spread.py; spread/<profile>/spread.{json,md}).

As in `quadfmu simulate`, the last row of a result (the sample at t_stop, or the sample at
which a run failed) is never applied: counts and metrics cover result[:-1].
"""
from __future__ import annotations

import logging
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..fmi.build import build
from ..fmi.fmuinstance import FmuError
from ..fmi.master import Interrupted, SimulationError
from .results import (CHANNELS, channel_bands, markdown_table, read_csv, savefig_atomic, study_metrics,
                      write_csv, write_rows_csv, write_text_atomic)
from .scenario import PAPER_TABLE2_ETC, PAPER_TABLE2_TTC, Scenario, run_closed_loop, settle_window

log = logging.getLogger(__name__)

SCHEMES = ("FTCFB", "CFB", "DSC")
TRIGGERS = ("event", "time")
PAPER_H = 0.005  # s, the paper's step implied by Table 2 (4000 samples in 20 s)
# The only setting tried in which FTCFB, CFB and DSC all survive the paper's start-up
# (docs/DEPARTURES.md, "Thrust floor and the baselines"): Fig. 8 is judged here.
COMPARISON = {"h": 0.0005, "controller": {"thrust_floor": 0.0}, "schemes": SCHEMES, "triggers": ("event",)}
METRIC_KEYS = ("iae", "ise", "rms_after", "max_abs_after", "settling_time", "effort_u2",
               "effort_abs", "transmissions", "min_inter_event", "mean_inter_event")


def case_name(scheme: str, trigger: str) -> str:
    return f"{scheme}_{trigger}"


# --------------------------------------------------------------------------- one case (worker)

def run_case(scheme: str, trigger: str, *, t_stop: float, h: float, fmu_dir: str,
             raw_dir: str, controller: dict | None = None) -> dict[str, Any]:
    """Run one case and write its CSV; never raises for a run that stops early.

    outcome: "ok", "diverged" (a bound was crossed: SimulationError with a channel),
    "stopped" (an FMU error during the run) or "error" (nothing to record, e.g. a refused
    parameter at initialization)."""
    name = case_name(scheme, trigger)
    raw = Path(raw_dir)
    for stale in (raw / f"{name}.csv", raw / f"{name}_partial.csv"):
        stale.unlink(missing_ok=True)
    sc = Scenario(t_stop=t_stop, h=h, controller={**(controller or {}), "scheme": scheme, "trigger": trigger})
    info: dict[str, Any] = {"scheme": scheme, "trigger": trigger, "name": name, "csv": None,
                            "t_fail": None, "channel": None, "message": None}
    t0 = time.perf_counter()
    try:
        res = run_closed_loop(sc, fmu_dir=fmu_dir, build_missing=False)
        info.update(outcome="ok", status="ok")
    except Interrupted as e:  # Ctrl-C reached this worker too: keep its rows (the parent stops)
        res = e.result
        info.update(outcome="interrupted", status=str(e), message=str(e))
    except SimulationError as e:
        res = e.result
        info.update(t_fail=float(e.time), channel=e.channel, message=str(e))
        if e.channel:
            info.update(outcome="diverged", status=f"diverged at t = {e.time:.6g} s ({e.channel})")
        else:
            info.update(outcome="stopped",
                        status=f"stopped at t = {e.time:.6g} s (FMU error: {str(e).splitlines()[0][:120]})")
    except FmuError as e:
        res = None
        info.update(outcome="error", status=f"error: {str(e).splitlines()[0][:160]}", message=str(e))
    info["wall_s"] = time.perf_counter() - t0
    if res is not None:
        suffix = "" if info["outcome"] == "ok" else "_partial"
        info["csv"] = str(write_csv(res, raw / f"{name}{suffix}.csv"))
        info["rows"] = int(len(res))
    return info


# --------------------------------------------------------------------------- the matrix

class _Reporter:
    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled = total, enabled
        self.counts = {"ok": 0, "failed": 0}
        self.t0 = time.perf_counter()

    def say(self, text: str) -> None:
        # progress=False still leaves it to --verbose (DEBUG)
        log.log(logging.INFO if self.enabled else logging.DEBUG, "[reproduce] %s", text)

    def finished(self, info: dict) -> None:
        self.counts["ok" if info["outcome"] == "ok" else "failed"] += 1
        done = sum(self.counts.values())
        self.say(f"{info['scheme']}/{info['trigger']}: {info['status']} "
                 f"({info.get('wall_s', 0.0):.1f} s wall)")
        self.say(f"  cases: {self.counts['ok']} ok, {self.counts['failed']} failed, "
                 f"{self.total - done} remaining; elapsed {time.perf_counter() - self.t0:.1f} s")


def run_matrix(out_dir: Path, *, fmu_dir: str, t_stop: float, h: float, schemes: Sequence[str],
               triggers: Sequence[str], workers: int, progress: bool,
               controller: dict | None = None) -> dict[str, dict]:
    """Run every (scheme, trigger) in a spawn process pool; returns {case name: info}."""
    raw = out_dir / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    cases = [(s, tr) for s in schemes for tr in triggers]
    rep = _Reporter(len(cases), progress)
    rep.say(f"{len(cases)} cases ({t_stop:g} s at h = {h:g} s) on {workers} worker process(es)")
    infos: dict[str, dict] = {}
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=max(1, workers), mp_context=ctx) as pool:
        futures = {pool.submit(run_case, s, tr, t_stop=t_stop, h=h, fmu_dir=str(fmu_dir),
                               raw_dir=str(raw), controller=controller): (s, tr) for s, tr in cases}
        try:
            for fut in as_completed(futures):
                s, tr = futures[fut]
                try:
                    info = fut.result()
                except Exception as e:  # a worker that crashed or raised something unexpected
                    info = {"scheme": s, "trigger": tr, "name": case_name(s, tr), "csv": None,
                            "outcome": "error", "status": f"error: {type(e).__name__}: {e}",
                            "t_fail": None, "channel": None, "message": repr(e), "wall_s": float("nan")}
                infos[info["name"]] = info
                rep.finished(info)
        except KeyboardInterrupt:  # Ctrl-C: start no further case (the running ones stop at their next step)
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    rep.say(f"all {len(cases)} cases finished in {time.perf_counter() - rep.t0:.1f} s")
    return {case_name(s, tr): infos[case_name(s, tr)] for s, tr in cases}  # matrix order


# --------------------------------------------------------------------------- analysis

def analyse(infos: dict[str, dict], *, t_stop: float, h: float, bands: dict[str, float]) -> dict:
    """Read each case's CSV back; per-case metrics on result[:-1]. Returns {name: case dict}."""
    t_settle = settle_window(t_stop)
    cases = {}
    for name, info in infos.items():
        case = dict(info)
        res = read_csv(info["csv"])[:-1] if info.get("csv") else None
        case["result"] = res
        case["samples"] = int(len(res)) if res is not None else 0
        case["t_end"] = float(res["time"][-1]) if res is not None and len(res) else None
        case["metrics"] = study_metrics(res, t_settle=t_settle, bands=bands, h=h) if res is not None else None
        if case["metrics"] and info["outcome"] != "ok":
            for m in case["metrics"].values():
                m["settling_time"] = None  # "stays in the band" is meaningless for a run cut short
        cases[name] = case
    return cases


def table2_rows(cases: dict, *, t_stop: float, h: float) -> list[dict[str, Any]]:
    """Transmissions per channel for every case, then the paper's two rows."""
    rows = []
    for case in cases.values():
        m = case["metrics"]
        counts = {ch: (m[ch]["transmissions"] if m else None) for ch in CHANNELS}
        rows.append({"source": "ours", "scheme": case["scheme"], "trigger": case["trigger"],
                     "t_stop": t_stop, "h": h, "samples": case["samples"], **counts,
                     "total": sum(v for v in counts.values() if v is not None) if m else None,
                     "status": case["status"]})
    n_paper = int(round(20.0 / PAPER_H))
    rows.append({"source": "paper", "scheme": "FTCFB", "trigger": "event", "t_stop": 20.0, "h": PAPER_H,
                 "samples": n_paper, **dict(zip(CHANNELS, PAPER_TABLE2_ETC)),
                 "total": sum(PAPER_TABLE2_ETC), "status": "Table 2"})
    rows.append({"source": "paper", "scheme": "FTCFB", "trigger": "time", "t_stop": 20.0, "h": PAPER_H,
                 "samples": n_paper, **{ch: PAPER_TABLE2_TTC for ch in CHANNELS},
                 "total": 6 * PAPER_TABLE2_TTC, "status": "Table 2"})
    return rows


def metrics_rows(cases: dict) -> list[dict[str, Any]]:
    rows = []
    for case in cases.values():
        for ch in CHANNELS:
            m = (case["metrics"] or {}).get(ch, {})
            rows.append({"scheme": case["scheme"], "trigger": case["trigger"], "channel": ch,
                         "status": case["status"], "t_end": case["t_end"], "band": m.get("band"),
                         **{k: m.get(k) for k in METRIC_KEYS}})
    return rows


# --------------------------------------------------------------------------- figures

FIGURES = {
    "fig2_tracking.png": "outputs vs references of the six channels (paper Fig. 2)",
    "fig3_adaptive.png": "adaptive estimates Lambda_hat_i and Gamma_hat_i (paper Fig. 3)",
    "fig4_attitude_controls.png": "event-triggered controls u_a of phi, theta, psi (paper Fig. 4)",
    "fig5_attitude_intervals.png": "inter-event intervals of phi, theta, psi (paper Fig. 5)",
    "fig6_position_controls.png": "event-triggered controls u_a of z, x, y (paper Fig. 6)",
    "fig7_position_intervals.png": "inter-event intervals of z, x, y (paper Fig. 7)",
    "fig8_scheme_errors.png": "tracking errors v1 of FTCFB, CFB and DSC, event-triggered (paper Fig. 8)",
}


def with_references(result: np.ndarray) -> np.ndarray:
    """The result plus controller.psi_d, z_d, x_d, y_d of the Sect. 5 reference (an external input
    of the controller, so not among its recorded outputs) for the tracking figure."""
    from .scenario import reference_inputs

    t = np.asarray(result["time"], dtype=float)
    ref = [reference_inputs(float(tk)) for tk in t]
    keys = [k for k in (ref[0] if ref else {}) if not k.endswith("_dot") and k not in result.dtype.names]
    out = np.empty(len(result), dtype=result.dtype.descr + [(k, "f8") for k in keys])
    for n in result.dtype.names:
        out[n] = result[n]
    for k in keys:
        out[k] = [r[k] for r in ref]
    return out


def _main_case(cases: dict):
    """The FTCFB event-triggered run, else the first case with data (figures 2-7)."""
    preferred = cases.get(case_name("FTCFB", "event"))
    if preferred and preferred["result"] is not None:
        return preferred
    return next((c for c in cases.values() if c["result"] is not None), None)


def write_figures(cases: dict, out_dir: Path, *, dpi: int = 150) -> dict[str, str]:
    """The paper's figures as PNGs; returns {file name: caption} of those written."""
    from .plots import (ATTITUDE, POSITION, plot_adaptive, plot_channel_controls, plot_inter_event,
                        plot_scheme_errors, plot_tracking)

    written = {}
    main = _main_case(cases)
    if main is not None:
        res, tag = main["result"], f"{main['scheme']}, {main['trigger']}-triggered"
        makers = {
            "fig2_tracking.png": lambda: plot_tracking(with_references(res)),
            "fig3_adaptive.png": lambda: plot_adaptive(res),
            "fig4_attitude_controls.png": lambda: plot_channel_controls(
                res, channels=ATTITUDE, title=f"Control laws of the attitude subsystem ({tag})"),
            "fig5_attitude_intervals.png": lambda: plot_inter_event(
                res, channels=ATTITUDE, title=f"Triggering intervals, attitude subsystem ({tag})"),
            "fig6_position_controls.png": lambda: plot_channel_controls(
                res, channels=POSITION, title=f"Control laws of the position subsystem ({tag})"),
            "fig7_position_intervals.png": lambda: plot_inter_event(
                res, channels=POSITION, title=f"Triggering intervals, position subsystem ({tag})"),
        }
        for fname, make in makers.items():
            savefig_atomic(make(), out_dir / fname, dpi=dpi)
            written[fname] = FIGURES[fname] + ("" if main["name"] == "FTCFB_event" else f" [from {tag}]")
    trig = "event" if any(c["trigger"] == "event" for c in cases.values()) else \
        next(iter(cases.values()))["trigger"]
    group = {c["scheme"]: c for c in cases.values() if c["trigger"] == trig and c["result"] is not None}
    if group:
        fig = plot_scheme_errors({s: c["result"] for s, c in group.items()},
                                 stopped={s: c["t_fail"] for s, c in group.items() if c["outcome"] != "ok"})
        savefig_atomic(fig, out_dir / "fig8_scheme_errors.png", dpi=dpi)
        written["fig8_scheme_errors.png"] = FIGURES["fig8_scheme_errors.png"].replace("event", trig)
    return written


# --------------------------------------------------------------------------- entry point

def reproduce(out_dir, *, fmu_dir="fmus", t_stop: float = 20.0, h: float = 0.001,
              schemes: Sequence[str] = SCHEMES, triggers: Sequence[str] = TRIGGERS, workers: int = 2,
              progress: bool = True, angle_band: float = 0.05, position_band: float = 0.1,
              ratio_max: float = 0.5, loss_factor: float = 2.0, controller: dict | None = None,
              comparison: dict | None = None, spread_runs: int = 0) -> dict[str, Any]:
    """Run the study matrix through the FMUs and write figures, Table 2, metrics and REPORT.md.

    Bands [rad, m] define settling and the tracking verdicts; ratio_max is the largest
    event/time transmission ratio that counts as "well below", loss_factor the largest
    event/time error ratio that counts as "no large loss" (assess_claims).
    controller: extra controller parameters for every case. comparison: a second study of the
    schemes in its own setting (COMPARISON: the only setting in which all three survive,
    docs/DEPARTURES.md), written to out_dir/comparison and summarised in REPORT.md.
    spread_runs: runs per trigger mode of the paper profile (this study's t_stop, h and
    controller overrides, FTCFB) and of the flight profile (its own step) with eta0 perturbed by
    1e-9, written to out_dir/spread/ and tabulated in REPORT.md; 0: none.
    Returns {"out_dir", "report", "files", "cases" (name -> info without the arrays),
    "table2", "metrics", "claims", "wall_time_s", "comparison", "spread" (profile -> spread)}."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    unknown = [s for s in schemes if s not in SCHEMES] + [t for t in triggers if t not in TRIGGERS]
    if unknown:
        raise ValueError(f"unknown scheme/trigger {unknown}; choose from {SCHEMES} and {TRIGGERS}")
    build(fmu_dir, log=lambda m: log.log(logging.INFO if progress else logging.DEBUG, "[reproduce] %s", m))
    infos = run_matrix(out, fmu_dir=str(fmu_dir), t_stop=t_stop, h=h, schemes=tuple(schemes),
                       triggers=tuple(triggers), workers=workers, progress=progress,
                       controller=controller)
    bands = channel_bands(angle_band=angle_band, position_band=position_band)
    cases = analyse(infos, t_stop=t_stop, h=h, bands=bands)
    figures = write_figures(cases, out)
    t2, mrows = table2_rows(cases, t_stop=t_stop, h=h), metrics_rows(cases)
    claims = assess_claims(cases, bands=bands, t_stop=t_stop, ratio_max=ratio_max, loss_factor=loss_factor)
    sub = None
    if comparison:
        sub = reproduce(out / "comparison", fmu_dir=fmu_dir, t_stop=t_stop, workers=workers,
                        progress=progress, angle_band=angle_band, position_band=position_band,
                        ratio_max=ratio_max, loss_factor=loss_factor, **comparison)
    report = dict(cases=cases, table2=t2, metrics=mrows, claims=claims, figures=figures, t_stop=t_stop, h=h,
                  bands=bands, t_settle=settle_window(t_stop), controller=controller,
                  comparison=sub and (comparison, sub))
    # the report of the finished matrix first, so that a Ctrl-C during the spreads loses none of it
    files = write_tables_and_report(out, wall_time_s=time.perf_counter() - t_start, **report)
    spreads = {}
    if spread_runs > 0:
        spreads = run_spreads(out / "spread", fmu_dir=str(fmu_dir), t_stop=t_stop, h=h, runs=spread_runs,
                              workers=workers, controller=controller)
        files = write_tables_and_report(out, wall_time_s=time.perf_counter() - t_start, spreads=spreads, **report)
    wall = time.perf_counter() - t_start
    return {"out_dir": str(out), "report": str(out / "REPORT.md"),
            "files": [str(p) for p in files] + [str(out / f) for f in figures],
            "cases": {n: {k: v for k, v in c.items() if k != "result"} for n, c in cases.items()},
            "table2": t2, "metrics": mrows, "claims": claims, "wall_time_s": wall, "comparison": sub,
            "spread": spreads}


def run_spreads(folder: Path, *, fmu_dir: str, t_stop: float, h: float, runs: int, workers: int,
                controller: dict | None = None) -> dict[str, dict]:
    """The paper profile (as this study runs it) and the flight profile (at its own step), each
    over `runs` perturbed runs per trigger mode; written to folder/<profile>/."""
    from . import spread as S
    from .profiles import scenario

    out = {}
    for profile, kw in (("paper", {"h": h, "controller": controller or {}}), ("flight", {})):
        base = scenario(profile, t_stop=t_stop, **kw)
        out[profile] = S.spread(base, fmu_dir=fmu_dir, runs=runs, workers=workers)
        S.write(out[profile], folder / profile)
    return out


# --------------------------------------------------------------------------- the paper's claims

def _fmt(x, spec="{:.3g}") -> str:
    return "n/a" if x is None or not np.isfinite(x) else spec.format(x)


def _ok(cases: dict, scheme: str, trigger: str):
    c = cases.get(case_name(scheme, trigger))
    return c if c is not None and c["outcome"] == "ok" and c["metrics"] else None


def _claim_tracking(cases, bands, t_settle):
    runs = [c for c in (_ok(cases, "FTCFB", tr) for tr in TRIGGERS) if c is not None]
    ev = []
    if not runs:
        return "not assessable (no complete FTCFB run)", ev
    verdict = None
    for c in runs:
        m = c["metrics"]
        inside = [ch for ch in CHANNELS if m[ch]["max_abs_after"] is not None
                  and m[ch]["max_abs_after"] <= bands[ch]]
        outside = [ch for ch in CHANNELS if ch not in inside]
        ev.append(f"FTCFB {c['trigger']}-triggered, largest |v1| for t >= {t_settle:g} s: " + ", ".join(
            f"{ch} {_fmt(m[ch]['max_abs_after'])} (band {bands[ch]:g})" for ch in CHANNELS)
            + f" -> {len(inside)}/6 channels within their band")
        if verdict is None:  # the first run (event-triggered when present) decides
            verdict = ("confirmed" if not outside else
                       "refuted" if not inside else
                       f"partly confirmed ({', '.join(inside)} within the band; {', '.join(outside)} not)")
            verdict += f" [{c['trigger']}-triggered]"
    from plant_fmu.parameters import PlantParameters

    onset = max(PlantParameters().b_onset)
    if t_settle < onset:
        ev.append(f"note: the window t >= {t_settle:g} s starts before the last bias fault ({onset:g} s); "
                  "only the loss of effectiveness (from t = 0) is active in all of it")
    return verdict, ev


def _claim_triggering(cases, bands, schemes, ratio_max, loss_factor):
    ev, verdict = [], None
    for s in ("FTCFB",) + tuple(x for x in schemes if x != "FTCFB"):
        e, t = _ok(cases, s, "event"), _ok(cases, s, "time")
        if e is None or t is None:
            if s in schemes:
                ev.append(f"{s}: no pair of complete event/time runs "
                          f"({', '.join(cases[case_name(s, tr)]['status'] for tr in TRIGGERS if case_name(s, tr) in cases)})")
            continue
        me, mt = e["metrics"], t["metrics"]
        pct = {ch: 100 * me[ch]["transmissions"] / mt[ch]["transmissions"] for ch in CHANNELS}
        ratio = {ch: pct[ch] / 100 for ch in CHANNELS}
        cut = [ch for ch in CHANNELS if ratio[ch] <= ratio_max]
        err = {ch: (me[ch]["max_abs_after"], mt[ch]["max_abs_after"]) for ch in CHANNELS}
        lossy = [ch for ch, (a, b) in err.items()
                 if a is None or b is None or not (a <= bands[ch] or a <= loss_factor * b)]
        tot = 100 * sum(me[ch]["transmissions"] for ch in CHANNELS) / sum(mt[ch]["transmissions"] for ch in CHANNELS)
        ev.append(f"{s}: event/time transmissions " + ", ".join(f"{ch} {pct[ch]:.1f} %" for ch in CHANNELS)
                  + f" (all channels {tot:.1f} %)")
        ev.append(f"{s}: largest |v1| after convergence, event vs time: " + ", ".join(
            f"{ch} {_fmt(a)} vs {_fmt(b)}" for ch, (a, b) in err.items())
                  + "; IAE ratio event/time: " + ", ".join(
            f"{ch} {_fmt(me[ch]['iae'] / mt[ch]['iae'] if mt[ch]['iae'] else None)}" for ch in CHANNELS))
        if verdict is None:
            if len(cut) == 6 and not lossy:
                verdict = "confirmed"
            elif not cut:
                verdict = "refuted (no channel transmits at most " f"{100 * ratio_max:g} % of time triggering)"
            else:
                head = (f"transmissions cut to <= {100 * ratio_max:g} % of time triggering on "
                        + ("all channels" if len(cut) == 6 else ", ".join(cut)))
                verdict = f"partly confirmed: {head}" + (f", but tracking degrades on {', '.join(lossy)}"
                                                         if lossy else "")
            verdict += f" [{s}]"
    ev.append(f"rule: 'well below' = event/time count <= {ratio_max:g}; 'no large loss' = event-triggered "
              f"largest error within the band or <= {loss_factor:g} x the time-triggered one")
    return verdict or "not assessable (no scheme with complete event- and time-triggered runs)", ev


def _claim_schemes(cases, schemes, trigger, t_stop):
    ev = []
    base = [s for s in schemes if s != "FTCFB"]
    f = _ok(cases, "FTCFB", trigger)
    if f is None or not base:
        return "not assessable (needs a complete FTCFB run and at least one baseline)", ev
    mf = f["metrics"]
    stopped, better, compared = [], {}, []
    for b in base:
        c = cases.get(case_name(b, trigger))
        if c is None:
            continue
        if c["outcome"] != "ok":
            stopped.append(b)
            ev.append(f"{b} ({trigger}-triggered): {c['status']}; FTCFB ran the full "
                      f"{t_stop:g} s, "
                      "so there are no errors to compare over the run")
            continue
        mb = c["metrics"]
        compared.append(b)
        iae = [ch for ch in CHANNELS if mf[ch]["iae"] < mb[ch]["iae"]]
        inf = float("inf")
        faster = [ch for ch in CHANNELS if (mf[ch]["settling_time"] if mf[ch]["settling_time"] is not None else inf)
                  <= (mb[ch]["settling_time"] if mb[ch]["settling_time"] is not None else inf)]
        better[b] = (iae, faster)
        ev.append(f"{b} vs FTCFB ({trigger}-triggered) IAE: " + ", ".join(
            f"{ch} {_fmt(mb[ch]['iae'])} vs {_fmt(mf[ch]['iae'])}" for ch in CHANNELS)
            + f" -> FTCFB smaller on {len(iae)}/6")
        ev.append(f"{b} vs FTCFB settling time: " + ", ".join(
            f"{ch} {_fmt(mb[ch]['settling_time'])} vs {_fmt(mf[ch]['settling_time'])}" for ch in CHANNELS)
            + f" s -> FTCFB no later on {len(faster)}/6 (n/a = never within the band)")
    if not compared and not stopped:
        return "not assessable (no baseline run)", ev
    if not compared:
        return (f"not testable as an error comparison: {', '.join(stopped)} diverged; FTCFB is the only "
                "scheme that stays bounded", ev)
    score = [len(i) + len(fa) for i, fa in better.values()]
    if all(sc == 12 for sc in score):
        v = "confirmed"
    elif all(sc >= 6 for sc in score):
        v = "partly confirmed"
    else:
        v = "refuted"
    v += f" against {', '.join(compared)}"
    if stopped:
        v += f"; {', '.join(stopped)} diverged"
    return v, ev


def assess_claims(cases: dict, *, bands: dict, t_stop: float, ratio_max: float = 0.5,
                  loss_factor: float = 2.0) -> list[dict[str, Any]]:
    """The paper's three qualitative claims, each with a verdict computed from the metrics."""
    schemes = tuple(dict.fromkeys(c["scheme"] for c in cases.values()))
    triggers = {c["trigger"] for c in cases.values()}
    t_settle = settle_window(t_stop)
    out = []
    for claim, (verdict, evidence) in (
        ("Outputs track the references despite the actuator faults (errors after convergence "
         "within the bands)", _claim_tracking(cases, bands, t_settle)),
        ("Event triggering cuts transmissions well below time triggering without a large loss "
         "of tracking", _claim_triggering(cases, bands, schemes, ratio_max, loss_factor)),
        ("FTCFB has smaller tracking errors and faster convergence than CFB and DSC",
         _claim_schemes(cases, schemes, "event" if "event" in triggers else sorted(triggers)[0], t_stop)),
    ):
        out.append({"claim": claim, "verdict": verdict, "evidence": evidence})
    return out


# --------------------------------------------------------------------------- tables and report

_T2_COLS = [("scheme", "scheme"), ("trigger", "trigger"), ("samples", "samples")] + \
    [(ch, ch) for ch in CHANNELS] + [("total", "total"), ("status", "status")]
_M_COLS = ["scheme", "trigger", "channel", "status", "t_end", "band"] + list(METRIC_KEYS)


def _table2_md(rows, *, t_stop, h) -> str:
    ours = [dict(r, scheme=r["scheme"]) for r in rows if r["source"] == "ours"]
    paper = [dict(r, scheme=f"paper: {r['scheme']}", samples=r["samples"]) for r in rows if r["source"] == "paper"]
    ratio = []
    for s in dict.fromkeys(r["scheme"] for r in ours):
        e = next((r for r in ours if r["scheme"] == s and r["trigger"] == "event"), None)
        t = next((r for r in ours if r["scheme"] == s and r["trigger"] == "time"), None)
        if e and t and e["status"] == "ok" and t["status"] == "ok":
            ratio.append({"scheme": s, "trigger": "event/time", "samples": None, "status": "ratio",
                          **{ch: f"{100 * e[ch] / t[ch]:.1f} %" for ch in CHANNELS + ("total",)}})
    pe, pt = (next(r for r in rows if r["source"] == "paper" and r["trigger"] == tr) for tr in ("event", "time"))
    ratio.append({"scheme": "paper: FTCFB", "trigger": "event/time", "status": "ratio",
                  **{ch: f"{100 * pe[ch] / pt[ch]:.1f} %" for ch in CHANNELS + ("total",)}})
    return (f"Transmissions per channel over [0, {t_stop:g}) s. Ours: h = {h * 1e3:g} ms, "
            f"{int(round(t_stop / h))} samples per complete run; the paper: 20 s at h = {PAPER_H * 1e3:g} ms "
            f"({int(round(20 / PAPER_H))} samples). A run that diverged counts only the samples before it stopped.\n\n"
            + markdown_table(ours + paper + ratio, _T2_COLS))


def _per_case_md(cases, key, title, spec="{:.3g}") -> str:
    rows = [{"case": f"{c['scheme']} {c['trigger']}", "status": c["status"],
             **{ch: (c["metrics"][ch][key] if c["metrics"] else None) for ch in CHANNELS}}
            for c in cases.values()]
    return f"**{title}**\n\n" + markdown_table(rows, [("case", "case")] + [(ch, ch, spec) for ch in CHANNELS]
                                               + [("status", "status")])


def _same_or_list(values) -> str:
    vals = [f"{v:g}" for v in values]
    return vals[0] if len(set(vals)) == 1 else "(" + ", ".join(vals) + ")"


def write_tables_and_report(out: Path, *, cases, table2, metrics, claims, figures, t_stop, h, bands,
                            t_settle, wall_time_s, controller=None, comparison=None,
                            spreads=None) -> list[Path]:
    """table2.{md,csv}, metrics.{md,csv} and REPORT.md; returns the paths."""
    from plant_fmu.parameters import PlantParameters

    p = PlantParameters()
    files = [write_rows_csv(table2, out / "table2.csv",
                            ["source", "scheme", "trigger", "t_stop", "h", "samples", *CHANNELS, "total", "status"]),
             write_rows_csv(metrics, out / "metrics.csv", _M_COLS)]
    t2md = _table2_md(table2, t_stop=t_stop, h=h)
    write_text_atomic(out / "table2.md", "# Table 2: transmissions, time- vs event-triggered\n\n" + t2md + "\n")
    definitions = (
        f"Computed on each run's samples of [0, t_stop) (the last row is never applied). "
        f"IAE = int |v1| dt, ISE = int v1^2 dt (trapezoid, whole run); rms_after / max_abs_after over "
        f"t >= {t_settle:g} s; settling_time = first t after which |v1| stays within `band` "
        f"({bands['phi']:g} rad for angles, {bands['z']:g} m for positions; n/a = never, or the run stopped); "
        "effort_u2 = int u_a^2 dt, effort_abs = int |u_a| dt of the held control (N^2 s, N s; N m for psi); "
        "inter-event times in s. Units: rad for phi, theta, psi and m for z, x, y.")
    write_text_atomic(out / "metrics.md", "# Per-channel metrics\n\n" + definitions + "\n\n" + markdown_table(
        metrics, [(k, k, "{:.4g}") for k in _M_COLS]) + "\n")
    files += [out / "table2.md", out / "metrics.md"]

    case_rows = [{"case": f"{c['scheme']} {c['trigger']}", "status": c["status"], "samples": c["samples"],
                  "t_end": c["t_end"], "wall": c.get("wall_s"),
                  "csv": f"[{Path(c['csv']).name}](raw/{Path(c['csv']).name})" if c.get("csv") else "none"}
                 for c in cases.values()]
    onset = sorted(set(p.b_onset))
    lines = [
        "# Reproduction of the paper's simulation study (Sect. 5) through the FMUs", "",
        "Paper: \"Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV "
        "with Actuator Faults\" (Int. J. Fuzzy Systems, 2022). Generated by `quadfmu reproduce` on "
        f"{time.strftime('%Y-%m-%d %H:%M')}; every number below is computed from the runs in `raw/`.", "",
        "## Scenario", "",
        f"- run length {t_stop:g} s, communication step h = {h * 1e3:g} ms ({int(round(t_stop / h))} samples "
        f"per channel); the paper: 20 s at {PAPER_H * 1e3:g} ms (4000 samples)",
        "- plant: eqs. (2)-(3) channel by channel; loss of effectiveness rho_i = "
        f"{_same_or_list(p.rho)} from t = {_same_or_list(p.t_rho)} s; bias faults from t = "
        f"{' s and '.join(f'{o:g}' for o in onset)} s; Table 1 disturbances (d_scale = {p.d_scale:g})",
        "- reference psi_d = 0, z_d = t/8, x_d = sin(pi t/9), y_d = cos(pi t/9); initial state "
        f"({', '.join(f'{e:.4g}' for e in p.eta0)})",
        "- controller: the Sect. 5 gains; schemes " + ", ".join(dict.fromkeys(c["scheme"] for c in cases.values()))
        + "; triggers " + ", ".join(dict.fromkeys(c["trigger"] for c in cases.values()))
        + (f"; overrides {controller}" if controller else ""),
        f"- errors 'after convergence' over t >= {t_settle:g} s; bands {bands['phi']:g} rad (angles), "
        f"{bands['z']:g} m (positions)",
        "- departures from the paper (step, plant form, n, ...): docs/DEPARTURES.md of the repository",
        f"- total wall time {wall_time_s:.1f} s", "",
        "## Cases", "",
        markdown_table(case_rows, [("case", "case"), ("status", "status"), ("samples", "samples"),
                                   ("t_end", "last sample [s]", "{:g}"), ("wall", "wall time [s]", "{:.1f}"),
                                   ("csv", "raw CSV")]), "",
        "## Table 2: transmissions (one run per case)", "", t2md, "",
        "## Metrics (compact; every metric per case and channel in [metrics.md](metrics.md), "
        "[metrics.csv](metrics.csv))", "",
        _per_case_md(cases, "max_abs_after", f"largest |v1| for t >= {t_settle:g} s [rad, m]"), "",
        _per_case_md(cases, "iae", "IAE = int |v1| dt over the run [rad s, m s]"), "",
        _per_case_md(cases, "settling_time", "settling time into the band [s] (n/a: never)"), "",
        "## Figures", "",
        *[f"- [{name}]({name}): {caption}" for name, caption in figures.items()], "",
        "## The paper's claims", "",
    ]
    for k, c in enumerate(claims, start=1):
        lines += [f"### ({k}) {c['claim']}", "", f"**Verdict: {c['verdict']}**", ""]
        lines += [f"- {e}" for e in c["evidence"]] + [""]
    if comparison:
        setting, sub = comparison
        c3 = sub["claims"][2]
        lines += ["## Scheme comparison in its own setting (Fig. 8)", "",
                  f"In the setting above the baselines may diverge; the schemes are compared again at "
                  f"h = {setting['h'] * 1e3:g} ms with "
                  f"{', '.join(f'{k} = {v}' for k, v in (setting.get('controller') or {}).items()) or 'the defaults'} "
                  f"({', '.join(setting.get('triggers', TRIGGERS))}-triggered), identical for all three: "
                  "[comparison/REPORT.md](comparison/REPORT.md), figure "
                  "[comparison/fig8_scheme_errors.png](comparison/fig8_scheme_errors.png).", "",
                  "| case | status |", "|---|---|",
                  *[f"| {c['scheme']} {c['trigger']} | {c['status']} |" for c in sub["cases"].values()], "",
                  f"### ({len(claims)}') {c3['claim']}", "", f"**Verdict: {c3['verdict']}**", ""]
        lines += [f"- {e}" for e in c3["evidence"]] + [""]
    if spreads:
        from .spread import markdown as spread_markdown

        lines += ["## Counts and errors over perturbed runs", "",
                  "The event-triggered loop is chaotic: one ulp in an initial state moves the transmission "
                  "counts by several per cent, so the single-run digits above are one sample. Below, each "
                  "profile's figures as the median and [min, max] over runs with eta0 perturbed "
                  "(`quadfmu spread`; raw in [spread/](spread/)). The flight profile runs on the physical "
                  "vehicle (docs/FLIGHT.md of the repository).", ""]
        for profile, sp in spreads.items():
            lines += [f"### {profile}", "", spread_markdown(sp), ""]
    write_text_atomic(out / "REPORT.md", "\n".join(lines))
    return files + [out / "REPORT.md"]
