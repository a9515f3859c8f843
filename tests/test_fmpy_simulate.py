"""Each FMU alone through fmpy.simulate_fmu, with the inputs of the commands in examples/README.md.

How fmpy 0.3.32 runs a co-simulation FMU with an input file (fmpy/simulation.py, simulateCS and
Input), and what that means here:

* At every communication point t it sets each continuous Real input to the *linear
  interpolation* of the file at t, then calls fmi2DoStep(t, h); the FMU holds the value over the
  step (canInterpolateInputs is false). When the file's time column is the communication grid,
  the interpolation weight is exactly 1 and the value set is the file's sample, bit for bit:
  sample-and-hold, as in our master. Off the grid it would set interpolated values.
* It samples the outputs right after fmi2DoStep, before it applies the next input row. An
  output with direct feedthrough (the controller's tau_T, u_a_i, beta_i, v1_i, event_i) is then
  evaluated at t_k+1 from the inputs of t_k; our master reads it after setting the inputs of
  t_k+1. Only the first row (t = 0, read after initialization) and the outputs that depend on the
  controller's state alone (Lambda_hat_i, Gamma_hat_i) are comparable row by row.

Every run here is a plain fmpy.simulate_fmu in this one process, with nothing around it: the FMUs'
shim (orchestration/fmi/fmubuild.py) undoes what pythonfmu's loader leaves behind, which made a
second call segfault before (tests/test_reuse.py).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv

from controller_fmu.reference import paper_reference
from orchestration.fmi.fmuinstance import FmuInstance
from orchestration.study.scenario import Scenario, run_closed_loop

pytestmark = pytest.mark.fmu

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
EXAMPLE_CSV = EXAMPLES / "controller_inputs.csv"
H = 0.001

# examples/plant_hover.sh: trim thrust m*g, disturbances off, bias faults never start
HOVER = {"tau_T": 19.6, "d_scale": 0.0, **{f"b_onset_{i}": 1e9 for i in range(1, 7)}}
DRIFT = {"tau_T": 19.6}  # Table 1 disturbances on (the bias faults start only at 8 s and 10 s)
STATE_ONLY = [f"Lambda_hat_{i}" for i in range(1, 7)] + [f"Gamma_hat_{i}" for i in range(1, 4)]
HELD = ["tau_T", "tau_phi", "tau_theta", "tau_psi", "u_a_4", "u_a_5", "u_a_6"]


def simulate(fmu_path, **kwargs) -> np.ndarray:
    """Plain fmpy.simulate_fmu (fmpy wants the path as a str)."""
    return simulate_fmu(str(fmu_path), **kwargs)


def controller_io(fmu_path) -> tuple[list[str], list[str]]:
    md = read_model_description(str(fmu_path))
    ins = [v.name for v in md.modelVariables if v.causality == "input"]
    real_outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return ins, real_outs


def write_controller_inputs(path, fmu_dir="fmus", t_stop: float = 1.0) -> np.ndarray:
    """Record the controller's inputs (plant states and reference, as the controller received
    them) in a closed-loop run of the paper's scenario, as an fmpy input CSV; returns the run.

    Regenerate the example from the repository root:
      python -c "import sys; sys.path.insert(0, 'tests'); from test_fmpy_simulate import
                 write_controller_inputs as w; w('examples/controller_inputs.csv')"
    """
    ctrl = Path(fmu_dir) / "EventTriggeredController.fmu"
    if not ctrl.exists():
        from orchestration.fmi.build import build
        build(fmu_dir)
    ins, outs = controller_io(ctrl)
    res = run_closed_loop(Scenario(t_stop=t_stop, h=H), fmu_dir=fmu_dir,
                          record=[f"controller.{n}" for n in ins + outs])
    cols = ["time"] + [f"controller.{n}" for n in ins]
    with open(path, "w") as f:
        f.write(",".join(["time"] + ins) + "\n")
        for row in res:
            f.write(",".join(repr(float(row[c])) for c in cols) + "\n")  # repr: exact round trip
    return res


# ---------------------------------------------------------------------------- plant

def test_plant_hovers_at_trim_thrust(fmu_dir):
    r = simulate(fmu_dir / "QuadrotorPlant.fmu", start_values=HOVER, stop_time=5.0,
                     output_interval=H)
    assert len(r) == 5001 and r["time"][-1] == pytest.approx(5.0)
    # Sect. 5 initial state (0, 0, pi/4, 1, 1, 0), kept exactly: u4 = T - m*g = 0, no disturbance
    for name, start in (("phi", 0.0), ("theta", 0.0), ("psi", math.pi / 4), ("z", 1.0), ("x", 1.0), ("y", 0.0)):
        assert np.max(np.abs(r[name] - start)) <= 1e-9, name
        assert np.max(np.abs(r[f"{name}_dot"])) <= 1e-9, name
    assert np.max(np.abs(r["u_f_4"])) <= 1e-9  # gravity-compensated vertical force


def test_plant_drifts_under_disturbances(fmu_dir):
    r = simulate(fmu_dir / "QuadrotorPlant.fmu", start_values=DRIFT, stop_time=5.0,
                     output_interval=H)
    assert np.all(np.isfinite(r["z"]))
    # open loop, the Table 1 disturbances tip it over and it falls (measured: z = -58 m, theta = 3.6 rad)
    assert r["z"][-1] < -10.0
    assert np.max(np.abs(r["theta"])) > math.pi / 2


# ----------------------------------------------------------------------- controller

@pytest.fixture(scope="module")
def closed_loop_csv(fmu_dir, tmp_path_factory):
    path = tmp_path_factory.mktemp("controller_inputs") / "controller_inputs.csv"
    res = write_controller_inputs(path, fmu_dir=fmu_dir)
    return path, res


@pytest.fixture(scope="module")
def fmpy_run(fmu_dir, closed_loop_csv):
    path, _ = closed_loop_csv
    ctrl = fmu_dir / "EventTriggeredController.fmu"
    _, outs = controller_io(ctrl)
    # what `fmpy simulate ... --input-file` does: read_csv, then simulate_fmu(input=...)
    return simulate(ctrl, input=read_csv(str(path)), stop_time=1.0, output_interval=H,
                        output=outs)


def test_controller_from_input_file_follows_the_closed_loop(fmu_dir, closed_loop_csv, fmpy_run):
    _, res = closed_loop_csv
    r = fmpy_run
    assert len(r) == len(res) == 1001
    assert np.array_equal(r["time"], res["time"])  # same grid, so the file's samples are set exactly
    _, outs = controller_io(fmu_dir / "EventTriggeredController.fmu")
    # t = 0: read after initialization with the first input row, like the master
    for n in outs:
        assert r[n][0] == res[f"controller.{n}"][0], n  # exactly (examples/README.md)
    # the controller's own trajectory is the closed loop's: its state-only outputs agree at every
    # row (not bit for bit: the master evaluates at t_k-1 + h, fmpy's input change makes the
    # adapter evaluate at t_k; measured <= 2.3e-12)
    for n in STATE_ONLY:
        ref = res[f"controller.{n}"]
        assert np.max(np.abs(r[n] - ref) / np.maximum(1.0, np.abs(ref))) <= 1e-9, n
    assert np.max(np.abs(res["controller.Lambda_hat_4"] - res["controller.Lambda_hat_4"][0])) > 1e-6


def test_fmpy_samples_feedthrough_outputs_before_the_next_input(fmu_dir, closed_loop_csv, fmpy_run):
    """Pins fmpy's order: at row k+1 the held outputs come from the inputs of row k."""
    path, res = closed_loop_csv
    table = read_csv(str(path))
    ins, _ = controller_io(fmu_dir / "EventTriggeredController.fmu")
    replay = [None] * len(table)
    with FmuInstance(fmu_dir / "EventTriggeredController.fmu", instance_name="fmpy_order") as inst:
        inst.instantiate()
        inst.setup(0.0, 1.0)
        inst.enter_init()
        inst.set(ins, [float(table[n][0]) for n in ins])
        inst.exit_init()
        replay[0] = inst.get(HELD)
        for k in range(len(table) - 1):
            inst.set(ins, [float(table[n][k]) for n in ins])
            inst.do_step(k * H, H)
            replay[k + 1] = inst.get(HELD)  # read before the inputs of row k+1 are set
    replay = np.array(replay)
    for j, n in enumerate(HELD):
        assert np.max(np.abs(fmpy_run[n] - replay[:, j]) / np.maximum(1.0, np.abs(replay[:, j]))) <= 1e-9, n
    # ... and that is not the master's reading, where the same-time inputs are set first
    assert np.any(np.abs(fmpy_run["tau_phi"][1:] - res["controller.tau_phi"][1:]) > 1e-6)


