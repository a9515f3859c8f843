"""FMU tier of the plant's rotor-level actuation (issue 8): QuadrotorPlant.fmu built into a
temporary folder, run through fmpy and through the project's FmuInstance."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from fmu_common.tables import replace_flat
from orchestration.fmi.build import PLANT, fmu_path
from orchestration.fmi.fmuinstance import FmuError, FmuInstance
from plant_fmu import vehicles
from plant_fmu.dynamics import Plant
from plant_fmu.parameters import PlantParameters

pytestmark = pytest.mark.fmu
H = 1e-3
ROTOR_OUT = ["f_1", "f_2", "f_3", "f_4", "mixer_saturated"]
STATES = ["phi", "theta", "psi", "z", "x", "y", "phi_dot", "theta_dot", "psi_dot", "z_dot", "x_dot", "y_dot"]
# the physical vehicle with faults on two rotors; channel faults and disturbances off
PARAMS = {**vehicles.load("paper_x"), "d_scale": 0.0, **{f"rho_{i}": 1.0 for i in range(1, 7)},
          **{f"b_onset_{i}": 1e9 for i in range(1, 7)}, "t_stuck_2": 0.1, "rho_r_3": 0.7, "t_rho_r_3": 0.05}


def test_vehicle_names_are_fmu_parameters(fmu_dir):
    """Every name of every vehicle file is a parameter of the built modelDescription."""
    md = read_model_description(str(fmu_path(PLANT, fmu_dir)))
    params = {v.name for v in md.modelVariables if v.causality == "parameter"}
    for name in vehicles.names():
        assert set(vehicles.load(name)) <= params, name
    outs = {v.name: v for v in md.modelVariables if v.causality == "output"}
    assert all(outs[n].unit == ("1" if n == "mixer_saturated" else "N") for n in ROTOR_OUT)


def test_rotor_plant_through_fmpy_matches_the_core(fmu_dir):
    """fmpy.simulate_fmu, paper_x with a stuck rotor and a weak one, hover thrust and a roll
    command beyond the rotors (tau_phi = 20 N): the mixer is saturated at every step, every thrust
    is in [0, f_max], and states and rotor outputs are those of the core Plant to 1e-12."""
    inputs = {"tau_T": 19.6, "tau_phi": 20.0, "tau_theta": -1.0, "tau_psi": 0.05}
    res = simulate_fmu(str(fmu_path(PLANT, fmu_dir)), start_values={**PARAMS, **inputs}, stop_time=0.3,
                       step_size=H, output_interval=H, output=STATES + ROTOR_OUT, validate=True)
    assert len(res) == 301
    f = np.column_stack([res[n] for n in ROTOR_OUT[:4]])
    assert np.all(f >= 0.0) and np.all(f <= 8.55)
    assert np.all(res["mixer_saturated"] == 1.0)

    plant = Plant(replace_flat(PlantParameters(), PARAMS))
    torques = (inputs["tau_phi"], inputs["tau_theta"], inputs["tau_psi"])
    plant.start_rotors(inputs["tau_T"], torques)
    plant.update_outputs(0.0, inputs["tau_T"], torques)
    rows = [plant.x + plant.f + [plant.mixer_saturated]]
    for k in range(300):
        plant.step(k * H, H, inputs["tau_T"], torques)
        rows.append(plant.x + plant.f + [plant.mixer_saturated])
    want = np.array(rows)
    got = np.column_stack([res[n] for n in STATES + ROTOR_OUT])
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12), np.abs(got - want).max()
    assert want[-1, 0] > 0.1  # it rolled: the run is not trivial
    assert np.all(want[101:, 13] == want[100, 13])  # rotor 2 stuck from 0.1 s


def _drive(inst: FmuInstance, k0: int, n: int) -> list[bytes]:
    """n steps from t_k0 with varying commands; every output packed after each step."""
    names = ["tau_T", "tau_phi", "tau_theta", "tau_psi"]
    outs = STATES + ROTOR_OUT + [f"u_f_{i}" for i in range(1, 7)]
    rows = []
    for k in range(k0, k0 + n):
        t = k * H
        inst.set(names, [20.0 + 4 * math.sin(9 * t), 3 * math.sin(5 * t), 2 * math.cos(4 * t), 0.2 * math.sin(3 * t)])
        inst.do_step(t, H)
        rows.append(struct.pack(f"{len(outs)}d", *inst.get(outs)))
    return rows


def test_fmu_state_round_trips_the_motor_states(fmu_dir):
    """paper_x with motor lag: get/serialize the state after 150 steps; replaying from it, in the
    same instance and in a fresh one left at the defaults (actuation 'channel'), gives the same
    outputs bitwise."""
    path = fmu_path(PLANT, fmu_dir)
    a = FmuInstance(path, "rotors_a")
    fresh = FmuInstance(path, "rotors_fresh")
    try:
        a.instantiate()
        a.setup(0.0, 10.0)
        a.enter_init()
        a.set_parameters(PARAMS)
        a.exit_init()
        _drive(a, 0, 150)
        state = a.get_state()
        blob = a.serialize_state(state)
        first = _drive(a, 150, 100)
        assert len(set(first)) == len(first)  # the outputs move

        a.set_state(state)
        assert _drive(a, 150, 100) == first

        fresh.instantiate()
        fresh.setup(0.0, 10.0)
        fresh.enter_init()
        fresh.exit_init()
        fresh.set_state(fresh.deserialize_state(blob))
        assert fresh.get_value("actuation") == b"rotors"
        assert _drive(fresh, 150, 100) == first
    finally:
        a.close()
        fresh.close()


def _in_initialization(fmu_dir, name: str, params: dict) -> FmuInstance:
    """A plant instance in initialization mode with params set (closed again if that fails)."""
    inst = FmuInstance(fmu_path(PLANT, fmu_dir), name)
    try:
        inst.instantiate()
        inst.setup(0.0, 1.0)
        inst.enter_init()
        inst.set_parameters(params)
    except BaseException:
        inst.close()
        raise
    return inst


def test_motors_start_in_steady_state_for_the_command_of_the_first_step(fmu_dir):
    """The x500 (hover 20.23 N, not the tau_T start value 19.6 N), its command set only after
    fmi2ExitInitializationMode, as a Gauss-Seidel master does: the rotor outputs at t0 and the
    first steps are those of motors started for that command (the core Plant's start_rotors),
    so the vehicle holds its height; until this was fixed the motors started at 19.6 N and the
    x500 sank 2.8 um in the first 5 ms step (docs/FLIGHT.md)."""
    params = {**vehicles.load("x500"), "d_scale": 0.0, **{f"rho_{i}": 1.0 for i in range(1, 7)},
              **{f"b_onset_{i}": 1e9 for i in range(1, 7)}}
    core = Plant(replace_flat(PlantParameters(), params))
    hover = core.p.m * core.p.g
    inst = _in_initialization(fmu_dir, "rotors_first", params)
    try:
        inst.exit_init()
        inst.set(["tau_T"], [hover])
        np.testing.assert_allclose(inst.get(ROTOR_OUT[:4]), [hover / 4] * 4, rtol=1e-12)
        for k in range(20):
            inst.do_step(k * 0.005, 0.005)
        z, z_dot = inst.get(["z", "z_dot"])
    finally:
        inst.close()
    core.start_rotors(hover, (0.0, 0.0, 0.0))
    for k in range(20):
        core.step(k * 0.005, 0.005, hover, (0.0, 0.0, 0.0))
    assert (z, z_dot) == (core.x[3], core.x[9])
    assert abs(z - core.p.eta0[3]) < 1e-9 and abs(z_dot) < 1e-9


@pytest.mark.parametrize("params, match", [
    ({"actuation": "rotors", "form": "channel"}, r"form = 'channel' cannot be combined with actuation = 'rotors'"),
    ({"actuation": "rotors", "rho_r_2": 1.5}, r"plant parameter rho_r_2 = 1\.5 is outside the valid range \[0, 1\]"),
    ({"layout": "hexa"}, r"plant parameter layout = 'hexa' is outside the valid range \('x', 'plus'\)"),
])
def test_bad_rotor_parameters_refused_at_initialization(fmu_dir, params, match):
    """fmi2ExitInitializationMode refuses, naming the parameter, its value and the valid range."""
    inst = _in_initialization(fmu_dir, "rotors_bad", params)
    try:
        with pytest.raises(FmuError, match=match):
            inst.exit_init()
    finally:
        inst.close()
