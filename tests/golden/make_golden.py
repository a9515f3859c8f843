"""Write the golden files of tests/test_golden.py from the cores of one commit.

Run it against a clean checkout of the commit whose cores it should pin, e.g.

    git worktree add /tmp/golden-src HEAD
    PYTHONPATH=/tmp/golden-src python tests/golden/make_golden.py --src /tmp/golden-src
    git worktree remove /tmp/golden-src

Each golden run is the paper's Sect. 5 scenario (orchestration.study.scenario.Scenario with its
defaults: channel plant, faults from 8 s and 10 s, disturbances on, h = 1 ms), closed loop with
the two cores stepped in-process in the Gauss-Seidel order of orchestration/study/inprocess.py.
The closed loop only produces the input sequences; the goldens are then recorded open loop:

- controller: a fresh Controller is fed the recorded samples (eta, eta_dot, ref, ref_dot) at
  t_k = k h, k = 0..N, and at each one evaluate, commit, advance; every ControlOutput field is
  stored, with Lambda_hat and Gamma_hat as they are at t_k (before that step's advance, which is
  what the FMU outputs at t_k);
- plant: a fresh Plant is fed the controller's held commands (tau_T, u_a_1..6) of each step
  k = 0..N-1: u_f and b at t_k for those inputs (update_outputs), then step(t_k, h).

The script checks that the open-loop replays equal the closed loop bitwise, so the plant's
state trajectory is the controller's measurement input (stored once, as in_eta/in_eta_dot),
and the plant's inputs are the controller's outputs ctrl_tau_T/ctrl_u_a (stored once).
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np

from controller_fmu.core import Controller
from controller_fmu.parameters import ControllerParameters
from controller_fmu.reference import paper_reference
from fmu_common.tables import replace_flat
from orchestration.study.scenario import Scenario
from plant_fmu.dynamics import Plant
from plant_fmu.parameters import PlantParameters

HERE = Path(__file__).resolve().parent
# (file stem, controller overrides, plant overrides, t_stop [s])
RUNS = (
    ("paper_event", {}, {}, 20.0),
    ("paper_time", {"trigger": "time"}, {}, 5.0),
)
# eq. (1) plant driven open loop by the first 2 s of the event run's commands
RIGID_BODY = ("paper_event", {"form": "rigid_body"}, 2.0)
VECTOR_FIELDS = ("u_a", "beta", "alpha1", "alpha2", "v1", "zeta2", "eta_d", "eta_d_dot", "fuzzy_S")


def closed_loop(sc: Scenario):
    """Inputs of both cores over the scenario, and the closed loop's own outputs for the check."""
    plant = Plant(replace_flat(PlantParameters(), sc.plant_parameters()))
    ctrl = Controller(replace_flat(ControllerParameters(), sc.controller))
    n = int(round(sc.t_stop / sc.h))
    rec = {k: [] for k in ("eta", "eta_dot", "ref", "ref_dot", "beta")}
    for k in range(n + 1):
        t = k * sc.h
        x = plant.x
        ref, ref_dot = paper_reference(t)
        out = ctrl.evaluate(t, x[:6], x[6:], ref, ref_dot)
        for key, v in (("eta", x[:6]), ("eta_dot", x[6:]), ("ref", ref), ("ref_dot", ref_dot), ("beta", out.beta)):
            rec[key].append(np.array(v, dtype=float))
        if k == n:
            break
        ctrl.commit(out)
        ctrl.advance(t, sc.h, out)
        plant.step(t, sc.h, out.tau_T, out.u_a[:3], out.u_a[3:])
    return {key: np.array(v) for key, v in rec.items()}


def controller_open_loop(cp: ControllerParameters, h: float, inputs) -> dict[str, np.ndarray]:
    ctrl = Controller(cp)
    n1 = len(inputs["eta"])
    cols = {f: [] for f in VECTOR_FIELDS + ("events", "tau_T", "Lambda_hat", "Gamma_hat", "margin")}
    for k in range(n1):
        t = k * h
        cols["Lambda_hat"].append(ctrl.Lambda_hat)
        cols["Gamma_hat"].append(ctrl.Gamma_hat)
        u_prev = ctrl.u_a.copy()
        out = ctrl.evaluate(t, inputs["eta"][k], inputs["eta_dot"][k], inputs["ref"][k], inputs["ref_dot"][k])
        for f in VECTOR_FIELDS:
            cols[f].append(np.array(getattr(out, f), dtype=float))
        cols["events"].append(np.array(out.events, dtype=bool))
        cols["tau_T"].append(float(out.tau_T))
        # signed distance of the trigger test (16)/(27) from its threshold, relative to it
        thr = np.asarray(cp.mu) * np.abs(u_prev) + np.asarray(cp.s2)
        cols["margin"].append((np.abs(out.beta - u_prev) - thr) / thr)
        ctrl.commit(out)
        ctrl.advance(t, h, out)
    return {**{f: np.array(v) for f, v in cols.items()}, "transmissions": ctrl.transmissions.copy()}


