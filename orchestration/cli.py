"""`quadfmu` command line: build the FMUs, run the paper's scenario, reproduce its study, benchmark.

Each subcommand is a library function (set_defaults(func=...)), in the manner of PythonFMU.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from .fmi.build import DEFAULT_FMU_DIR, build
from .fmi.fmubuild import validate
from .fmi.fmuinstance import FmuError
from .fmi.master import SimulationError
from .study.scenario import (PAPER_TABLE2_ETC, PAPER_TABLE2_TTC, STEP, STOP_TIME, T_SETTLE, Scenario,
                       parse_overrides, run_closed_loop)

CHANNELS = ("phi", "theta", "psi", "z", "x", "y")


class Progress:
    """A one-line progress indicator on stderr (only when it is a terminal, or every 10 %)."""

    def __init__(self, label: str, *, quiet: bool = False):
        self.label, self.quiet = label, quiet
        self.tty = sys.stderr.isatty()
        self.last = -1
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        pct = 100 * done // total
        step = 1 if self.tty else 10
        if pct // step == self.last // step and done != total:
            return
        self.last = pct
        el = time.perf_counter() - self.t0
        eta = el / done * (total - done) if done else 0.0
        end = "\r" if self.tty and done != total else "\n"
        print(f"  {self.label}: {pct:3d}% ({done}/{total} steps, {el:5.1f} s, ~{eta:4.1f} s left)",
              end=end, file=sys.stderr, flush=True)


def cmd_build(args) -> int:
    paths = build(args.fmu_dir, force=args.force, log=print)
    for name, path in paths.items():
        problems = validate(path)
        print(f"{path}: {'valid' if not problems else 'INVALID'}")
        for p in problems:
            print(f"  - {p}")
        if problems:
            return 1
    return 0


def _scenario_from(args) -> Scenario:
    plant, controller = parse_overrides(args.set)
    if args.plant_form:
        plant.setdefault("form", args.plant_form)
    if args.scheme:
        controller.setdefault("scheme", args.scheme)
    return Scenario(t_stop=args.stop_time, h=args.step, plant=plant, controller=controller,
                    coupling=args.coupling)


def cmd_simulate(args) -> int:
    from .study.plots import save_all
    from .study.results import summary, write_csv

    out_dir = Path(args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    base = _scenario_from(args)
    build(args.fmu_dir, log=None if args.quiet else print)
    modes = ("event", "time") if args.trigger == "both" else (args.trigger,)
    results, failed = {}, False
    for mode in modes:
        sc = replace(base, controller={**base.controller, "trigger": mode})
        name = "result.csv" if mode == modes[0] else f"result_{mode}_triggered.csv"
        t0 = time.perf_counter()
        try:
            res = run_closed_loop(sc, fmu_dir=args.fmu_dir, build_missing=False,
                                  progress=Progress(f"{mode}-triggered", quiet=args.quiet))
        except SimulationError as e:
            partial = out_dir / name.replace(".csv", "_partial.csv")
            write_csv(e.result, partial)
            print(f"error: {mode}-triggered run stopped at t = {e.time:g} s: {e}", file=sys.stderr)
            print(f"       the {len(e.result)} rows recorded before the failure are in {partial}", file=sys.stderr)
            failed = True
            continue
        wall = time.perf_counter() - t0
        write_csv(res, out_dir / name)
        results[mode] = (res, wall, name)
    if not results:
        return 1

    t_settle = settle_time(base.t_stop)
    report = {"scenario": {"t_stop": base.t_stop, "h": base.h, "plant": base.plant_parameters(),
                           "controller": base.controller, "coupling": base.coupling, "t_settle": t_settle},
              "paper_table2": {"event": list(PAPER_TABLE2_ETC), "time": PAPER_TABLE2_TTC}}
    for mode, (res, wall, name) in results.items():
        # the last row is the sample at t_stop, whose control is never applied: counts and
        # metrics cover the samples of [0, t_stop), as Table 2's 4000 = 20 s / 5 ms
        report[mode] = summary(res[:-1], t_settle=t_settle,
                               extra={"wall_time_s": round(wall, 3), "csv": name})
    (out_dir / "summary.json").write_text(json.dumps(report, indent=2))

    first = results[modes[0]][0]
    tt = results.get("time")
    figures = [] if args.no_plots else save_all(
        first[:-1], out_dir, t_settle=t_settle,
        time_triggered_count=int(len(tt[0]) - 1) if tt else None)
    print(_table(results, base))
    print(f"wrote {out_dir / 'summary.json'}, " + ", ".join(str(out_dir / r[2]) for r in results.values())
          + (f" and {len(figures)} figures" if figures else ""))
    return 1 if failed else 0


def settle_time(t_stop: float) -> float:
    """Errors 'after convergence' are taken from T_SETTLE on, or over the second half of a shorter run."""
    return T_SETTLE if t_stop > T_SETTLE else 0.5 * t_stop


def _table(results, sc: Scenario) -> str:
    """Transmissions per channel (ours and Table 2) and tracking error after convergence."""
    from .study.results import channel_metrics

    t_settle = settle_time(sc.t_stop)
    lines = [f"paper scenario: {sc.t_stop:g} s at h = {sc.h * 1e3:g} ms "
             f"(paper: 20 s at 5 ms); errors over t >= {t_settle:g} s"]
    head = f"{'':28s}" + "".join(f"{c:>9s}" for c in CHANNELS)
    lines.append(head)
    metrics = {m: channel_metrics(r[0][:-1], t_settle=t_settle) for m, r in results.items()}
    for mode, met in metrics.items():
        lines.append(f"{'transmissions, ' + mode + '-trig.':28s}" + "".join(f"{met[c]['transmissions']:9d}" for c in CHANNELS))
    lines.append(f"{'paper Table 2, event-trig.':28s}" + "".join(f"{v:9d}" for v in PAPER_TABLE2_ETC))
    lines.append(f"{'paper Table 2, time-trig.':28s}" + "".join(f"{PAPER_TABLE2_TTC:9d}" for _ in CHANNELS))
    for mode, met in metrics.items():
        lines.append(f"{'max |error|, ' + mode + '-trig.':28s}" + "".join(f"{met[c]['max_abs_after']:9.4f}" for c in CHANNELS))
    lines.append("(errors in rad for phi, theta, psi and m for z, x, y)")
    return "\n".join(lines)


def cmd_bench(args) -> int:
    from .study.inprocess import run_inprocess

    sc = Scenario(t_stop=args.stop_time, h=args.step)
    build(args.fmu_dir)
    # what the in-process loop keeps (states, errors, held inputs), and every output
    same = ([f"plant.{c}" for c in CHANNELS] + [f"controller.v1_{i}" for i in range(1, 7)]
            + [f"controller.u_a_{i}" for i in range(1, 7)])
    n = int(round(sc.t_stop / sc.h))
    best = {}
    for rep in range(args.repeat):
        t0 = time.perf_counter()
        run_inprocess(sc)
        times = {"in-process cores": time.perf_counter() - t0}
        for label, record in (("FMUs, same 18 signals", same), ("FMUs, all 80 outputs", None)):
            t0 = time.perf_counter()
            run_closed_loop(sc, fmu_dir=args.fmu_dir, build_missing=False, record=record)
            times[label] = time.perf_counter() - t0
        print(f"run {rep + 1}: " + ", ".join(f"{k} {v:.2f} s" for k, v in times.items()))
        for k, v in times.items():
            best[k] = min(best.get(k, v), v)
    core = best["in-process cores"]
    print(f"best of {args.repeat} ({sc.t_stop:g} s at h = {sc.h * 1e3:g} ms, {n} steps):")
    for k, v in best.items():
        extra = "" if k == "in-process cores" else f", ratio {v / core:.2f} (FMI layer adds {100 * (v / core - 1):.0f} %)"
        print(f"  {k:24s} {v:6.2f} s  {v / n * 1e6:5.0f} us/step{extra}")
    return 0


def cmd_reproduce(args) -> int:
    """The whole study (schemes x triggers) through the FMUs: figures, Table 2, metrics, REPORT.md."""
    from .study.reproduce import COMPARISON, reproduce

    schemes = [s.strip() for item in args.schemes for s in item.split(",") if s.strip()]
    triggers = [s.strip() for item in args.triggers for s in item.split(",") if s.strip()]
    out = reproduce(args.output, fmu_dir=args.fmu_dir, t_stop=args.stop_time, h=args.step,
                    schemes=schemes, triggers=triggers, workers=args.workers, progress=not args.quiet,
                    comparison=None if args.no_comparison else COMPARISON)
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


def cmd_campaign(args) -> int:
    """A fault campaign on dask.distributed; resumes by skipping the cases already finished."""
    from .campaign.runner import run_campaign
    from .campaign.report import summarise
    from .campaign.spec import load_spec

    spec = load_spec(args.spec)
    out = Path(args.output or Path("campaigns_out") / spec.name)
    rows = run_campaign(spec, out, fmu_dir=args.fmu_dir, scheduler=args.scheduler, n_workers=args.workers,
                        quiet=args.quiet, max_cases=args.max_cases)
    report = summarise(spec, rows, out)
    counts = ", ".join(f"{k} {v}" for k, v in report["counts"].items() if v)
    print(f"campaign {spec.name}: {len(rows)} of {len(spec.cases())} cases finished ({counts})")
    for c in report["stops_coping"]:
        per = "; ".join(f"{o} at {', '.join(map(str, c[o + '_at']))}" for o in
                        ("converged", "bounded", "diverged", "fmu_error", "failed") if o + "_at" in c)
        print(f"  {c['line']}: {per}")
    print(f"results: {out / 'results.csv'}, summary: {out / 'summary.md'}")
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


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quadfmu", description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="folder of the built FMUs (default: fmus)")
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="build and validate both FMUs")
    b.add_argument("--force", action="store_true", help="rebuild even when up to date")
    b.set_defaults(func=cmd_build)

    s = sub.add_parser("simulate", help="run the paper's scenario (Sect. 5) through the FMUs")
    s.add_argument("--stop-time", type=float, default=STOP_TIME, help="s (default: %(default)s)")
    s.add_argument("--step", type=float, default=STEP, help="communication step, s (default: %(default)s)")
    s.add_argument("--trigger", choices=("both", "event", "time"), default="both",
                   help="transmission mode(s) to run (default: both, for Table 2)")
    s.add_argument("--scheme", choices=("FTCFB", "CFB", "DSC"), help="controller variant (default FTCFB)")
    s.add_argument("--plant-form", choices=("channel", "rigid_body"),
                   help="translation model of the plant (default: channel, see docs/DEPARTURES.md)")
    s.add_argument("--coupling", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    s.add_argument("--set", action="append", metavar="COMP.NAME=VALUE",
                   help="FMU parameter override, e.g. --set controller.mu_1=0.3 --set plant.rho_4=0.6")
    s.add_argument("--output", "-o", default="results", help="output folder (default: %(default)s)")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    s.add_argument("--quiet", action="store_true", help="no progress output")
    s.set_defaults(func=cmd_simulate)

    r = sub.add_parser("reproduce", help="the paper's study: every scheme and trigger, figures, tables, REPORT.md")
    r.add_argument("--output", "-o", default="reproduction", help="output folder (default: %(default)s)")
    r.add_argument("--stop-time", type=float, default=STOP_TIME, help="s (default: %(default)s)")
    r.add_argument("--step", type=float, default=STEP, help="communication step, s (default: %(default)s)")
    r.add_argument("--workers", type=int, default=2, help="worker processes (default: %(default)s)")
    r.add_argument("--schemes", nargs="+", default=["FTCFB,CFB,DSC"],
                   help="schemes, comma- or space-separated (default: FTCFB,CFB,DSC)")
    r.add_argument("--triggers", nargs="+", default=["event,time"],
                   help="triggers, comma- or space-separated (default: event,time)")
    r.add_argument("--no-comparison", action="store_true",
                   help="skip the scheme comparison at 0.5 ms with the paper's thrust conversion (Fig. 8)")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.set_defaults(func=cmd_reproduce)

    c = sub.add_parser("campaign", help="a fault campaign (TOML spec) through the FMUs on dask.distributed")
    c.add_argument("spec", help="campaign spec, e.g. campaigns/rho_severity.toml")
    c.add_argument("--output", "-o", help="results folder (default: campaigns_out/NAME)")
    c.add_argument("--scheduler", help="existing dask scheduler, e.g. tcp://HOST:8786 (default: a local cluster)")
    c.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    c.add_argument("--max-cases", type=int, help="run at most this many new cases (resume later)")
    c.add_argument("--quiet", action="store_true", help="no progress output")
    c.set_defaults(func=cmd_campaign)

    from .interop.container import register as register_container
    from .interop.ssp import register as register_ssp
    register_ssp(sub)
    register_container(sub)

    k = sub.add_parser("bench", help="wall time through the FMUs vs the cores in-process")
    k.add_argument("--stop-time", type=float, default=STOP_TIME)
    k.add_argument("--step", type=float, default=STEP)
    k.add_argument("--repeat", type=int, default=3)
    k.set_defaults(func=cmd_bench)
    return p


def main(argv=None) -> int:
    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except FmuError as e:  # e.g. a parameter the FMU refused at initialization
        print(f"error: {e}", file=sys.stderr)
        return 2
    except (ValueError, KeyError) as e:
        print(f"error: {e.args[0] if e.args else e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
