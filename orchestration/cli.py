"""`quadfmu` command line: build the FMUs, run the paper's scenario, reproduce its study, benchmark.

Each subcommand is a library function (set_defaults(func=...)), in the manner of PythonFMU.
"""
from __future__ import annotations

import argparse
import gc
import json
import logging
import math
import os
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

from . import __version__, sigint
from .fmi.build import DEFAULT_FMU_DIR, PROFILED, build
from .fmi.build3 import build3, pair_paths
from .fmi.fmubuild import validate
from .fmi.fmuinstance import FmuError
from .fmi.master import Interrupted, SimulationError
from .study.scenario import (PAPER_TABLE2_ETC, PAPER_TABLE2_TTC, STEP, STOP_TIME, Scenario,
                             parse_overrides, run_closed_loop, settle_window)

CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
# exit codes: 1 a run failed or an FMU is invalid, 2 bad input, 130 interrupted (128 + SIGINT)
EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130

log = logging.getLogger(__name__)


class Progress:
    """Progress of a run as INFO log lines, one every 10 % of the steps."""

    def __init__(self, label: str, *, quiet: bool = False, unit: str = "steps"):
        self.label, self.quiet, self.unit = label, quiet, unit
        self.last = -1
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        pct = 100 * done // total
        if self.quiet or (pct // 10 == self.last // 10 and done != total):
            return
        self.last = pct
        el = time.perf_counter() - self.t0
        eta = el / done * (total - done) if done else 0.0
        log.info("  %s: %3d%% (%d/%d %s, %5.1f s, ~%4.1f s left)", self.label, pct, done, total, self.unit, el, eta)


def cmd_build(args) -> int:
    paths = []
    if args.fmi in ("2", "both"):
        paths += build(args.fmu_dir, force=args.force, profiles=args.profile).values()
    if args.fmi in ("3", "both"):
        paths += build3(args.fmu_dir, force=args.force, profiles=args.profile).values()
    for path in paths:
        problems = validate(path)
        print(f"{path}: {'valid' if not problems else 'INVALID'}")
        for p in problems:
            print(f"  - {p}")
        if problems:
            return 1
    return 0


def _scenarios_from(args) -> list[tuple[Scenario, Path]]:
    """(scenario, output folder) per profile asked for: the paper's in --output itself, the
    flight's in --output/flight."""
    from .study.profiles import chosen, scenario

    plant, controller = parse_overrides(args.set)
    if "trigger" in controller:  # each mode's runs set it, so a --set would be overwritten unseen
        raise ValueError(f"controller.trigger = {controller['trigger']!r} cannot be given with --set: "
                         f"--trigger chooses it (event, time or both)")
    if args.plant_form:
        plant.setdefault("form", args.plant_form)
    if args.scheme:
        controller.setdefault("scheme", args.scheme)
    names = ("paper", "flight") if args.profile == "both" else (args.profile,)
    if args.vehicle or args.controller_profile:  # your own vehicle: one rotor profile, parts replaced
        names = (chosen(None if args.profile == "both" else args.profile, vehicle=args.vehicle,
                        controller_profile=args.controller_profile),)
    out = Path(args.output)
    return [(scenario(name, t_stop=args.stop_time, h=args.step, plant=plant, controller=controller,
                      coupling=args.coupling), out if name == "paper" else out / getattr(name, "name", name))
            for name in names]


def cmd_simulate(args) -> int:
    """Each profile asked for (default: both), event- and time-triggered, with a table each."""
    tables, code = [], 0
    pair_paths(args.fmu_dir, int(args.fmi))  # built when missing or stale
    for sc, out_dir in _scenarios_from(args):
        rc, table = _simulate(args, sc, out_dir)
        if rc == EXIT_INTERRUPTED:
            return rc
        code = code or rc
        if table:
            tables.append(table)
    print("\n\n".join(tables))
    return code


def _simulate(args, base: Scenario, out_dir: Path) -> tuple[int, str]:
    """One profile: its runs, CSVs, summary.json and figures in out_dir; (exit code, table)."""
    from .study.plots import save_all
    from .study.results import summary, write_csv, write_text_atomic

    out_dir.mkdir(parents=True, exist_ok=True)
    modes = ("event", "time") if args.trigger == "both" else (args.trigger,)
    results, failed = {}, {}
    for mode in modes:
        sc = replace(base, controller={**base.controller, "trigger": mode})
        name = "result.csv" if mode == modes[0] else f"result_{mode}_triggered.csv"
        partial = out_dir / name.replace(".csv", "_partial.csv")
        for stale in (out_dir / name, partial):  # a folder never mixes the files of two runs
            stale.unlink(missing_ok=True)
        t0 = time.perf_counter()
        label = f"{base.profile} profile, {mode}-triggered"  # progress: "..., event-triggered: 10% ..."
        try:
            res = run_closed_loop(sc, fmu_dir=args.fmu_dir, build_missing=False,
                                  progress=Progress(label, quiet=args.quiet), fmi=int(args.fmi))
        except Interrupted as e:  # Ctrl-C: keep what was recorded, run nothing more
            write_csv(e.result, partial)
            log.error("%s-triggered run %s; the rows recorded are in %s (%s profile)", mode, e, partial,
                      base.profile)
            return EXIT_INTERRUPTED, ""
        except SimulationError as e:  # this mode failed; the other one still runs
            write_csv(e.result, partial)
            log.error("%s-triggered run stopped at t = %g s: %s; the %d rows recorded before the failure "
                      "are in %s (%s profile)", mode, e.time, e, len(e.result), partial, base.profile)
            failed[mode] = str(e)
            continue
        wall = time.perf_counter() - t0
        write_csv(res, out_dir / name)
        results[mode] = (res, wall, name)
    if not results:
        log.error("no run finished: %s (%s profile)", ", ".join(f"{m}-triggered failed" for m in failed),
                  base.profile)
        return EXIT_FAILED, ""

    t_settle = settle_window(base.t_stop)
    report = {"scenario": {"profile": base.profile, "t_stop": base.t_stop, "h": base.h,
                           "plant": base.plant_parameters(), "controller": base.controller,
                           "coupling": base.coupling, "t_settle": t_settle, "fmi": f"{args.fmi}.0"},
              "paper_table2": {"event": list(PAPER_TABLE2_ETC), "time": PAPER_TABLE2_TTC}}
    for mode, (res, wall, name) in results.items():
        # the last row is the sample at t_stop, whose control is never applied: counts and
        # metrics cover the samples of [0, t_stop), as Table 2's 4000 = 20 s / 5 ms
        report[mode] = summary(res[:-1], t_settle=t_settle, rotors=base.has_rotors,
                               extra={"wall_time_s": round(wall, 3), "csv": name})
    if failed:
        report["failed"] = failed
    write_text_atomic(out_dir / "summary.json", json.dumps(report, indent=2))

    first = next(iter(results.values()))[0]  # the first mode that finished
    tt = results.get("time")
    figures = [] if args.no_plots else save_all(
        first[:-1], out_dir, t_settle=t_settle,
        time_triggered_count=int(len(tt[0]) - 1) if tt else None)
    table = _table(results, base) + "\n" + (
        f"wrote {out_dir / 'summary.json'}, " + ", ".join(str(out_dir / r[2]) for r in results.values())
        + (f" and {len(figures)} figures" if figures else ""))
    if failed:
        log.error("the %s run failed (above); the table shows the %s run only (%s profile)",
                  " and ".join(f"{m}-triggered" for m in failed),
                  " and ".join(f"{m}-triggered" for m in results), base.profile)
        return EXIT_FAILED, table
    return 0, table


def _table(results, sc: Scenario) -> str:
    """Transmissions per channel (ours and Table 2) and tracking error after convergence."""
    from .study.profiles import profile
    from .study.results import channel_metrics, saturated_fraction

    t_settle = settle_window(sc.t_stop)
    lines = [f"{profile(sc.profile).title}: {sc.t_stop:g} s at h = {sc.h * 1e3:g} ms "
             f"(paper: 20 s at 5 ms); errors over t >= {t_settle:g} s"]
    head = f"{'':28s}" + "".join(f"{c:>9s}" for c in CHANNELS)
    lines.append(head)
    metrics = {m: channel_metrics(r[0][:-1], t_settle=t_settle) for m, r in results.items()}
    for mode, met in metrics.items():
        lines.append(f"{'transmissions, ' + mode + '-trig.':28s}" + "".join(f"{met[c]['transmissions']:9d}" for c in CHANNELS))
    lines.append(f"{'paper Table 2, event-trig.':28s}" + "".join(f"{v:9d}" for v in PAPER_TABLE2_ETC))
    lines.append(f"{'paper Table 2, time-trig.':28s}" + "".join(f"{PAPER_TABLE2_TTC:9d}" for _ in CHANNELS))
    for mode, met in metrics.items():
        lines.append(f"{'max |error|, ' + mode + '-trig.':28s}" + "".join(  # "-": no sample in the window
            f"{'-':>9s}" if met[c]["max_abs_after"] is None else f"{met[c]['max_abs_after']:9.4f}" for c in CHANNELS))
    lines.append("(errors in rad for phi, theta, psi and m for z, x, y)")
    sat = {m: saturated_fraction(r[0][:-1]) for m, r in results.items()} if sc.has_rotors else {}
    if any(v is not None for v in sat.values()):
        lines.append("mixer saturated after 2 s: " + ", ".join(
            f"{m}-triggered {100 * v:.1f} %" for m, v in sat.items() if v is not None))
    return "\n".join(lines)


def cmd_bench(args) -> int:
    """Per-step cost side by side (floor, cores, FMUs, plain-Python kernels) and start-up times."""
    from .bench import bench, format_report

    res = bench(fmu_dir=args.fmu_dir, t_stop=args.stop_time, h=args.step, repeat=args.repeat,
                fallback=not args.no_fallback, startup=not args.no_startup,
                log=lambda msg: print(msg, file=sys.stderr))
    print(format_report(res))
    return 0


def cmd_bench_reuse(args) -> int:
    from .fmi.build import SPECS, fmu_path
    from .fmi.reuse import format_results, measure_reuse

    build(args.fmu_dir)
    results = measure_reuse([fmu_path(s, args.fmu_dir) for s in SPECS], calls=args.calls, cycles=args.cycles)
    print(format_results(results))
    return 0 if all(r.ok for r in results) else EXIT_FAILED


def cmd_reproduce(args) -> int:
    """The whole study (schemes x triggers) through the FMUs: figures, Table 2, metrics, REPORT.md."""
    from .study.reproduce import COMPARISON, reproduce

    schemes = [s.strip() for item in args.schemes for s in item.split(",") if s.strip()]
    triggers = [s.strip() for item in args.triggers for s in item.split(",") if s.strip()]
    out = reproduce(args.output, fmu_dir=args.fmu_dir, t_stop=args.stop_time, h=args.step,
                    schemes=schemes, triggers=triggers, workers=args.workers, progress=not args.quiet,
                    comparison=None if args.no_comparison else COMPARISON, spread_runs=args.spread_runs)
    print(f"{args.stop_time:g} s at h = {args.step * 1e3:g} ms; transmissions per channel, then the "
          f"largest |v1| after convergence (rad, m); study wall time {out['wall_time_s']:.1f} s")
    print(_study_table(out))
    for k, claim in enumerate(out["claims"], start=1):
        print(f"claim ({k}): {claim['verdict']}")
    studies = [out]
    sub = out.get("comparison")
    if sub:
        print(f"\nscheme comparison at h = {COMPARISON['h'] * 1e3:g} ms with {COMPARISON['controller']}:")
        print(_study_table(sub))
        print(f"claim (3'): {sub['claims'][2]['verdict']}")
        studies.append(sub)
    print(f"report: {out['report']}")
    # a diverged run is a result; only a case that could not run at all is an error
    return 1 if any(c["outcome"] == "error" for st in studies for c in st["cases"].values()) else 0


def cmd_spread(args) -> int:
    """The scenario's closed-loop figures as a median and [min, max] over perturbed runs, for
    each profile asked for (the paper's in --output, the flight's in --output/flight)."""
    from .study.spread import markdown, spread, write

    pair_paths(args.fmu_dir, int(args.fmi))  # built when missing or stale
    triggers = ("event", "time") if args.trigger == "both" else (args.trigger,)
    code = 0
    for base, out_dir in _scenarios_from(args):
        out = spread(base, fmu_dir=args.fmu_dir, runs=args.runs, eps=args.eps, seed=args.seed,
                     triggers=triggers, workers=args.workers, fmi=int(args.fmi))
        js, md = write(out, out_dir)
        print(markdown(out))
        print(f"wrote {js}, {md}\n")
        if any(m["stopped"] for m in out["modes"].values()):
            code = EXIT_FAILED
    return code


def cmd_campaign(args) -> int:
    """A fault campaign on dask.distributed; resumes by skipping the cases already finished.

    Exit code 0 when every case asked for has a result, 1 when a case failed (no result: a rerun
    retries it), 2 for a bad spec or argument (nothing runs), 130 on Ctrl-C (finished cases kept)."""
    from .campaign.ledger import RESULTS
    from .campaign.report import summarise
    from .campaign.runner import SigintGuard, run_campaign
    from .campaign.spec import load_spec

    spec = load_spec(args.spec, profile=args.profile, vehicle=args.vehicle, controller_profile=args.controller_profile)
    out = Path(folder(args.output or str(Path("campaigns_out") / spec.name), option="--output/-o"))
    try:
        rows = run_campaign(spec, out, fmu_dir=args.fmu_dir, scheduler=args.scheduler, n_workers=args.workers,
                            quiet=args.quiet, max_cases=args.max_cases)
    except KeyboardInterrupt:
        log.error("campaign %s interrupted: every finished case is kept in %s; rerun the same command to "
                  "run the rest", spec.name, out / RESULTS)
        return EXIT_INTERRUPTED
    try:
        # a Ctrl-C now would land anywhere (a weakref callback swallows it with a traceback):
        # the summary is finished first, then the command stops with 130
        with SigintGuard():
            report = summarise(spec, rows, out)
    except KeyboardInterrupt:
        log.error("campaign %s interrupted after the summary was written: %s", spec.name, out / "summary.md")
        return EXIT_INTERRUPTED
    counts = ", ".join(f"{k} {v}" for k, v in report["counts"].items() if v)
    n_cases = len(spec.cases())
    print(f"campaign {spec.name}: {len(rows)} of {n_cases} cases have a row ({counts})")
    for c in report["stops_coping"]:
        per = "; ".join(f"{o} at {', '.join(map(str, c[o + '_at']))}" for o in
                        ("converged", "bounded", "diverged", "fmu_error", "failed") if o + "_at" in c)
        print(f"  {c['line']}: {per}")
    print(f"results: {out / 'results.csv'}, summary: {out / 'summary.md'}")
    failed = report["counts"].get("failed", 0)
    if failed:
        log.error("%d case(s) failed (worker crashed or the case raised) and have no result; a rerun retries them",
                  failed)
        return EXIT_FAILED
    if len(rows) < n_cases:
        if args.max_cases is None:  # every case was run: a missing row would be a lost result
            log.error("%d of %d cases have no row in %s", n_cases - len(rows), n_cases, out / RESULTS)
            return EXIT_FAILED
        log.info("%d cases remain (--max-cases %d); rerun to continue", n_cases - len(rows), args.max_cases)
    return 0


def _study_table(out) -> str:
    from .study.results import format_table

    rows = []
    for case in out["cases"].values():
        m = case["metrics"] or {}
        rows.append({"case": f"{case['scheme']} {case['trigger']}", "status": case["status"],
                     "wall": case.get("wall_s"),
                     **{f"n_{c}": m.get(c, {}).get("transmissions") for c in CHANNELS},
                     **{f"e_{c}": m.get(c, {}).get("max_abs_after") for c in CHANNELS}})
    return format_table(rows, [("case", "case"), ("wall", "wall s", "{:.1f}")]
                        + [(f"n_{c}", f"n {c}") for c in CHANNELS]
                        + [(f"e_{c}", f"err {c}", "{:.3g}") for c in CHANNELS] + [("status", "status")])


# ---------------------------------------------------------------- argument types: the value,
# the option (argparse adds it) and the valid range in every message

def _writable_parent(p: Path) -> str | None:
    """Why nothing can be written at p (None: it can): the nearest folder that exists is not
    writable."""
    existing = next((q for q in (p, *p.parents) if q.exists()), Path("."))
    return None if os.access(existing, os.W_OK) else f"{str(existing)!r} is not writable"


def folder(text: str, *, option: str | None = None) -> str:
    """A folder that exists or can be created (not an existing file) and can be written to."""
    p = Path(text)
    bad = next((q for q in (p, *p.parents) if q.exists() and not q.is_dir()), None)
    if bad is not None:
        msg = (f"{text!r} exists and is not a folder" if bad == p else
               f"{text!r}: its parent {str(bad)!r} exists and is not a folder")
        msg += "; give a folder, new or existing"
    else:
        msg = _writable_parent(p)
        msg = None if msg is None else f"{text!r}: {msg}; give a folder you can write to"
    if msg is not None:
        raise (argparse.ArgumentTypeError(msg) if option is None else ValueError(f"{option}: {msg}"))
    return text


def output_file(text: str) -> str:
    """A file to write (-o of export-ssp, --dest of build-container): not an existing folder, in a
    folder that exists or can be created and can be written to. Checked before the archive is
    built, not when it is renamed into place."""
    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is an existing folder; give the path of a file")
    bad = next((q for q in p.parents if q.exists() and not q.is_dir()), None)
    if bad is not None:
        raise argparse.ArgumentTypeError(f"{text!r}: its parent {str(bad)!r} exists and is not a folder")
    msg = _writable_parent(p.parent)
    if msg is not None:
        raise argparse.ArgumentTypeError(f"{text!r}: {msg}")
    return text


def _ranged(convert, kind: str, ok, valid: str):
    """An argparse type: `convert` the text, refuse it unless ok(value); both messages give
    the text and the valid range (argparse adds the option)."""
    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}; valid range {valid}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"{text!r} is outside the valid range {valid}")
        return value
    return parse


