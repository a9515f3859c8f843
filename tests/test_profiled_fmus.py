"""The profiled FMUs (`quadfmu build --profile P`): QuadrotorPlant_P.fmu and
EventTriggeredController_P.fmu are the two FMUs with profile P's values as their start values
(plant_fmu/profiled.py, controller_fmu/profiled.py), for hosts that cannot load an .ssv.

Core tier first (the adapters' tables and the files they start from), then real FMUs through
fmpy (FMI 2.0 and 3.0)."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description

from controller_fmu import profiles
from controller_fmu import profiled as controller_profiled
from controller_fmu.adapter import EventTriggeredControllerAdapter
from orchestration.fmi.build import PROFILED, profiled_specs
from orchestration.fmi.master import Component, run
from orchestration.study import profiles as study_profiles
from orchestration.study.scenario import CONNECTIONS, LIMITS, STATES, reference_inputs
from plant_fmu import profiled as plant_profiled
from plant_fmu import scenarios, vehicles
from plant_fmu.adapter import QuadrotorPlantAdapter

STEP = controller_profiled.STEP


def test_every_rotor_profile_has_a_profiled_pair_at_its_step():
    assert set(controller_profiled.CLASSES) == set(plant_profiled.CLASSES) == set(PROFILED) \
        == set(study_profiles.PROFILES) - {"paper"}
    for name in PROFILED:
        p = study_profiles.profile(name)
        assert p.h == STEP  # the DefaultExperiment's step is the profile's
        assert plant_profiled.VEHICLE[name] == p.vehicle
        # what `quadfmu simulate --profile NAME` gives the plant at the profile's step
        assert plant_profiled.start_values(name) == study_profiles.plant_start_values(p, p.h)
        for cls, base, values in (
                (controller_profiled.CLASSES[name], EventTriggeredControllerAdapter, profiles.load(name)),
                (plant_profiled.CLASSES[name], QuadrotorPlantAdapter, plant_profiled.start_values(name))):
            starts = {v.name: v.start for v in cls.VARIABLES}
            assert all(starts[k] == v for k, v in values.items())
            # nothing but the start values of the profile's parameters differs from the plain table
            plain = {v.name: v for v in base.VARIABLES}
            changed = {v.name for v in cls.VARIABLES if v != plain[v.name]}
            assert changed <= set(values) and changed


def test_the_scenario_files_say_what_the_physical_scenario_computes():
    """plant_fmu/scenarios/<vehicle>.ssv, written by its make.py, against physical_faults."""
    assert scenarios.names() == vehicles.names()
    for vehicle in vehicles.names():
        assert scenarios.load(vehicle) == study_profiles.physical_faults(vehicle)
        assert set(scenarios.sources(vehicle)) == set(scenarios.load(vehicle))  # each value says where it is from


def test_a_profile_setting_what_the_fmu_lacks_is_refused(monkeypatch):
    monkeypatch.setattr(profiles, "load", lambda name: {"mu_9": 0.1})
    with pytest.raises(ValueError, match=r"controller profile 'flight' \(controller_fmu/profiles/flight\.ssv\) sets "
                                         r"mu_9, which the FMU does not have"):
        controller_profiled.profiled(EventTriggeredControllerAdapter, "flight", "F", __name__)
    monkeypatch.setattr(profiles, "load", lambda name: {"tau_T": 1.0})
    with pytest.raises(ValueError, match=r"sets tau_T, a output, not a parameter"):
        controller_profiled.profiled(EventTriggeredControllerAdapter, "flight", "F", __name__)


def test_unknown_profile_is_refused_naming_the_valid_ones():
    with pytest.raises(ValueError, match=r"profile = 'paper' is not one of flight, x500, x500_exact \(the paper "
                                         r"profile is QuadrotorPlant\.fmu and EventTriggeredController\.fmu themselves\)"):
        profiled_specs("paper")


# ------------------------------------------------------------------ real FMUs

@pytest.fixture(scope="module")
def profiled_dir(fmu_dir, tmp_path_factory):
    """The session's FMUs, their FMI 3.0 versions and the flight profile's pair in both versions,
    built by the command line."""
    import shutil

    from orchestration.cli import main
    folder = tmp_path_factory.mktemp("profiled")
    for path in fmu_dir.glob("*.fmu"):
        shutil.copy2(path, folder / path.name)
    assert main(["--fmu-dir", str(folder), "build", "--profile", "flight"]) == 0
    return folder


def _paths(folder, fmi: int) -> dict:
    """{component: (plain path, flight-profiled path)} of FMI version fmi."""
    from orchestration.fmi.build import CONTROLLER, PLANT, fmu_path
    from orchestration.fmi.build3 import fmu_path3
    path_of = fmu_path3 if fmi == 3 else fmu_path
    plant, controller = profiled_specs("flight")
    return {"plant": (path_of(PLANT, folder), path_of(plant, folder)),
            "controller": (path_of(CONTROLLER, folder), path_of(controller, folder))}


def _profile_values(component: str) -> dict:
    return profiles.load("flight") if component == "controller" else plant_profiled.start_values("flight")


@pytest.mark.fmu
@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("component", ["plant", "controller"])
def test_profiled_fmu_declares_the_profile_as_its_start_values(profiled_dir, fmi, component):
    plain_path, path = _paths(profiled_dir, fmi)[component]
    md = read_model_description(str(path), validate=True)
    assert md.fmiVersion.startswith(str(fmi))
    assert md.coSimulation.modelIdentifier == {"plant": "QuadrotorPlant_flight",
                                               "controller": "EventTriggeredController_flight"}[component]
    assert float(md.defaultExperiment.stepSize) == STEP
    starts = {v.name: v.start for v in md.modelVariables}
    for name, value in _profile_values(component).items():
        text = starts[name]
        if isinstance(value, bool):
            assert text == ("true" if value else "false"), name
        elif isinstance(value, (int, float)):
            assert float(text) == value, name
        else:
            assert text == value, name
    plain = {v.name: v.start for v in read_model_description(str(plain_path)).modelVariables}
    assert starts.keys() == plain.keys()


@pytest.mark.fmu
@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("component, name", [("plant", "f_max"), ("controller", "mu_4")])
def test_profiled_fmu_reads_the_profile_after_instantiate_and_after_reset(profiled_dir, fmi, component, name):
    """Its instance starts at the profile's values, a set value overrides one, and a reset
    brings the profile back (pythonfmu builds a new slave object)."""
    from orchestration.fmi.fmuinstance3 import open_instance
    want = _profile_values(component)[name]
    with open_instance(_paths(profiled_dir, fmi)[component][1], "profiled") as c:
        c.instantiate()
        assert c.get([name]) == [want]
        c.set([name], [0.5 * want])
        assert c.get([name]) == [0.5 * want]
        c.reset()
        assert c.get([name]) == [want]


@pytest.mark.fmu
@pytest.mark.parametrize("fmi", [2, 3])
def test_profiled_pair_with_nothing_set_flies_as_the_plain_pair_with_the_profile(profiled_dir, fmi):
    """The flight scenario for 2 s: the profiled pair with no parameter set gives the plain pair's
    run with `--profile flight`'s start values, bit for bit (the same FMU code and the same
    doubles: any start value off by one bit would show); so does each profiled FMU next to the
    other's plain one."""
    paths = _paths(profiled_dir, fmi)
    sc = study_profiles.scenario("flight", t_stop=2.0)

    def fly(plant: int, controller: int, plant_values=None, controller_values=None):
        """plant, controller: 0 the plain FMU, 1 the profiled one."""
        res = run([Component("controller", str(paths["controller"][controller]), controller_values or {}),
                   Component("plant", str(paths["plant"][plant]), plant_values or {})],
                  CONNECTIONS, t_stop=sc.t_stop, h=sc.h, external=reference_inputs, limits=LIMITS,
                  record=[f"plant.{s}" for s in STATES] + [f"controller.n_tx_{i}" for i in range(1, 7)])
        return np.array([res[n].astype(float) for n in res.dtype.names]).T

    plain = fly(0, 0, sc.plant_parameters(), sc.controller)
    assert np.array_equal(plain, fly(1, 1))
    assert np.array_equal(plain, fly(1, 0, controller_values=sc.controller))
    assert np.array_equal(plain, fly(0, 1, plant_values=sc.plant_parameters()))
    # and it is not the plain FMUs' own defaults (the paper's) that were compared
    assert not np.array_equal(plain, fly(0, 1, plant_values={"form": "channel"}))


