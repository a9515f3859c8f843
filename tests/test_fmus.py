"""Integration tier: real FMUs built into a temporary folder and co-simulated through fmpy."""
from __future__ import annotations

import json

import numpy as np
import pytest
from fmpy import read_model_description

from orchestration.fmi.build import CONTROLLER, PLANT, fmu_path
from orchestration.cli import main
from orchestration.fmi.fmubuild import validate
from orchestration.fmi.fmuinstance import FmuError
from orchestration.study.inprocess import run_inprocess
from orchestration.fmi.master import SimulationError
from orchestration.study.results import channel_metrics, read_csv
from orchestration.study.scenario import STATES, Scenario, run_closed_loop

pytestmark = pytest.mark.fmu
NO_FAULTS = {**{f"rho_{i}": 1.0 for i in range(1, 7)}, **{f"b_amp_{i}": 0.0 for i in range(1, 7)}}


@pytest.mark.parametrize("spec", [PLANT, CONTROLLER], ids=lambda s: s.model_name)
def test_fmu_passes_fmpy_validation_with_units(fmu_dir, spec):
    path = fmu_path(spec, fmu_dir)
    assert validate(path) == []
    md = read_model_description(str(path))
    units = {u.name for u in md.unitDefinitions}
    assert {"N", "rad", "s"} <= units
    by_name = {v.name: v for v in md.modelVariables}
    probe = "tau_T"
    assert by_name[probe].unit == "N"
    assert float(md.defaultExperiment.stepSize) == pytest.approx(0.001)
    # README, "The FMUs' interfaces": every variable is described, every Real has a unit but the
    # deprecated torque_max, which bounds N and N m alike
    assert [v.name for v in md.modelVariables if not v.description] == []
    assert [v.name for v in md.modelVariables if v.type == "Real" and not v.unit] == (
        ["torque_max"] if spec is PLANT else [])


@pytest.fixture(scope="module")
def paper_run(fmu_dir):
    """The paper's Sect. 5 scenario (faults from 8 s and 10 s, disturbances on) through fmpy."""
    return run_closed_loop(Scenario(), fmu_dir=fmu_dir, build_missing=False)


def test_paper_scenario_tracks_despite_faults(paper_run):
    """Bounded 20 s run; position within 0.1 m and yaw within 0.05 rad over [12, 20) s."""
    res = paper_run[:-1]
    assert res["time"][-1] == pytest.approx(20.0 - 0.001)
    met = channel_metrics(res, t_settle=12.0)
    assert met["psi"]["max_abs_after"] < 0.05
    for ch in ("z", "x", "y"):
        assert met[ch]["max_abs_after"] < 0.1
    # event triggering transmits far less often than every step
    for ch in met:
        assert met[ch]["transmissions"] < 0.5 * len(res)


def test_fmus_reproduce_the_in_process_cores(paper_run):
    """The FMI layer adds nothing: same transmissions and tracking errors as the bare cores."""
    ref = run_inprocess(Scenario())
    n = len(ref["time"])
    for i in range(6):
        np.testing.assert_allclose(paper_run[f"controller.v1_{i + 1}"][:n], ref["v1"][:, i], rtol=0, atol=1e-9)
        assert int(paper_run[f"controller.event_{i + 1}"][:-1].sum()) == ref["n_tx"][i]


