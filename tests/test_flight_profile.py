"""The controller profiles (controller_fmu/profiles/) and the foreign-plant test of issue 8: the
controller FMU, through fmpy, with flight.ssv, flies a plant written independently of plant_fmu/
(tests/foreign_plant.py: the rigid body of eq. (1) with paper_x's rotors, faults and
disturbances, docs/FLIGHT.md)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

from controller_fmu import profiles
from controller_fmu.adapter import EventTriggeredControllerAdapter, PARAMETER_DOCS
from controller_fmu.parameters import ControllerParameters
from fmu_common import ssv
from fmu_common.tables import parameter_vars, replace_flat
from orchestration.fmi.build import CONTROLLER, fmu_path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import foreign_plant as fp  # noqa: E402

PARAMETERS = {v.name: v for v in EventTriggeredControllerAdapter.VARIABLES if v.causality == "parameter"}


def test_profile_names_and_unknown_name():
    assert profiles.names() == ("flight", "paper", "x500", "x500_exact")
    with pytest.raises(ValueError, match=r"'fast' is not one of flight, paper, x500, x500_exact"):
        profiles.load("fast")


@pytest.mark.parametrize("name", ["paper", "flight", "x500", "x500_exact"])
def test_every_profile_value_is_a_controller_parameter(name):
    """Every name in the .ssv is a parameter of the controller FMU, of its type; each has a source."""
    values = profiles.load(name)
    srcs = ssv.sources(profiles.path(name))
    assert values
    for k, v in values.items():
        assert k in PARAMETERS, k
        want = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[PARAMETERS[k].type]
        assert type(v) is want, k
        assert srcs.get(k), k
    replace_flat(ControllerParameters(), values)  # validates


def test_paper_profile_is_the_defaults():
    """paper.ssv holds every controller parameter at its default (the modelDescription's start)."""
    want = {v.name: v.start for v in parameter_vars(ControllerParameters(), PARAMETER_DOCS)}
    assert profiles.load("paper") == want


def test_flight_profile_differs_from_paper_only_where_it_says():
    flight = profiles.load("flight")
    paper = profiles.load("paper")
    assert set(flight) <= set(paper)
    for k in ("beta_form", "f_max", "aw_gain", "wn_d", "t_ramp", "Gamma_max"):
        assert flight[k] != paper[k], k


# ----------------------------------------------------------------------------- foreign plant
@pytest.fixture(scope="module")
def controller_fmu(fmu_dir):
    return str(fmu_path(CONTROLLER, fmu_dir))


@pytest.mark.fmu
def test_fmu_and_core_fly_the_foreign_plant_alike(controller_fmu):
    """The FMU path (fmpy, FMU2Slave) and the in-process core give the same closed loop over the
    first 3 s (same transmissions; the chaotic loop is short enough here to stay together)."""
    start = profiles.load("flight")
    m_fmu = fp.fly_fmu(controller_fmu, start, h=0.005, t_end=3.0)
    m_core = fp.fly_core(replace_flat(ControllerParameters(), start), h=0.005, t_end=3.0)
    assert m_fmu.diverged_at is None and m_core.diverged_at is None
    assert m_fmu.transmissions == m_core.transmissions


@pytest.fixture(scope="module", params=[0.005, 0.01], ids=["5ms", "10ms"])
def flight_run(controller_fmu, request):
    """20 s at h = 5 ms (the paper's step) and 10 ms, event-triggered, the Sect. 5 scenario on
    paper_x (errors over [12, 20] s, saturation over [2, 20] s, as issue 8 states the targets;
    about 3 s each)."""
    return fp.fly_fmu(controller_fmu, profiles.load("flight"), h=request.param, t_end=20.0)


@pytest.mark.fmu
def test_flight_profile_flies_the_foreign_plant(flight_run):
    """Requirement (issue 8, docs/FLIGHT.md): no divergence, and after 12 s
    |roll/pitch - reference| < 0.05 rad and |yaw error| < 0.05 rad."""
    m = flight_run
    assert m.diverged_at is None, m.summary()
    assert all(m.err_after_12[c] < 0.05 for c in ("phi", "theta", "psi")), m.summary()
    assert all(n <= limit for n, limit in zip(m.transmissions, fp.TABLE2)), m.summary()


@pytest.mark.fmu
def test_flight_profile_meets_position_and_saturation_targets(flight_run):
    """Requirement (issue 8): after 12 s |position error| < 0.05 m; the mixer saturated less than
    5 % of the samples after 2 s. Measured on this plant (whose own mixer counts a rotor command at
    0 or f_max as saturated; docs/FLIGHT.md): at 5 ms z 0.021, x 0.019, y 0.043 m, saturated
    1.6 %; at 10 ms 0.028, 0.030, 0.045 m, 1.6 % (5.3 % before mu_base = "feedback")."""
    m = flight_run
    assert all(m.err_after_12[c] < 0.05 for c in ("z", "x", "y")), m.summary()
    assert m.sat_fraction < 0.05, m.summary()


@pytest.mark.fmu
@pytest.mark.parametrize("name", ["x500", "x500_exact"])
def test_x500_profile_flies_the_foreign_x500(controller_fmu, name):
    """The x500 profiles on this plant with the PX4 x500's numbers (foreign_plant.X500), 20 s at
    5 ms, event-triggered: every issue 8 target of the nominal scenario holds (no divergence,
    errors after 12 s under 0.05, saturation under 5 % after 2 s, Table 2's counts). Measured:
    x500 roll 0.0058, pitch 0.0042, yaw 0.0105 rad; z 0.0040, x 0.0110, y 0.0298 m; x500_exact
    0.0040, 0.0033, 0.0091 rad; 0.0033, 0.0098, 0.0276 m; saturated 0.0 % with both."""
    m = fp.fly_fmu(controller_fmu, profiles.load(name), h=0.005, t_end=20.0, vehicle=fp.X500)
    assert all(m.meets().values()), m.summary()


@pytest.mark.fmu
def test_flight_profile_fmu_state_round_trip(controller_fmu):
    """fmi2GetFMUstate / fmi2SetFMUstate with the flight profile mid-way through the shaped start
    (its constants are part of the state): the replay after the restore gives the same commands."""
    with fp.controller(controller_fmu, profiles.load("flight")) as (fmu, vr):
        meas = [vr[n].valueReference for n in fp.CHANNELS + tuple(f"{c}_dot" for c in fp.CHANNELS)
                + ("psi_d", "z_d", "x_d", "y_d", "psi_d_dot", "z_d_dot", "x_d_dot", "y_d_dot")]
        outs = [vr[n].valueReference for n in ("tau_T", "tau_phi", "tau_theta", "tau_psi", "phi_d", "theta_d")]
        h = 0.005

        def run(k0, n):
            y = []
            for k in range(k0, k0 + n):
                t = k * h
                ref, ref_dot = fp.reference(t)
                eta = (0.01 * math.sin(t), -0.01, math.pi / 4 * (1 - t / 8), 1.0 + 0.1 * t, 1.0, 0.0)
                fmu.setReal(meas, list(eta) + [0.0] * 6 + list(ref) + list(ref_dot))
                y.append(fmu.getReal(outs))
                fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            return y

        run(0, 200)
        state = fmu.getFMUstate()
        first = run(200, 100)
        fmu.setFMUstate(state)
        again = run(200, 100)
        fmu.freeFMUstate(state)
        assert first == again