@pytest.mark.fmu
def test_profiled_model_exchange_plant_is_the_plain_one_with_the_profile_set(profiled_dir):
    """QuadrotorPlantME_flight_fmi3.fmu: the Model Exchange plant with the flight profile's
    vehicle and scenario as its start values (n_sub, a co-simulation setting, left alone) and the
    profile's 5 ms in its DefaultExperiment. Under CVode in closed loop with the flight-profiled
    controller for 1 s, with nothing set, it gives the plain Model Exchange plant's run with those
    values set, bit for bit, and not the plain plant's own defaults."""
    from orchestration.fmi.build3 import PLANT_ME3, fmu_path3, profiled_me_spec
    from tests.test_fmi3 import _MEPlant, gauss_seidel
    spec = profiled_me_spec("flight")
    path, plain_path = fmu_path3(spec, profiled_dir), fmu_path3(PLANT_ME3, profiled_dir)
    md = read_model_description(str(path), validate=True)
    assert md.modelExchange.modelIdentifier == "QuadrotorPlantME_flight" and md.coSimulation is None
    assert float(md.defaultExperiment.stepSize) == STEP
    values = plant_profiled.start_values("flight")
    del values["n_sub"]
    starts = {v.name: v.start for v in md.modelVariables}
    assert starts["n_sub"] == "1"
    assert all((starts[k] == v) if isinstance(v, str) else float(starts[k]) == v for k, v in values.items())
    controller = _paths(profiled_dir, 3)["controller"][1]

    def fly(plant_path, parameters):
        return gauss_seidel(None, controller, 3, t_stop=1.0, h=STEP, plant=_MEPlant(plant_path, parameters, 1e-8))

    profiled = fly(path, {})
    assert np.array_equal(profiled, fly(plain_path, values))
    assert not np.array_equal(profiled, fly(plain_path, {"actuation": "rotors"}))