@pytest.mark.parametrize("profile, sd, sd_rate", [("flight", 3e-4, 1e-3), ("x500", 1e-3, 5e-3)])  # L2, L3
def test_measurement_noise_through_the_fmus(fmu_dir, profile, sd, sd_rate):
    """The plant FMU's measured outputs carry the noise (plant_fmu/sensors.py) and the master
    wires them to the controller: 2 s of a flight profile with white noise through fmpy give the
    in-process loop's v1 and transmissions, and the reported errors are the true ones (v1 less
    the noise: results.tracking_error, the in-process "error"). On the x500 (noise_k, L3 noise)
    the noise-aware trigger has lifted bands above s2 (output s2_eff) within the 2 s."""
    from dataclasses import replace

    from orchestration.study.profiles import scenario
    from orchestration.study.results import tracking_error
    from plant_fmu.sensors import noise_parameters

    sc = replace(scenario(profile, plant=noise_parameters(sd, sd, sd_rate, sd_rate, seed=4)), t_stop=2.0)
    res = run_closed_loop(sc, fmu_dir=fmu_dir, build_missing=False,
                          record=[f"controller.v1_{i}" for i in range(1, 7)] + [f"controller.event_{i}" for i in range(1, 7)]
                          + [f"controller.s2_eff_{i}" for i in range(1, 7)])
    ref = run_inprocess(sc)
    n = len(ref["time"])
    assert 0.8 * sd < np.std(res["plant.x_m"] - res["plant.x"]) < 1.2 * sd
    s2 = np.array([sc.controller[f"s2_{i}"] for i in range(1, 7)])
    lifted = np.array([res[f"controller.s2_eff_{i}"][-1] for i in range(1, 7)]) > s2
    assert lifted.any() == (profile == "x500"), lifted
    for i in range(6):
        np.testing.assert_allclose(res[f"controller.v1_{i + 1}"][:n], ref["v1"][:, i], rtol=0, atol=1e-9)
        np.testing.assert_allclose(tracking_error(res, i + 1)[:n], ref["error"][:, i], rtol=0, atol=1e-9)
        assert int(res[f"controller.event_{i + 1}"][:-1].sum()) == ref["n_tx"][i]
    assert np.abs(ref["error"] - ref["v1"]).max() > 1e-4  # the noise is there


def test_the_in_process_mixer_flag_is_the_plant_fmus(fmu_dir):
    """The in-process loop records, at each sample, the mixer flag of the command sent then, as the
    plant FMU outputs it: 2 s of the flight profile (the shaped start saturates 26 samples), both
    agree at every sample. It recorded the previous step's flag before (4 of the 26 moved)."""
    from orchestration.study.profiles import scenario

    sc = scenario("flight", t_stop=2.0, controller={"trigger": "time"})
    res = run_closed_loop(sc, fmu_dir=fmu_dir, build_missing=False, record=["plant.mixer_saturated"])
    ref = run_inprocess(sc)
    assert ref["saturated"].sum() > 10
    np.testing.assert_array_equal(res["plant.mixer_saturated"], ref["saturated"])


def test_fault_free_run_matches_nominal_plant(fmu_dir, paper_run):
    """Run past both bias onsets (8 s and 10 s), disturbances on: explicit rho = 1, b_amp = 0 on
    the faulty plant gives, bitwise, the run of a plant whose faults never start (t_rho and
    b_onset at 1e9 s), in every state and u_f; the paper's faults (paper_run) change it."""
    t_stop = 10.5
    nominal = {**{f"t_rho_{i}": 1e9 for i in range(1, 7)}, **{f"b_onset_{i}": 1e9 for i in range(1, 7)}}
    a = run_closed_loop(Scenario(t_stop=t_stop, plant=NO_FAULTS), fmu_dir=fmu_dir, build_missing=False)
    b = run_closed_loop(Scenario(t_stop=t_stop, plant=nominal), fmu_dir=fmu_dir, build_missing=False)
    assert a["time"][-1] == pytest.approx(t_stop)
    for s in [*STATES, *(f"u_f_{i}" for i in range(1, 7))]:
        np.testing.assert_array_equal(a[f"plant.{s}"], b[f"plant.{s}"], err_msg=s)
    for i in range(1, 7):
        assert not a[f"plant.b_{i}"].any() and not b[f"plant.b_{i}"].any()
    n = len(a)
    assert np.abs(paper_run["plant.z"][:n] - a["plant.z"]).max() > 1e-3


