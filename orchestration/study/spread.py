"""Closed-loop figures that survive roundoff: a median and a spread over perturbed runs.

The event-triggered loop is chaotic: one ulp in an initial state moves the transmission counts
by several per cent. So a single run's digits are not a result. This runs the scenario
`runs` times through the FMUs, each with the plant's initial state eta0 moved by
eps * r, where r is drawn uniformly from [-1, 1] per channel from a seeded generator. It then
reports, per trigger mode and channel, the median and the [min, max] of the transmissions and
of the largest |v1| after t_settle. Runs that stop early are counted and left out of the
statistics.
"""
from __future__ import annotations

import json
import logging
import math
import multiprocessing
import signal
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from plant_fmu.parameters import PlantParameters

from .. import sigint
from ..fmi.master import SimulationError
from .results import (CHANNELS, PAPER_TABLE2, SATURATION, channel_metrics, saturated_fraction,
                      write_text_atomic)
from .scenario import Scenario, run_closed_loop, settle_window

log = logging.getLogger(__name__)

MAX_RUNS = 100_000  # runs per trigger mode (a million 20 s runs would take weeks)
RECORD = [f"controller.v1_{i}" for i in range(1, 7)] + [f"controller.event_{i}" for i in range(1, 7)]


def perturbations(runs: int, eps: float, seed: int) -> np.ndarray:
    """(runs, 6) offsets of eta0 [rad, m]: eps * U[-1, 1] from numpy's PCG64 with `seed`."""
    if not (isinstance(runs, int) and 1 <= runs <= MAX_RUNS):
        raise ValueError(f"runs = {runs!r} is outside the valid range: integers 1 .. {MAX_RUNS}")
    if not (isinstance(seed, int) and 0 <= seed < 2 ** 63):  # numpy's generators take non-negative seeds
        raise ValueError(f"seed = {seed!r} is outside the valid range: integers 0 .. 2**63 - 1")
    if not (math.isfinite(eps) and eps >= 0):
        raise ValueError(f"eps = {eps!r} is outside the valid range [0, inf)")
    return eps * np.random.default_rng(seed).uniform(-1.0, 1.0, size=(runs, 6))


def _ignore_sigint() -> None:
    """Worker initializer: the parent acts on Ctrl-C (spread), so a worker neither dies of it with
    a traceback nor stops the run it is in by itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_one(base: Scenario, offset: Sequence[float], fmu_dir: str, t_settle: float, fmi: int = 2) -> dict[str, Any]:
    """One perturbed run (in a worker process): per-channel metrics, or where it stopped.
    fmi: 2 runs the FMI 2.0 pair, 3 the FMI 3.0 pair (run_closed_loop)."""
    eta0 = PlantParameters().eta0
    plant = dict(base.plant)
    for i in range(6):
        plant[f"eta0_{i + 1}"] = plant.get(f"eta0_{i + 1}", eta0[i]) + float(offset[i])
    sc = replace(base, plant=plant)
    record = RECORD + ([SATURATION] if base.has_rotors else [])  # only a rotor plant has a mixer
    try:
        res = run_closed_loop(sc, fmu_dir=fmu_dir, build_missing=False, record=record, fmi=fmi)
    except SimulationError as e:
        return {"ok": False, "time": float(e.time), "why": str(e).splitlines()[0]}
    # the last row is sampled but never held over a step, as in the simulate table
    return {"ok": True, "channels": channel_metrics(res[:-1], t_settle=t_settle),
            "saturated": saturated_fraction(res[:-1])}


def _stats(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    a = np.asarray(values, dtype=float)
    return {"median": float(np.median(a)), "min": float(a.min()), "max": float(a.max())}


def spread(base: Scenario, *, fmu_dir: str = "fmus", runs: int = 10, eps: float = 1e-9, seed: int = 0,
           triggers: Sequence[str] = ("event", "time"), workers: int = 2,
           t_settle: float | None = None, fmi: int = 2) -> dict[str, Any]:
    """Median and [min, max] per trigger mode and channel over `runs` perturbed runs each.
    t_settle defaults to the study's window (12 s, or half a shorter run)."""
    t_settle = settle_window(base.t_stop) if t_settle is None else t_settle
    offsets = perturbations(runs, eps, seed)
    jobs = [(tr, k) for tr in triggers for k in range(runs)]
    scen = {tr: replace(base, controller={**base.controller, "trigger": tr}) for tr in triggers}
    ctx = multiprocessing.get_context("spawn")
    done: dict[tuple[str, int], dict] = {}
    sigint.raise_if_pending()  # a Ctrl-C while the command imported: no run starts
    # the workers ignore Ctrl-C (it reaches the whole process group): this process stops them
    with ProcessPoolExecutor(max_workers=max(1, workers), mp_context=ctx, initializer=_ignore_sigint) as pool:
        futures = {(tr, k): pool.submit(run_one, scen[tr], offsets[k], str(fmu_dir), t_settle, fmi)
                   for tr, k in jobs}
        try:
            for n, ((tr, k), fut) in enumerate(futures.items(), start=1):
                done[(tr, k)] = fut.result()
                log.info("spread: %s-triggered run %d of %d %s (%d of %d)", tr, k + 1, runs,
                         "finished" if done[(tr, k)]["ok"] else f"stopped: {done[(tr, k)]['why']}",
                         n, len(jobs))
                sigint.raise_if_pending()  # one recorded while a callback or an import ran
        except KeyboardInterrupt:
            for proc in list(getattr(pool, "_processes", {}).values()):  # the runs in progress too
                proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    out: dict[str, Any] = {"profile": base.profile, "runs": runs, "eps": eps, "seed": seed,
                           "t_stop": base.t_stop, "h": base.h,
                           "t_settle": t_settle, "plant": base.plant, "controller": base.controller,
                           "modes": {}}
    for tr in triggers:
        rs = [done[(tr, k)] for k in range(runs)]
        ok = [r for r in rs if r["ok"]]
        out["modes"][tr] = {
            "finished": len(ok),
            "stopped": [{"run": k, "time": r["time"], "why": r["why"]} for k, r in enumerate(rs) if not r["ok"]],
            "channels": {ch: {key: _stats([r["channels"][ch][key] for r in ok
                                           if r["channels"][ch][key] is not None])
                              for key in ("transmissions", "max_abs_after")} for ch in CHANNELS},
            "saturated": _stats([r["saturated"] for r in ok if r.get("saturated") is not None]),
        }
    return out


