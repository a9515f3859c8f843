"""`quadfmu tune VEHICLE`: a controller profile for a rotor vehicle of one's own.

Two steps (README, "Your own vehicle"):

1. **Derive** from a shipped rotor profile (x500.ssv by default) what follows from the vehicle's
   physics alone: the controller's model values (m, Ix, Iy, Iz, a, f_max, k_m, rotor_layout) are
   the vehicle's; the bias-estimate gains k1_i are scaled by (g_i of the profile's vehicle / g_i
   of this one)^2, which keeps the integral action in rad/s^2 and m/s^2 (g Lambda_hat' = k1 g^2
   zeta2, the rule x500.ssv was made with, docs/evidence/flight/DESIGN_x500.md #1); the
   observer's motor lag dob_tau is the vehicle's tau_motor. On the profile's own vehicle this is
   the profile itself (tests/test_tune.py).
2. **Search** the bandwidths that the motor lag and the authority set, which no rule gives (PX4's
   SIH quadrotor with its 0.05 s thrusters is lost with x500.ssv's, saturated 86 % of the time):
   random scales of the attitude gains, the observers' bandwidths, the x, y gains, the attitude
   reference filter wn_d and the x, y prediction over its delay (KNOBS), each run in-process
   (orchestration/study/inprocess.py: the cores of the FMUs, the master's order) through the
   physical scenario scaled to the vehicle (profiles.physical_faults), event- and time-triggered.
   Each candidate gets the largest of its violations of issue 8's targets (score(): 1 = at a
   target); the best few at the profile's step are flown at 1 and 10 ms too, and the best over
   all three steps is written, every value with where it came from.

A single run of the event-triggered loop is chaotic, so the pick is a candidate, not a proof:
`quadfmu spread --vehicle V --controller-profile P` checks it through the FMUs over perturbed runs.
"""
from __future__ import annotations

import logging
import math
import os
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from controller_fmu import profiles as controller_profiles
from fmu_common import ssv

from .. import sigint
from .profiles import NAME, Profile, _vehicle_g_i, load_vehicle, profile, vehicle_start_values
from .scenario import CHANNELS, PAPER_TABLE2_ETC, Scenario

log = logging.getLogger(__name__)

ERROR_TARGET = 0.05  # rad or m, |error| after 12 s (issue 8)
SATURATION_TARGET = 0.05  # 1, share of the samples after 2 s with the mixer saturated (issue 8)
RATIO_TARGET = 1.2  # 1, event-triggered error over time-triggered (issue 8's "within 20 %")
T_SETTLE, T_SAT = 12.0, 2.0  # s
STEPS = (0.001, 0.005, 0.01)  # s, the steps issue 8's targets are checked at
REFINE_SIGMA = 0.15  # the local search's jitter of each scale, in log
MODEL_VALUES = ("m", "Ix", "Iy", "Iz", "a", "f_max", "k_m")

# knob -> (controller parameters it scales, range of the scale); log-uniform in the range
KNOBS: dict[str, tuple[tuple[str, ...], tuple[float, float]]] = {
    "attitude gains": (("p1_1", "p1_2", "p1_3", "p2_1", "p2_2", "p2_3"), (0.5, 1.5)),
    "attitude observer": (("dob_wn_1", "dob_wn_2", "dob_wn_3"), (0.3, 1.5)),
    "z observer": (("dob_wn_4",), (0.6, 1.5)),
    "x, y gains": (("p1_5", "p1_6", "p2_5", "p2_6"), (0.7, 2.5)),
    "x, y observer": (("dob_wn_5", "dob_wn_6"), (0.6, 1.5)),
    "attitude reference filter": (("wn_d",), (0.5, 1.5)),
    "x, y prediction beyond the filter": (("dob_lead_5", "dob_lead_6"), (0.5, 2.5)),
}