def test_every_output_is_recorded_by_default(paper_run, fmu_dir):
    """The master records every output of both FMUs when no record list is given (the
    benchmark's "all outputs" row): 41 of the plant (24, the rotor outputs f_1..f_4 and
    mixer_saturated, and the 12 measured states phi_m .. y_dot_m) and 59 of the controller (45,
    phi_d_raw, theta_d_raw, u_sat_1..6 of the flight profile and the noise-aware trigger's
    s2_eff_1..6), 100 in all."""
    outputs = {spec.model_name: [v.name for v in read_model_description(str(fmu_path(spec, fmu_dir))).modelVariables
                                 if v.causality == "output"] for spec in (PLANT, CONTROLLER)}
    assert {k: len(v) for k, v in outputs.items()} == {PLANT.model_name: 41, CONTROLLER.model_name: 59}
    names = [n for n in paper_run.dtype.names if n != "time"]
    assert sorted(names) == sorted([f"plant.{n}" for n in outputs[PLANT.model_name]]
                                   + [f"controller.{n}" for n in outputs[CONTROLLER.model_name]])
    assert len(names) == 100


@pytest.mark.parametrize("comp, name, value, pattern", [
    ("controller", "mu_1", 1.5, r"mu_1 = 1\.5 is outside the valid range \(0, 1\)"),
    ("controller", "s1_5", 1.0, r"s1_5 = 1\.0 is outside"),
    ("plant", "rho_4", 0.0, r"rho_4 = 0\.0 is outside the valid range \(0, 1\]"),
    ("plant", "m", -2.0, r"m = -2\.0 is outside the valid range \(0, inf\)"),
])
def test_bad_parameter_is_refused_with_its_name(fmu_dir, comp, name, value, pattern):
    sc = Scenario(t_stop=0.01, **{comp: {name: value}})
    with pytest.raises(FmuError, match=pattern) as info:
        run_closed_loop(sc, fmu_dir=fmu_dir, build_missing=False)
    assert "fmi2ExitInitializationMode" in str(info.value)
    assert comp in str(info.value)


def test_divergence_stops_with_channel_time_and_partial_result(fmu_dir):
    """The paper's 5 ms step diverges; the master names the channel and time and keeps the rows."""
    with pytest.raises(SimulationError) as info:
        run_closed_loop(Scenario(h=0.005), fmu_dir=fmu_dir, build_missing=False)
    e = info.value
    assert e.channel.startswith("plant.")
    assert f"t = {e.time:.6g} s" in str(e)
    assert 0 < e.time < 1.0
    assert len(e.result) == int(round(e.time / 0.005)) + 1
    assert np.isfinite(e.result["plant.z"]).all()


def test_cli_simulate_writes_consistent_outputs(fmu_dir, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["--fmu-dir", str(fmu_dir), "simulate", "--stop-time", "3", "-o", str(out), "--quiet"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "paper Table 2, event-trig." in printed
    summary = json.loads((out / "summary.json").read_text())
    for mode, csv in (("event", "result.csv"), ("time", "result_time_triggered.csv")):
        res = read_csv(out / csv)[:-1]
        for i, ch in enumerate(("phi", "theta", "psi", "z", "x", "y"), start=1):
            assert summary[mode]["channels"][ch]["transmissions"] == int(res[f"controller.event_{i}"].sum())
    assert summary["time"]["channels"]["z"]["transmissions"] == 3000
    for png in ("tracking", "errors", "controls", "transmissions", "adaptive"):
        assert (out / f"{png}.png").stat().st_size > 10_000


def test_cli_reports_bad_override_and_divergence(fmu_dir, tmp_path, capsys):
    assert main(["--fmu-dir", str(fmu_dir), "simulate", "--stop-time", "0.1", "-o", str(tmp_path),
                 "--set", "controller.mu_1=2", "--quiet"]) == 2
    assert "mu_1 = 2" in capsys.readouterr().err
    assert main(["--fmu-dir", str(fmu_dir), "simulate", "--profile", "paper", "--step", "0.005",
                 "--trigger", "event", "-o", str(tmp_path), "--quiet", "--no-plots"]) == 1
    err = capsys.readouterr().err
    assert "stopped at t =" in err and (tmp_path / "result_partial.csv").exists()