nonnegative_float = _ranged(float, "a number", lambda v: math.isfinite(v) and v >= 0, "[0, inf)")
positive_float = _ranged(float, "a number", lambda v: math.isfinite(v) and v > 0, "(0, inf)")
positive_int = _ranged(int, "an integer", lambda v: v >= 1, "1, 2, 3, ...")
nonnegative_int = _ranged(int, "an integer", lambda v: v >= 0, "0, 1, 2, ...")


def own_vehicle_options(parser, *, base: str, named: str = "") -> None:
    """--vehicle and --controller-profile (README, "Your own vehicle"), for every command that runs
    or writes a rotor profile; `base` says which profile they replace parts of, `named` what is
    named after the result."""
    parser.add_argument("--vehicle", metavar="VEHICLE",
                        help="a rotor vehicle of your own (an .ssv file, e.g. examples/px4_sih_quadx/vehicle.ssv) "
                             f"or a shipped one, in place of the profile's ({base}); its scenario is scaled to "
                             "its authority")
    parser.add_argument("--controller-profile", metavar="PROFILE",
                        help="a controller profile of your own (an .ssv file, e.g. from quadfmu tune) or a shipped "
                             f"one, in place of the profile's{'; ' + named if named else ''}")


def make_parser() -> argparse.ArgumentParser:
    from .study.profiles import PROFILES

    p = argparse.ArgumentParser(prog="quadfmu", description=__doc__.splitlines()[0],
                                epilog="exit codes: 0 done, 1 a run failed or an FMU is invalid, 2 bad input, "
                                       "130 interrupted (Ctrl-C; a second Ctrl-C kills at once)")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument("--fmu-dir", type=folder, default=str(DEFAULT_FMU_DIR),
                   help="folder of the built FMUs (default: fmus)")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="debug messages, including every message the FMUs log")
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="build and validate both FMUs")
    b.add_argument("--force", action="store_true", help="rebuild even when up to date")
    b.add_argument("--fmi", choices=("2", "3", "both"), default="both",
                   help="FMI version: 2.0 (NAME.fmu), 3.0 (NAME_fmi3.fmu, docs/FMI3.md) or both (default)")
    b.add_argument("--profile", action="append", default=[], choices=PROFILED,
                   help="also build QuadrotorPlant_PROFILE.fmu and EventTriggeredController_PROFILE.fmu (and "
                        "their _fmi3 versions, per --fmi): the pair with the profile's values as their start "
                        "values, for hosts that cannot load an .ssv (repeatable)")
    b.set_defaults(func=cmd_build)

    s = sub.add_parser("simulate", help="run the paper's scenario (Sect. 5) through the FMUs: the paper's "
                                        "profile and the flight profile on the physical vehicle")
    s.add_argument("--profile", choices=("both", *PROFILES), default="both",
                   help="paper: the reproduction (channel plant, h = 1 ms); flight: the physical vehicle "
                        "(rotor plant, flight.ssv, h = 5 ms); x500: the PX4 x500 (x500.ssv, h = 5 ms); "
                        "x500_exact: the x500 with lower trigger thresholds; default: both (paper and flight), "
                        "side by side")
    s.add_argument("--stop-time", type=positive_float, default=STOP_TIME, help="s (default: %(default)s)")
    s.add_argument("--step", type=positive_float, default=None,
                   help="communication step, s (default: the profile's, 0.001 paper, 0.005 flight)")
    s.add_argument("--trigger", choices=("both", "event", "time"), default="both",
                   help="transmission mode(s) to run (default: both, for Table 2)")
    s.add_argument("--scheme", choices=("FTCFB", "CFB", "DSC"), help="controller variant (default FTCFB)")
    s.add_argument("--plant-form", choices=("channel", "rigid_body"),
                   help="translation model of the plant (default: channel, see docs/DEPARTURES.md)")
    s.add_argument("--coupling", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    s.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="FMI version of the pair: 2.0 (NAME.fmu, default) or 3.0 (NAME_fmi3.fmu, docs/FMI3.md)")
    s.add_argument("--set", action="append", metavar="COMP.NAME=VALUE",
                   help="FMU parameter override, e.g. --set controller.mu_1=0.3 --set plant.rho_4=0.6; NAME_* sets the six channels NAME_1..NAME_6")
    own_vehicle_options(s, base="--profile's; x500 when --profile is both, and then only that one runs",
                        named="the results folder is named after its ssv:ParameterSet name")
    s.add_argument("--output", "-o", type=folder, default="results", help="output folder (default: %(default)s)")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    s.add_argument("--quiet", action="store_true", help="no progress output")
    s.set_defaults(func=cmd_simulate)

    d = sub.add_parser("spread", help="the scenario's figures as a median and [min, max] over runs "
                                      "with perturbed initial states (the loop is chaotic)")
    d.add_argument("--runs", type=positive_int, default=10, help="runs per trigger mode (default: %(default)s)")
    d.add_argument("--eps", type=nonnegative_float, default=1e-9,
                   help="each eta0_i moves by eps * U[-1, 1], rad or m (default: %(default)s)")
    d.add_argument("--seed", type=int, default=0, help="seed of the perturbations (default: %(default)s)")
    d.add_argument("--workers", type=positive_int, default=2, help="worker processes (default: %(default)s)")
    for a in ("--profile", "--stop-time", "--step", "--trigger", "--scheme", "--plant-form", "--coupling", "--fmi",
              "--set", "--vehicle", "--controller-profile"):
        d._add_action(next(x for x in s._actions if a in x.option_strings))
    d.add_argument("--output", "-o", type=folder, default="spread", help="output folder (default: %(default)s)")
    d.set_defaults(func=cmd_spread)

    r = sub.add_parser("reproduce", help="the paper's study: every scheme and trigger, figures, tables, REPORT.md")
    r.add_argument("--output", "-o", type=folder, default="reproduction", help="output folder (default: %(default)s)")
    r.add_argument("--stop-time", type=positive_float, default=STOP_TIME, help="s (default: %(default)s)")
    r.add_argument("--step", type=positive_float, default=STEP, help="communication step, s (default: %(default)s)")
    r.add_argument("--workers", type=positive_int, default=2, help="worker processes (default: %(default)s)")
    r.add_argument("--schemes", nargs="+", default=["FTCFB,CFB,DSC"],
                   help="schemes, comma- or space-separated (default: FTCFB,CFB,DSC)")
    r.add_argument("--triggers", nargs="+", default=["event,time"],
                   help="triggers, comma- or space-separated (default: event,time)")
    r.add_argument("--no-comparison", action="store_true",
                   help="skip the scheme comparison at 0.5 ms with the paper's thrust conversion (Fig. 8)")
    r.add_argument("--spread-runs", type=nonnegative_int, default=10,
                   help="runs per trigger mode of the paper and flight profiles with perturbed initial states, "
                        "as median and [min, max] in REPORT.md (default: %(default)s; 0: none)")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.set_defaults(func=cmd_reproduce)

    c = sub.add_parser("campaign", help="a fault campaign (TOML spec) through the FMUs on dask.distributed")
    c.add_argument("spec", help="campaign spec, e.g. campaigns/rho_severity.toml")
    c.add_argument("--output", "-o", type=folder, help="results folder (default: campaigns_out/NAME)")
    c.add_argument("--profile", choices=PROFILES,
                   help="run the spec's cases from this profile instead of its [campaign] profile; the "
                        "campaign is then named PROFILE_REST (e.g. flight_rotor_loss.toml --profile x500: "
                        "x500_rotor_loss)")
    own_vehicle_options(c, base="the spec's, or --profile's",
                        named="the campaign is named after its ssv:ParameterSet name (e.g. px4_sih_quadx_trigger)")
    c.add_argument("--scheduler", help="existing dask scheduler, e.g. tcp://HOST:8786 (default: a local cluster)")
    c.add_argument("--workers", type=positive_int, help="local worker processes (default: one per core)")
    c.add_argument("--max-cases", type=positive_int, help="run at most this many new cases (resume later)")
    c.add_argument("--quiet", action="store_true", help="no progress output")
    c.set_defaults(func=cmd_campaign)

    from .interop.container import register as register_container
    from .interop.ssp import register as register_ssp
    register_ssp(sub)
    register_container(sub)
    from .study.feasibility import register as register_feasibility
    register_feasibility(sub)
    from .study.tune import register as register_tune
    register_tune(sub)

    k = sub.add_parser("bench", help="per-step cost: trivial-FMU floor, cores in-process, both FMUs, "
                                     "plain-Python kernels; start-up cold and warm")
    k.add_argument("--stop-time", type=float, default=STOP_TIME)
    k.add_argument("--step", type=float, default=STEP)
    k.add_argument("--repeat", type=int, default=3)
    k.add_argument("--no-fallback", action="store_true", help="skip the plain-Python kernels (d)")
    k.add_argument("--no-startup", action="store_true", help="skip the start-up times")
    k.set_defaults(func=cmd_bench)

    from .fmi.reuse import run_count
    u = sub.add_parser("bench-reuse", help="RSS and sys.path growth over many plain fmpy runs of each FMU in one process")
    u.add_argument("--calls", type=run_count, default=1000, help="fmpy.simulate_fmu calls per FMU (default: %(default)s)")
    u.add_argument("--cycles", type=run_count, default=2000,
                   help="instantiate/initialize/10 steps/terminate/free cycles per FMU (default: %(default)s)")
    u.set_defaults(func=cmd_bench_reuse)

    for sp in {id(v): v for v in sub.choices.values()}.values():
        # -v also after the subcommand; SUPPRESS keeps a subcommand from resetting the global one
        sp.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    return p