def _cell(s: dict | None, fmt: str) -> str:
    if s is None:
        return "-"
    return f"{fmt.format(s['median'])} [{fmt.format(s['min'])}, {fmt.format(s['max'])}]"


def markdown(out: dict[str, Any]) -> str:
    """The spread as a Markdown table: median [min, max] per channel."""
    head = "| | " + " | ".join(CHANNELS) + " |\n|---|" + "---|" * 6
    lines = [f"{out.get('profile', 'paper')} profile: {out['runs']} runs per trigger mode, eta0 perturbed by {out['eps']:g} x U[-1, 1] "
             f"(seed {out['seed']}), {out['t_stop']:g} s at h = {out['h'] * 1e3:g} ms; "
             "median [min, max] over the runs that finished.", "", head]
    for tr, m in out["modes"].items():
        ch = m["channels"]
        lines.append(f"| transmissions, {tr}-triggered | "
                     + " | ".join(_cell(ch[c]["transmissions"], "{:.0f}") for c in CHANNELS) + " |")
    lines.append("| paper Table 2, event-triggered | " + " | ".join(str(v) for v in PAPER_TABLE2) + " |")
    for tr, m in out["modes"].items():
        ch = m["channels"]
        lines.append(f"| largest \\|v1\\| after {out['t_settle']:g} s, {tr}-triggered (rad / m) | "
                     + " | ".join(_cell(ch[c]["max_abs_after"], "{:.3f}") for c in CHANNELS) + " |")
    for tr, m in out["modes"].items():
        if m.get("saturated"):
            lines.append(f"| mixer saturated after 2 s, {tr}-triggered (%) | "
                         + _cell({k: 100 * v for k, v in m["saturated"].items()}, "{:.1f}") + " | | | | | |")
    for tr, m in out["modes"].items():
        stopped = m["stopped"]
        lines.append("")
        lines.append(f"{tr}-triggered: {m['finished']} of {out['runs']} runs finished"
                     + ("" if not stopped else "; stopped: " + "; ".join(
                         f"run {s['run']} at t = {s['time']:g} s ({s['why']})" for s in stopped)))
    return "\n".join(lines) + "\n"


def write(out: dict[str, Any], folder: Path) -> tuple[Path, Path]:
    folder = Path(folder)
    js = write_text_atomic(folder / "spread.json", json.dumps(out, indent=1, default=str))
    md = write_text_atomic(folder / "spread.md", markdown(out))
    return js, md