def derive(vehicle: str, base: str = "x500") -> dict[str, tuple[object, str]]:
    """Controller profile values for `vehicle` (a shipped name or an .ssv path) derived from rotor
    profile `base`: {name: (value, where it came from)} (step 1 of the module docstring)."""
    p = profile(base)
    if p.vehicle is None:
        raise ValueError(f"base = {base!r}: a controller profile is derived from a rotor profile "
                         "(flight, x500, x500_exact), not the paper's")
    v, v0 = load_vehicle(vehicle), load_vehicle(p.vehicle)
    src = controller_profiles.sources(p.controller_profile)
    out: dict[str, tuple[object, str]] = {
        k: (val, f"as {base}.ssv: {src.get(k, 'its value')}") for k, val in controller_profiles.load(p.controller_profile).items()}
    for k in MODEL_VALUES:
        out[k] = (float(v[k]), f"model value: {k} of vehicle {vehicle}")
    out["rotor_layout"] = (v["layout"], f"model value: layout of vehicle {vehicle}")
    g, g0 = _vehicle_g_i(v), _vehicle_g_i(v0)
    for i in range(6):
        k = f"k1_{i + 1}"
        k1 = float(out[k][0]) * (g0[i] / g[i]) ** 2
        out[k] = (k1, f"{base}.ssv's {out[k][0]:g} x (g_{i + 1} of {p.vehicle} / g_{i + 1} of this vehicle)^2 = "
                      f"({g0[i]:.4g} / {g[i]:.4g})^2: the same integral action in rad/s^2 or m/s^2")
    out["dob_tau"] = (float(v["tau_motor"]), f"the observer's motor lag: tau_motor of vehicle {vehicle}")
    return out


def _scaled(derived: dict, scales: dict[str, float]) -> dict:
    values = {k: v for k, (v, _) in derived.items()}
    for knob, s in scales.items():
        for name in KNOBS[knob][0]:
            if name.startswith("dob_lead_"):  # the prediction: the filter's delay 2/wn_d, plus a scaled rest
                continue
            values[name] = float(values[name]) * s
    lead = "x, y prediction beyond the filter"
    if scales.get("attitude reference filter", 1.0) != 1.0 or scales.get(lead, 1.0) != 1.0:
        for n in KNOBS[lead][0]:
            rest = max(float(derived[n][0]) - 2.0 / float(derived["wn_d"][0]), 0.0)
            values[n] = 2.0 / values["wn_d"] + rest * scales.get(lead, 1.0)
    return values


@dataclass
class Flight:
    """One in-process run: largest |error| after 12 s per channel, share saturated after 2 s,
    transmissions per channel (over [0, t_stop), as Table 2 counts)."""
    error: np.ndarray
    saturated: float
    transmissions: np.ndarray
    diverged: bool = False


def fly(vehicle: str, controller: dict, h: float, trigger: str, t_stop: float = 20.0) -> Flight:
    from .inprocess import error_after, run_inprocess

    sc = Scenario(t_stop=t_stop, h=h, plant=vehicle_start_values(vehicle, h), controller={**controller, "trigger": trigger})
    try:
        with np.errstate(all="ignore"):
            r = run_inprocess(sc)
    except (ArithmeticError, ValueError, RuntimeError):  # a candidate the vehicle does not survive
        return Flight(np.full(6, np.inf), 1.0, np.full(6, 10 ** 9), diverged=True)
    t = r["time"][:-1]
    err = error_after(r, T_SETTLE)
    ok = np.isfinite(err).all()
    return Flight(err if ok else np.full(6, np.inf), float(r["saturated"][:-1][t >= T_SAT].mean()),
                  np.asarray(r["n_tx"], float), diverged=not ok)


def violations(event: Flight, time: Flight) -> dict[str, float]:
    """Each of issue 8's targets as a ratio, 1 at the target: errors, saturation, transmissions
    (event-triggered against Table 2) and event over time-triggered error (against 1.2)."""
    err = max(float(event.error.max()), float(time.error.max())) / ERROR_TARGET
    sat = max(event.saturated, time.saturated) / SATURATION_TARGET
    tx = float((event.transmissions / np.asarray(PAPER_TABLE2_ETC, float)).max())
    with np.errstate(all="ignore"):
        ratio = float(np.nanmax(event.error / np.maximum(time.error, 1e-12))) / RATIO_TARGET
    return {"error": err, "saturation": sat, "transmissions": tx, "event/time": ratio}


def score(v: dict[str, float]) -> float:
    """What the search minimises: the worst of errors, saturation and transmissions (the event/time
    ratio is reported, not scored: with errors of a few mm it is mostly chaos)."""
    s = max(v["error"], v["saturation"], v["transmissions"])
    return s if math.isfinite(s) else math.inf


@dataclass
class Candidate:
    scales: dict[str, float]
    values: dict
    results: dict  # h -> (event Flight, time Flight, violations)

    @property
    def score(self) -> float:
        return max(score(r[2]) for r in self.results.values())