def plant_open_loop(pp: PlantParameters, h: float, tau_T, u_a, n: int) -> dict[str, np.ndarray]:
    plant = Plant(pp)
    x, u_f, b = [list(plant.x)], [], []
    for k in range(n):
        t = k * h
        torques, virtual = tuple(u_a[k, :3]), tuple(u_a[k, 3:])
        plant.update_outputs(t, float(tau_T[k]), torques, virtual)
        u_f.append(list(plant.u_f))
        b.append(list(plant.b))
        plant.step(t, h, float(tau_T[k]), torques, virtual)
        x.append(list(plant.x))
    return {"x": np.array(x), "u_f": np.array(u_f), "b": np.array(b)}


def git(src: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(src), *args], check=True, capture_output=True, text=True).stdout.strip()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, required=True, help="checkout whose cores are imported (on PYTHONPATH)")
    ap.add_argument("-o", "--output", type=Path, default=HERE)
    args = ap.parse_args(argv)
    import controller_fmu
    import plant_fmu

    src = args.src.resolve()
    for mod in (controller_fmu, plant_fmu):  # the cores really come from --src
        if Path(mod.__file__).resolve().parent.parent != src:
            raise SystemExit(f"{mod.__name__} is imported from {mod.__file__}, not from {src}; set PYTHONPATH={src}")
    dirty = git(src, "status", "--porcelain", "--", "controller_fmu", "plant_fmu", "fmu_common")
    if dirty:
        raise SystemExit(f"{src} has uncommitted changes to the cores:\n{dirty}")
    commit = git(src, "rev-parse", "HEAD")

    meta = {"generator": "tests/golden/make_golden.py", "commit": commit,
            "commit_subject": git(src, "log", "-1", "--format=%s"),
            "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
            "runs": {}}
    event_inputs = None
    for stem, ctrl_over, plant_over, t_stop in RUNS:
        sc = Scenario(t_stop=t_stop, controller=dict(ctrl_over), plant=dict(plant_over))
        cp = replace_flat(ControllerParameters(), sc.controller)
        pp = replace_flat(PlantParameters(), sc.plant_parameters())
        cl = closed_loop(sc)
        n = len(cl["eta"]) - 1
        c = controller_open_loop(cp, sc.h, cl)
        assert np.array_equal(c["beta"], cl["beta"]), "the open-loop controller replay left the closed loop"
        p = plant_open_loop(pp, sc.h, c["tau_T"], c["u_a"], n)
        assert np.array_equal(p["x"], np.hstack([cl["eta"], cl["eta_dot"]])), "the open-loop plant replay left the closed loop"
        arrays = {f"in_{k}": cl[k] for k in ("eta", "eta_dot", "ref", "ref_dot")}
        arrays.update({f"ctrl_{f}": c[f] for f in VECTOR_FIELDS + ("events", "tau_T", "Lambda_hat", "Gamma_hat")})
        arrays.update({"plant_u_f": p["u_f"], "plant_b": p["b"]})
        np.savez_compressed(args.output / f"{stem}.npz", **arrays)
        later = c["margin"][1:]
        if cp.trigger == "event":
            event_inputs = (cl, c, sc.h)
        meta["runs"][stem] = {
            "file": f"{stem}.npz", "t_stop_s": t_stop, "h_s": sc.h, "samples": n + 1,
            "controller_overrides": ctrl_over, "plant_parameters": sc.plant_parameters(),
            "transmissions": c["events"].sum(axis=0).tolist(),
            "closest_trigger_decision": (None if cp.trigger == "time" else
                                         float(np.abs(later).min())),
            "arrays": {k: list(v.shape) for k, v in arrays.items()},
            "bytes": (args.output / f"{stem}.npz").stat().st_size,
        }
    stem, plant_over, t_stop = RIGID_BODY
    cl, c, h = event_inputs
    n = int(round(t_stop / h))
    pp = replace_flat(PlantParameters(), {**Scenario().plant_parameters(), **plant_over})
    p = plant_open_loop(pp, h, c["tau_T"], c["u_a"], n)
    assert np.all(np.isfinite(p["x"])) and np.abs(p["x"][:, :2]).max() < np.pi / 2
    file = f"plant_rigid_body_{int(t_stop)}s.npz"
    arrays = {"in_tau_T": c["tau_T"][:n], "in_u_a": c["u_a"][:n], "plant_x": p["x"], "plant_u_f": p["u_f"],
              "plant_b": p["b"]}
    np.savez_compressed(args.output / file, **arrays)
    meta["runs"]["plant_rigid_body"] = {
        "file": file, "t_stop_s": t_stop, "h_s": h, "steps": n, "driven_by": f"{stem}.npz ctrl_tau_T, ctrl_u_a",
        "plant_parameters": plant_over, "arrays": {k: list(v.shape) for k, v in arrays.items()},
        "bytes": (args.output / file).stat().st_size}
    meta["controller_parameters"] = dataclasses.asdict(ControllerParameters())
    meta["plant_parameters"] = dataclasses.asdict(PlantParameters())
    (args.output / "golden.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(json.dumps({k: {"bytes": v["bytes"], "closest": v.get("closest_trigger_decision")}
                      for k, v in meta["runs"].items()}), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
