"""The closed loop of the paper's scenario with the two cores stepped directly in-process.

The same sequencing as the Gauss-Seidel master (controller output at t_k from the state at t_k,
plant over [t_k, t_k + h]) without any FMI layer: the reference for the benchmark and for the
tests that check the FMUs add nothing to the numbers. Each core gets its inputs as its adapter
hands them over: tuples of Python floats (the values an FMU receives through fmi2SetReal).
The controller gets the plant's measured state (Plant.measured: the state, plus the measurement
noise of plant_fmu/sensors.py when the plant's sd_eta / sd_eta_dot are set), as the FMUs are wired.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from controller_fmu.core import Controller
from controller_fmu.parameters import ControllerParameters
from controller_fmu.reference import paper_reference
from fmu_common.tables import replace_flat
from plant_fmu.dynamics import Plant
from plant_fmu.parameters import PlantParameters

from .scenario import Scenario


def run_inprocess(scenario: Scenario | None = None, on_sample: Callable | None = None) -> dict[str, np.ndarray]:
    """Returns arrays: time [s], eta (N+1, 6), v1 (N+1, 6), u_a (N+1, 6), n_tx (6,); error (N+1, 6),
    the true tracking error (v1 less the measurement noise of eta; v1 itself without noise) and
    saturated (N+1,), the plant's mixer_saturated. on_sample(t, controller, output), if given, is
    called at every sample before the controller commits it (for what the arrays do not hold)."""
    sc = scenario or Scenario()
    plant = Plant(replace_flat(PlantParameters(), sc.plant_parameters()))
    ctrl = Controller(replace_flat(ControllerParameters(), sc.controller))
    n = int(round(sc.t_stop / sc.h))
    h = sc.h
    eta = np.empty((n + 1, 6)); v1 = np.empty((n + 1, 6)); u_a = np.empty((n + 1, 6))
    error = np.empty((n + 1, 6)); saturated = np.empty(n + 1)
    for k in range(n + 1):
        t = k * h
        x = plant.x
        ref, ref_dot = paper_reference(t)
        y = plant.measure(x)
        out = ctrl.evaluate(t, tuple(y[:6]), tuple(y[6:]), ref, ref_dot)
        # as the FMUs are wired: the sent commands (tau_T, tau_phi, tau_theta, tau_psi), and u_a_4..6
        # for the channel plant form
        c, u = out.u_cmd.tolist(), out.u_a.tolist()
        if k == 0 and plant.rotors:  # as the plant FMU leaves initialization: the motors in steady
            plant.start_rotors(c[0], (c[1], c[2], c[3]))  # state for the first command
        if plant.rotors:  # the mixer flag of this command, as the plant FMU outputs it once the
            plant.update_outputs(t, c[0], (c[1], c[2], c[3]), (u[3], u[4], u[5]))  # command is set
        # true - eta_d: eta_d is what the controller made of its measurements
        error[k] = out.v1 if plant.sensor is None else out.v1 - plant.sensor.n[:6]
        eta[k] = x[:6]; v1[k] = out.v1; u_a[k] = out.u_a; saturated[k] = plant.mixer_saturated
        if on_sample is not None:
            on_sample(t, ctrl, out)
        if k == n:
            break
        ctrl.commit(out)
        ctrl.advance(t, h, out)
        plant.step(t, h, c[0], (c[1], c[2], c[3]), (u[3], u[4], u[5]))
    return {"time": h * np.arange(n + 1), "eta": eta, "v1": v1, "u_a": u_a, "n_tx": ctrl.transmissions.copy(),
            "error": error, "saturated": saturated}


def error_after(run: dict[str, np.ndarray], t_settle: float = 12.0) -> np.ndarray:
    """Largest |true tracking error| per channel over t >= t_settle [rad, m] of a run_inprocess
    result (issue 8's "after 12 s" targets)."""
    return np.abs(run["error"][run["time"] >= t_settle]).max(0)