def test_example_input_file(fmu_dir, closed_loop_csv):
    """examples/controller_inputs.csv: the controller's inputs on the 1 ms grid over 1 s, as the
    closed loop gives them today (a stale file once differed by 2.4e-4 in theta_dot)."""
    table = read_csv(str(EXAMPLE_CSV))
    fresh = read_csv(str(closed_loop_csv[0]))
    assert table.dtype.names == fresh.dtype.names
    for n in table.dtype.names:
        assert np.max(np.abs(table[n] - fresh[n])) <= 1e-9, f"{n}: regenerate {EXAMPLE_CSV} (examples/README.md)"
    ins, _ = controller_io(fmu_dir / "EventTriggeredController.fmu")
    assert list(table.dtype.names) == ["time"] + ins
    assert np.array_equal(table["time"], H * np.arange(1001))
    for name, start in zip(("phi", "theta", "psi", "z", "x", "y"), (0.0, 0.0, math.pi / 4, 1.0, 1.0, 0.0)):
        assert table[name][0] == start
    for k in (0, 500, 1000):  # the reference columns are the paper's trajectory
        ref, ref_dot = paper_reference(float(table["time"][k]))
        got = [table[n][k] for n in ("psi_d", "z_d", "x_d", "y_d")]
        got_dot = [table[n][k] for n in ("psi_d_dot", "z_d_dot", "x_d_dot", "y_d_dot")]
        assert got == pytest.approx(list(ref), abs=1e-12) and got_dot == pytest.approx(list(ref_dot), abs=1e-12)
    # the documented command runs on it and stays finite
    r = simulate(fmu_dir / "EventTriggeredController.fmu", input=table, stop_time=1.0,
                     output_interval=H, output=["tau_T", "Lambda_hat_4"])
    assert len(r) == 1001 and np.all(np.isfinite(r["tau_T"]))