def evaluate(vehicle: str, cand: Candidate, h: float) -> None:
    sigint.raise_if_pending()  # a Ctrl-C that came while numba loaded the kernels (orchestration/sigint.py)
    ev, tt = fly(vehicle, cand.values, h, "event"), fly(vehicle, cand.values, h, "time")
    cand.results[h] = (ev, tt, violations(ev, tt))


def tune(vehicle: str, *, base: str = "x500", candidates: int = 100, refine: int = 60, finalists: int = 3, seed: int = 0,
         h: Optional[float] = None, progress: Optional[Callable[[int, int], None]] = None) -> tuple[Candidate, dict, list[Candidate]]:
    """Search (step 2 of the module docstring): the derived profile and candidates - 1 random
    scalings at step h (default: base's), then `refine` jitters of the best so far (log-normal,
    REFINE_SIGMA), then the best `finalists` at every step of STEPS.
    Returns (the best, the derived values with sources, every candidate evaluated)."""
    p: Profile = profile(base)
    h = p.h if h is None else h
    derived = derive(vehicle, base)
    rng = random.Random(seed)
    pool = [Candidate({k: 1.0 for k in KNOBS}, _scaled(derived, {}), {})]
    for _ in range(candidates - 1):
        scales = {k: math.exp(rng.uniform(math.log(lo), math.log(hi))) for k, (_, (lo, hi)) in KNOBS.items()}
        pool.append(Candidate(scales, _scaled(derived, scales), {}))
    steps = [s for s in STEPS if s != h]
    total = len(pool) + refine + finalists * len(steps)
    for i, cand in enumerate(pool):
        evaluate(vehicle, cand, h)
        if progress:
            progress(i + 1, total)
    for i in range(refine):  # local search: jitter the best so far, keep what is better
        best = min(pool, key=lambda c: c.score)
        scales = {k: float(np.clip(s * math.exp(rng.gauss(0.0, REFINE_SIGMA)), *KNOBS[k][1]))
                  for k, s in best.scales.items()}
        cand = Candidate(scales, _scaled(derived, scales), {})
        evaluate(vehicle, cand, h)
        pool.append(cand)
        if progress:
            progress(candidates + i + 1, total)
    finals = sorted(pool, key=lambda c: c.score)[:finalists]
    for j, cand in enumerate(finals):
        for s in steps:
            evaluate(vehicle, cand, s)
        if progress:
            progress(len(pool) + (j + 1) * len(steps), total)
    return min(finals, key=lambda c: c.score), derived, pool


def profile_values(best: Candidate, derived: dict, *, vehicle: str, base: str, candidates: int, seed: int) -> dict:
    """{name: (value, source)} of the tuned profile: derived values, and the searched ones with how."""
    out = dict(derived)
    steps = ", ".join(f"{h * 1e3:g}" for h in sorted(best.results))
    for knob, s in best.scales.items():
        for name in KNOBS[knob][0]:
            if name.startswith("dob_lead_"):
                why = (f"2/wn_d (the reference filter's delay) plus {base}.ssv's rest beyond it x {s:.3f}")
            else:
                why = f"{base}.ssv's {derived[name][0]:g} x {s:.3f} ({knob})"
            out[name] = (best.values[name], f"quadfmu tune: {why}; the best of {candidates} candidates "
                                            f"(seed {seed}) flown in-process at {steps} ms, score {best.score:.3f} "
                                            "(1 = at issue 8's error, saturation or transmission target)")
    return out


def write(path, values: dict, *, name: str, vehicle: str, base: str) -> None:
    ssv.write(path, {k: v for k, (v, _) in values.items()}, name=name,
              sources={k: why for k, (_, why) in values.items()},
              description=f"controller profile for vehicle {vehicle}, made by quadfmu tune from {base}.ssv; "
                          "values not listed keep the paper profile's")


def report(best: Candidate) -> str:
    """The best candidate per step and mode, against the targets."""
    lines = [f"{'':22s}" + "".join(f"{c:>8s}" for c in CHANNELS) + "   saturated"]
    for h in sorted(best.results):
        ev, tt, v = best.results[h]
        for mode, f in (("event", ev), ("time", tt)):
            lines.append(f"{f'{h * 1e3:g} ms, {mode}: |error|':22s}" + "".join(f"{e:8.4f}" for e in f.error)
                         + f"   {100 * f.saturated:.1f} %")
        lines.append(f"{f'{h * 1e3:g} ms, transmissions':22s}" + "".join(f"{int(n):8d}" for n in ev.transmissions))
        lines.append(f"{'':22s}" + "  ".join(f"{k} {x:.2f}" for k, x in v.items()))
    lines.append(f"{'paper Table 2':22s}" + "".join(f"{n:8d}" for n in PAPER_TABLE2_ETC))
    lines.append(f"score {best.score:.3f} (the largest error, saturation or transmission ratio to its target; "
                 f"under 1 meets them all in these runs)")
    return "\n".join(lines)


