"""The profiled controller FMUs (controller_fmu/profiled.py, `quadfmu build --profile P`):
EventTriggeredController_P.fmu is the controller FMU with profile P's values as its start
values, for hosts that cannot load an .ssv.

Core tier first (the adapter's table), then real FMUs through fmpy."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description

from controller_fmu import profiles
from controller_fmu.adapter import EventTriggeredControllerAdapter
from controller_fmu.profiled import CLASSES, STEP, with_profile
from orchestration.fmi.build import PROFILED, profiled_spec
from orchestration.fmi.master import Component, run
from orchestration.study import profiles as study_profiles
from orchestration.study.scenario import CONNECTIONS, LIMITS, STATES, reference_inputs


def test_every_shipped_rotor_profile_has_a_profiled_controller_at_its_step():
    assert set(CLASSES) == set(PROFILED) == set(study_profiles.PROFILES) - {"paper"}
    for name in PROFILED:
        assert study_profiles.profile(name).h == STEP  # the DefaultExperiment's step is the profile's
        starts = {v.name: v.start for v in CLASSES[name].VARIABLES}
        assert all(starts[k] == v for k, v in profiles.load(name).items())
        # nothing but the start values of the profile's parameters differs from the plain table
        plain = {v.name: v for v in EventTriggeredControllerAdapter.VARIABLES}
        changed = {v.name for v in CLASSES[name].VARIABLES if v != plain[v.name]}
        assert changed <= set(profiles.load(name)) and changed


def test_a_profile_setting_what_the_fmu_lacks_is_refused(monkeypatch):
    monkeypatch.setattr(profiles, "load", lambda name: {"mu_9": 0.1})
    with pytest.raises(ValueError, match=r"controller profile 'flight' sets mu_9, which the FMU does not have"):
        with_profile(EventTriggeredControllerAdapter.VARIABLES, "flight")
    monkeypatch.setattr(profiles, "load", lambda name: {"tau_T": 1.0})
    with pytest.raises(ValueError, match=r"sets tau_T, a output, not a parameter"):
        with_profile(EventTriggeredControllerAdapter.VARIABLES, "flight")


def test_unknown_profile_is_refused_naming_the_valid_ones():
    with pytest.raises(ValueError, match=r"profile = 'paper' is not one of flight, x500, x500_exact \(the paper "
                                         r"profile is EventTriggeredController\.fmu itself\)"):
        profiled_spec("paper")


# ------------------------------------------------------------------ real FMUs

@pytest.fixture(scope="module")
def profiled_dir(fmu_dir, tmp_path_factory):
    """The session's FMUs, their FMI 3.0 versions and EventTriggeredController_flight(_fmi3).fmu,
    built by the command line."""
    import shutil

    from orchestration.cli import main
    folder = tmp_path_factory.mktemp("profiled")
    for path in fmu_dir.glob("*.fmu"):
        shutil.copy2(path, folder / path.name)
    assert main(["--fmu-dir", str(folder), "build", "--profile", "flight"]) == 0
    return folder


def _paths(folder, fmi: int):
    """(plant, plain controller, flight-profiled controller) of FMI version fmi."""
    from orchestration.fmi.build3 import pair_paths
    pair = pair_paths(folder, fmi, build_missing=False)
    return pair["plant"], pair["controller"], folder / f"EventTriggeredController_flight{'_fmi3' if fmi == 3 else ''}.fmu"


@pytest.mark.fmu
@pytest.mark.parametrize("fmi", [2, 3])
def test_profiled_fmu_declares_the_profile_as_its_start_values(profiled_dir, fmi):
    _, plain_path, path = _paths(profiled_dir, fmi)
    md = read_model_description(str(path), validate=True)
    assert md.fmiVersion.startswith(str(fmi))
    assert md.coSimulation.modelIdentifier == "EventTriggeredController_flight"
    assert float(md.defaultExperiment.stepSize) == STEP
    starts = {v.name: v.start for v in md.modelVariables}
    for name, value in profiles.load("flight").items():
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
def test_profiled_fmu_reads_the_profile_after_instantiate_and_after_reset(profiled_dir, fmi):
    """Its instance starts at the profile's values, a set value overrides one, and a reset
    brings the profile back (pythonfmu builds a new slave object)."""
    from orchestration.fmi.fmuinstance3 import open_instance
    with open_instance(_paths(profiled_dir, fmi)[2], "profiled") as c:
        c.instantiate()
        assert c.get(["mu_4", "p1_1", "dob_wn_4"]) == pytest.approx(
            [profiles.load("flight")[k] for k in ("mu_4", "p1_1", "dob_wn_4")], rel=0, abs=0)
        c.set(["mu_4"], [0.3])
        assert c.get(["mu_4"]) == [0.3]
        c.reset()
        assert c.get(["mu_4"]) == [profiles.load("flight")["mu_4"]]


@pytest.mark.fmu
@pytest.mark.parametrize("fmi", [2, 3])
def test_profiled_fmu_with_nothing_set_flies_as_the_plain_fmu_with_the_ssv(profiled_dir, fmi):
    """The flight scenario for 2 s: the profiled controller with no controller parameter set
    gives the plain controller's run with flight.ssv set, bit for bit (the same FMU code and the
    same doubles: any start value off by one bit would show)."""
    plant_path, plain_path, profiled_path = _paths(profiled_dir, fmi)
    sc = study_profiles.scenario("flight", t_stop=2.0)
    plant = Component("plant", str(plant_path), sc.plant_parameters())

    def fly(controller: Component):
        res = run([controller, plant], CONNECTIONS, t_stop=sc.t_stop, h=sc.h, external=reference_inputs,
                  limits=LIMITS, record=[f"plant.{s}" for s in STATES] + [f"controller.n_tx_{i}" for i in range(1, 7)])
        return np.array([res[n].astype(float) for n in res.dtype.names]).T

    plain = fly(Component("controller", str(plain_path), sc.controller))
    profiled = fly(Component("controller", str(profiled_path), {}))
    assert plain.shape == profiled.shape and np.array_equal(plain, profiled)
    # and it is not the plain FMU's own defaults (the paper's gains) that were compared
    paper = fly(Component("controller", str(plain_path), {}))
    assert not np.array_equal(plain, paper)
