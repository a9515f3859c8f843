"""Golden outputs of both cores and both FMUs (the Reference-FMUs practice).

tests/golden/ holds recorded input sequences and the outputs today's cores gave for them,
written by tests/golden/make_golden.py from the commit named in tests/golden/golden.json (read
tests/golden/README.md). Each input sequence is the closed loop of the paper's Sect. 5 scenario,
but the tests replay it open loop, so a change in one core cannot hide behind the loop:

- paper_event.npz: 20 s event-triggered (20,001 samples at h = 1 ms; faults from 8 s and 10 s);
- paper_time.npz: the first 5 s of the time-triggered run;
- plant_rigid_body_2s.npz: the eq. (1) plant driven by the first 2 s of the event run's commands.

What is compared, at every step:
- every field of ControlOutput (u_a, beta, alpha1, alpha2, v1, zeta2, eta_d, eta_d_dot, tau_T,
  fuzzy_S), Lambda_hat and Gamma_hat at t_k, the plant's state, u_f and b;
- through the FMUs, every output of both modelDescriptions (the controller FMU for the first
  11 s of the event run, past both fault onsets, and all of the time run).

Tolerance: |got - want| <= 1e-9 * max(|want|, floor) for every value, where floor is the
signal's typical magnitude: the median of the non-zero |want| of that column over the run (a
column that is zero throughout must stay exactly zero). Why the floor: a value crossing zero
has no meaningful relative error, because rounding enters at the size of the terms it is built
from, and for these signals that is the signal's own typical size. A change of the equations
moves the outputs by far more than 1e-9 of it. Event decisions (event_i, n_tx_i) must be
identical at every step. The closest trigger decision of the event golden is 3.1e-6 of its
threshold from flipping (golden.json), so arithmetic that agrees to 1e-9 cannot flip one.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from controller_fmu.parameters import ControllerParameters
from fmu_common.tables import replace_flat
from orchestration.fmi.build import CONTROLLER, PLANT, fmu_path
from orchestration.fmi.master import Component, run
from plant_fmu.parameters import PlantParameters

GOLDEN = Path(__file__).resolve().parent / "golden"
_spec = importlib.util.spec_from_file_location("make_golden", GOLDEN / "make_golden.py")
make_golden = importlib.util.module_from_spec(_spec)  # the generator's replay functions
_spec.loader.exec_module(make_golden)
META = json.loads((GOLDEN / "golden.json").read_text())
RTOL = 1e-9
CONTROLLER_RUNS = ("paper_event", "paper_time")
VECTOR_FIELDS = make_golden.VECTOR_FIELDS


@pytest.fixture(scope="module", params=CONTROLLER_RUNS)
def golden_run(request):
    meta = META["runs"][request.param]
    with np.load(GOLDEN / meta["file"]) as z:
        return request.param, meta, {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def rigid_body():
    meta = META["runs"]["plant_rigid_body"]
    with np.load(GOLDEN / meta["file"]) as z:
        return meta, {k: z[k] for k in z.files}


def assert_matches(label: str, got, want, *, h: float) -> None:
    """Every value within RTOL of the golden, relative to max(|want|, the column's floor)."""
    got = np.asarray(got, dtype=float)
    want = np.asarray(want, dtype=float)
    assert got.shape == want.shape, f"{label}: shape {got.shape}, golden {want.shape}"
    g = got.reshape(len(got), -1)
    w = want.reshape(len(want), -1)
    floor = np.array([np.median(np.abs(c[c != 0])) if np.any(c != 0) else 0.0 for c in w.T])
    tol = RTOL * np.maximum(np.abs(w), floor)
    bad = ~(np.abs(g - w) <= tol)  # a nan fails too
    if bad.any():
        k, j = np.argwhere(bad)[0]
        ratio = np.nanmax(np.where(tol > 0, np.abs(g - w) / np.where(tol > 0, tol, 1.0), np.inf) * bad)
        raise AssertionError(
            f"{label}[{j}] leaves the golden first at step {k} (t = {k * h:.3f} s): got {float(g[k, j])!r}, "
            f"golden {float(w[k, j])!r}, allowed {tol[k, j]:.3g}; {int(bad.sum())} values off, worst "
            f"{ratio:.3g} x the tolerance")


def assert_same_events(label: str, got, want, *, h: float) -> None:
    got = np.asarray(got, dtype=bool)
    want = np.asarray(want, dtype=bool)
    assert got.shape == want.shape, f"{label}: shape {got.shape}, golden {want.shape}"
    if not np.array_equal(got, want):
        k, j = np.argwhere(got != want)[0]
        raise AssertionError(f"{label}: event decision of channel {j + 1} differs first at step {k} "
                             f"(t = {k * h:.3f} s): got {bool(got[k, j])}, golden {bool(want[k, j])}; "
                             f"{int((got != want).sum())} decisions differ")


# ----------------------------------------------------------------------------- the golden files
def test_golden_files_are_the_documented_runs():
    """The metadata names the generator and its commit; the arrays have the documented shapes;
    the event run reaches past both fault onsets (8 s, 10 s) and both fires and holds."""
    assert META["generator"] == "tests/golden/make_golden.py" and len(META["commit"]) == 40
    assert (GOLDEN / "make_golden.py").is_file()
    for meta in META["runs"].values():
        with np.load(GOLDEN / meta["file"]) as z:
            assert {k: list(z[k].shape) for k in z.files} == meta["arrays"]
            for k in z.files:
                assert z[k].dtype in (np.float64, np.bool_), k
                assert np.all(np.isfinite(z[k])), k
    ev = META["runs"]["paper_event"]
    assert ev["samples"] == 20001 and ev["t_stop_s"] == 20.0 and ev["h_s"] == 0.001
    with np.load(GOLDEN / ev["file"]) as z:
        events, b = z["ctrl_events"], z["plant_b"]
    assert 0 < events[1:].sum() < events[1:].size
    assert np.all(b[:7999] == 0) and np.all(np.abs(b[10100:]).max(axis=0) > 1.0)


# ----------------------------------------------------------------------------- core tier
def test_controller_core_matches_golden(golden_run):
    """A fresh Controller fed the recorded samples (evaluate, commit, advance at each) gives
    every recorded output at every step, and the same event decisions. The replay is the
    generator's own (make_golden.controller_open_loop), run here on the current cores."""
    name, meta, z = golden_run
    h = meta["h_s"]
    inputs = {k: z[f"in_{k}"] for k in ("eta", "eta_dot", "ref", "ref_dot")}
    got = make_golden.controller_open_loop(replace_flat(ControllerParameters(), meta["controller_overrides"]),
                                           h, inputs)
    assert_same_events(f"{name}: events", got["events"], z["ctrl_events"], h=h)
    for f in VECTOR_FIELDS + ("tau_T", "Lambda_hat", "Gamma_hat"):
        assert_matches(f"{name}: {f}", got[f], z[f"ctrl_{f}"], h=h)
    assert np.array_equal(got["transmissions"], z["ctrl_events"].sum(axis=0))


def _replay_plant(pp: PlantParameters, h: float, tau_T, u_a, n: int):
    got = make_golden.plant_open_loop(pp, h, tau_T, u_a, n)
    return got["x"], got["u_f"], got["b"]


def test_plant_core_matches_golden(golden_run):
    """A fresh Plant (channel form) fed the recorded commands gives the recorded state, u_f and b."""
    name, meta, z = golden_run
    h = meta["h_s"]
    n = len(z["in_eta"]) - 1
    pp = replace_flat(PlantParameters(), meta["plant_parameters"])
    x, u_f, b = _replay_plant(pp, h, z["ctrl_tau_T"], z["ctrl_u_a"], n)
    assert_matches(f"{name}: plant state", x, np.hstack([z["in_eta"], z["in_eta_dot"]]), h=h)
    assert_matches(f"{name}: plant u_f", u_f, z["plant_u_f"], h=h)
    assert_matches(f"{name}: plant b", b, z["plant_b"], h=h)


def test_rigid_body_plant_core_matches_golden(rigid_body):
    """form = "rigid_body" (eq. 1: thrust through the real attitude), 2 s open loop."""
    meta, z = rigid_body
    h = meta["h_s"]
    pp = replace_flat(PlantParameters(), meta["plant_parameters"])
    x, u_f, b = _replay_plant(pp, h, z["in_tau_T"], z["in_u_a"], meta["steps"])
    assert_matches("rigid body: plant state", x, z["plant_x"], h=h)
    assert_matches("rigid body: plant u_f", u_f, z["plant_u_f"], h=h)
    assert_matches("rigid body: plant b", b, z["plant_b"], h=h)


# ----------------------------------------------------------------------------- FMU tier
STATES = ("phi", "theta", "psi", "z", "x", "y")
MEAS = STATES + tuple(f"{s}_dot" for s in STATES)
REF = ("psi_d", "z_d", "x_d", "y_d")
# steps the controller FMU is run for, to keep the file's time down: the event run up to 11 s,
# past both fault onsets (8 s and 10 s); the core tier above covers all 20 s
FMU_STEPS = {"paper_event": 11000, "paper_time": 5000}


def _drive(fmu, name: str, parameters: dict, inputs: dict[str, np.ndarray], h: float, n_steps: int):
    """One FMU alone through the project's master, its inputs set from the recorded arrays at
    each t_k (then every output read, then fmi2DoStep(t_k, h))."""
    def external(t):
        k = int(round(t / h))
        return {f"{name}.{v}": float(col[min(k, len(col) - 1)]) for v, col in inputs.items()}

    return run([Component(name, str(fmu), parameters)], [], t_stop=n_steps * h, h=h, external=external)


@pytest.mark.fmu
def test_controller_fmu_matches_golden(fmu_dir, golden_run):
    """EventTriggeredController.fmu, driven by the recorded samples, gives every golden output
    at every step: held commands, beta, v1, phi_d/theta_d, the estimates, events and counters
    (the event run for its first 11 s, FMU_STEPS)."""
    name, meta, z = golden_run
    h = meta["h_s"]
    n = FMU_STEPS[name]
    z = {k: v[:n + 1] for k, v in z.items()}
    inputs = {v: z["in_eta"][:, i] for i, v in enumerate(STATES)}
    inputs |= {f"{v}_dot": z["in_eta_dot"][:, i] for i, v in enumerate(STATES)}
    inputs |= {v: z["in_ref"][:, i] for i, v in enumerate(REF)}
    inputs |= {f"{v}_dot": z["in_ref_dot"][:, i] for i, v in enumerate(REF)}
    res = _drive(fmu_path(CONTROLLER, fmu_dir), "controller", meta["controller_overrides"], inputs, h, n)
    c = lambda v: res[f"controller.{v}"]  # noqa: E731
    cols = lambda v, m: np.column_stack([c(f"{v}_{i}") for i in range(1, m + 1)])  # noqa: E731
    events = cols("event", 6)
    assert set(np.unique(events)) <= {0.0, 1.0}
    assert_same_events(f"{name} FMU: event_i", events.astype(bool), z["ctrl_events"], h=h)
    assert np.array_equal(cols("n_tx", 6), np.cumsum(z["ctrl_events"], axis=0))
    assert_matches(f"{name} FMU: tau_T", c("tau_T"), z["ctrl_tau_T"], h=h)
    assert_matches(f"{name} FMU: u_a_i", cols("u_a", 6), z["ctrl_u_a"], h=h)
    torques = np.column_stack([c(v) for v in ("tau_phi", "tau_theta", "tau_psi")])
    assert_matches(f"{name} FMU: tau_phi/theta/psi", torques, z["ctrl_u_a"][:, :3], h=h)
    assert_matches(f"{name} FMU: beta_i", cols("beta", 6), z["ctrl_beta"], h=h)
    assert_matches(f"{name} FMU: v1_i", cols("v1", 6), z["ctrl_v1"], h=h)
    assert_matches(f"{name} FMU: phi_d/theta_d", np.column_stack([c("phi_d"), c("theta_d")]),
                   z["ctrl_eta_d"][:, :2], h=h)
    assert_matches(f"{name} FMU: Lambda_hat_i", cols("Lambda_hat", 6), z["ctrl_Lambda_hat"], h=h)
    assert_matches(f"{name} FMU: Gamma_hat_i", cols("Gamma_hat", 3), z["ctrl_Gamma_hat"], h=h)


@pytest.mark.fmu
@pytest.mark.parametrize("which", ["paper_event", "plant_rigid_body"])
def test_plant_fmu_matches_golden(fmu_dir, which):
    """QuadrotorPlant.fmu, driven by the recorded commands, gives the golden state, u_f and b at
    every step (u_f is direct feedthrough: the row at t_k uses the commands of t_k)."""
    meta = META["runs"][which]
    h = meta["h_s"]
    with np.load(GOLDEN / meta["file"]) as z:
        z = {k: z[k] for k in z.files}
    if which == "plant_rigid_body":
        tau_T, u_a, x, u_f, b = z["in_tau_T"], z["in_u_a"], z["plant_x"], z["plant_u_f"], z["plant_b"]
        params = {"form": "rigid_body"}
    else:
        tau_T, u_a, u_f, b = z["ctrl_tau_T"], z["ctrl_u_a"], z["plant_u_f"], z["plant_b"]
        x = np.hstack([z["in_eta"], z["in_eta_dot"]])
        params = meta["plant_parameters"]
    n = len(u_f)
    inputs = {"tau_T": tau_T, "tau_phi": u_a[:, 0], "tau_theta": u_a[:, 1], "tau_psi": u_a[:, 2],
              "u_4": u_a[:, 3], "u_5": u_a[:, 4], "u_6": u_a[:, 5]}
    res = _drive(fmu_path(PLANT, fmu_dir), "plant", params, inputs, h, n)
    assert_matches(f"{which} FMU: states", np.column_stack([res[f"plant.{s}"] for s in MEAS]), x, h=h)
    # the last row's u_f has no golden (the golden plant never receives the commands of t_N)
    assert_matches(f"{which} FMU: u_f_i", np.column_stack([res[f"plant.u_f_{i}"] for i in range(1, 7)])[:n], u_f, h=h)
    assert_matches(f"{which} FMU: b_i", np.column_stack([res[f"plant.b_{i}"] for i in range(1, 7)])[:n], b, h=h)