def cmd_tune(args) -> int:
    from ..cli import Progress

    vehicle = args.vehicle
    load_vehicle(vehicle)  # a bad file is named before the search
    name = args.name or (ssv.set_name(vehicle) if vehicle.endswith(".ssv") else vehicle)
    if not NAME.fullmatch(name):
        raise ValueError(f"--name {name!r} (default: the vehicle's ssv:ParameterSet name): a profile's name is "
                         "letters, digits and '_', not starting with a digit (it names results, archives and FMUs)")
    out = args.output or f"{name}_controller.ssv"
    if not out.endswith(".ssv"):
        raise ValueError(f"--output {out!r}: a controller profile is an .ssv file (--controller-profile "
                         "reads a path that ends in .ssv)")
    if vehicle.endswith(".ssv") and os.path.realpath(out) == os.path.realpath(vehicle):
        raise ValueError(f"--output {out!r} is the vehicle file itself; name another file")
    best, derived, pool = tune(vehicle, base=args.base, candidates=args.candidates, refine=args.refine,
                               seed=args.seed, h=args.step,
                               progress=Progress(f"tune {name}", quiet=args.quiet, unit="evaluations"))
    values = profile_values(best, derived, vehicle=vehicle, base=args.base, candidates=len(pool), seed=args.seed)
    Path(out).parent.mkdir(parents=True, exist_ok=True)  # output_file checked that it can be made
    write(out, values, name=name, vehicle=vehicle, base=args.base)
    print(f"controller profile {name!r} for vehicle {vehicle}, from {args.base}.ssv; the best of {len(pool)} "
          f"candidates, flown in-process through the physical scenario (20 s):")
    print(report(best))
    print(f"wrote {out}; check it through the FMUs over perturbed runs with:\n"
          f"  quadfmu spread --vehicle {vehicle} --controller-profile {out}")
    return 0 if best.score < 1 else 1


def register(subparsers) -> None:
    """Add the `tune` subcommand (cli.py wires it)."""
    from ..cli import _ranged, output_file, positive_int

    p = subparsers.add_parser(
        "tune", help="a controller profile for a rotor vehicle of your own (an .ssv file)",
        description="Derives a controller profile for VEHICLE from a shipped rotor profile (the vehicle's model "
                    "values, the bias-estimate gains scaled to its input gains, the observer's motor lag), then "
                    "searches the attitude and position bandwidths in-process through the physical scenario scaled "
                    "to the vehicle, against issue 8's targets (errors after 12 s under 0.05, mixer saturated under "
                    "5 %% after 2 s, transmissions under Table 2) at 1, 5 and 10 ms. Exit 0 when the best "
                    "candidate meets them in those runs, 1 when not (the profile is written either way).")
    p.add_argument("vehicle", help="the vehicle: an .ssv file of plant parameters (m, g, a, Ix, Iy, Iz, f_max, k_m, "
                                   "layout, tau_motor; e.g. examples/px4_sih_quadx/vehicle.ssv) or a shipped name")
    p.add_argument("--base", choices=("flight", "x500"), default="x500",
                   help="the rotor profile to start from (default: %(default)s)")
    p.add_argument("--candidates", type=positive_int, default=100,
                   help="random candidates, the derived profile among them (default: %(default)s)")
    p.add_argument("--refine", type=_ranged(int, "an integer", lambda v: 0 <= v <= 100000, "[0, 100000]"),
                   default=60, help="local-search candidates after them (default: %(default)s)")
    p.add_argument("--seed", type=_ranged(int, "an integer", lambda v: v >= 0, ">= 0"), default=0,
                   help="seed of the search (default: %(default)s)")
    p.add_argument("--step", type=_ranged(float, "a number", lambda v: 0 < v <= 0.05, "(0, 0.05] s"), default=None,
                   help="the step the search runs at (default: the base profile's, 0.005 s)")
    p.add_argument("--name", help="the profile's name (default: the vehicle's parameter-set name)")
    p.add_argument("--output", "-o", type=output_file, help="the profile to write (default: NAME_controller.ssv)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_tune)