class _Formatter(logging.Formatter):
    """'error: ...' / 'warning: ...' for problems, the bare message for progress; with
    --verbose, the logger's name too (quadfmu.fmu: what an FMU logged)."""

    def __init__(self, verbose: bool):
        super().__init__("%(name)s: %(message)s" if verbose else "%(message)s")

    def format(self, record):
        text = super().format(record)
        return f"{record.levelname.lower()}: {text}" if record.levelno >= logging.WARNING else text


_LOGGERS = ("orchestration", "quadfmu")  # this package's modules, and the FMUs' log (quadfmu.fmu)


def configure_logging(*, verbose: bool = False, quiet: bool = False) -> None:
    """Diagnostics and progress to stderr (results stay on stdout): INFO, WARNING with
    --quiet, DEBUG with --verbose. Calling it again replaces the handler it installed."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter(verbose))
    handler.quadfmu = True
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    for name in _LOGGERS:
        lg = logging.getLogger(name)
        for h in [h for h in lg.handlers if getattr(h, "quadfmu", False)]:
            lg.removeHandler(h)
        lg.addHandler(handler)
        lg.setLevel(level)


def main(argv=None) -> int:
    try:
        args = make_parser().parse_args(argv)
        configure_logging(verbose=args.verbose, quiet=getattr(args, "quiet", False))
    except KeyboardInterrupt:  # Ctrl-C before the command started: said as during a run
        sys.stderr.write("quadfmu: interrupted\n")
        code = EXIT_INTERRUPTED
    else:
        code = _run_command(args)
    if sigint.take_pending() and code != EXIT_INTERRUPTED:  # swallowed by C code, never acted on
        log.error("interrupted")
        code = EXIT_INTERRUPTED
    if argv is None and threading.current_thread() is threading.main_thread():
        # this process is the command, and its exit code is decided. A Ctrl-C while the
        # interpreter shuts down would end it by SIGINT, or print a traceback, with every file
        # written: after a campaign, SIGINT 0.05 to 0.3 s after its last line did (exit -2)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if code == EXIT_INTERRUPTED:
        # After FMUs ran, the interpreter's final garbage collection takes about 0.5 s (0.08 s
        # with the heap frozen, measured); an interrupted command should stop at once.
        gc.freeze()
        # A Ctrl-C that lands inside an import (matplotlib's pyparsing, say) leaves half-built
        # objects whose __del__ fails at exit with "Exception ignored ... Traceback"; the command
        # has already said it was interrupted, and every file it wrote is whole.
        sys.unraisablehook = lambda unraisable: None
    return code


def _run_command(args) -> int:
    try:
        return args.func(args)
    except FmuError as e:  # e.g. a parameter the FMU refused at initialization
        log.error("%s", e)
        return EXIT_USAGE
    except (ValueError, KeyError) as e:  # bad input named by the code that refused it
        log.error("%s", e.args[0] if e.args else e)
        return EXIT_USAGE
    except KeyboardInterrupt as e:  # Ctrl-C outside a run (a run's own Ctrl-C ends in cmd_simulate)
        log.error("interrupted%s", f": {e}" if str(e) else "")
        return EXIT_INTERRUPTED
    except OSError as e:  # a file that cannot be read or written
        log.error("%s%s", f"{e.filename}: " if e.filename else "", e.strerror or e)
        return EXIT_FAILED
    except ImportError as e:  # an optional dependency not installed (the interop extra)
        log.error("%s", e)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
