"""The profiles of orchestration/study/profiles.py: what `--profile paper|flight` runs.

Core tier (no FMU) except the last test, which runs `quadfmu simulate` with both profiles."""
from __future__ import annotations

import json
import math

import pytest

from controller_fmu import profiles as controller_profiles
from orchestration.campaign.spec import SpecError, parse_spec
from orchestration.study import profiles as P
from orchestration.study.scenario import STEP, Scenario
from plant_fmu import vehicles
from plant_fmu.parameters import PlantParameters


def test_paper_profile_is_the_reproduction_as_it_was():
    sc = P.scenario("paper")
    assert sc == Scenario(profile="paper")  # no start value moves: the golden and spread numbers hold
    assert sc.h == STEP and sc.plant == {} and sc.controller == {}


@pytest.mark.parametrize("h, n_sub", [(0.001, 1), (0.005, 5), (0.01, 10), (0.0025, 3)])
def test_flight_profile_is_the_vehicle_the_faults_and_the_flight_ssv(h, n_sub):
    sc = P.scenario("flight", h=h)
    assert sc.profile == "flight" and sc.h == h
    for name, value in vehicles.load("paper_x").items():
        assert sc.plant[name] == value
    assert sc.plant["actuation"] == "rotors" and sc.plant["form"] == "rigid_body"
    assert sc.plant["n_sub"] == n_sub  # the plant integrates at 1 ms or finer
    assert sc.controller == controller_profiles.load("flight")
    assert P.scenario("flight").h == 0.005  # the paper's step is the flight default
    # the start values make a valid plant (the FMU runs the same check at initialization)
    PlantParameters(**_dataclass_kwargs(sc.plant))


def test_overrides_win_over_the_profile():
    sc = P.scenario("flight", plant={"rho_r_1": 0.5}, controller={"mu_1": 0.2})
    assert sc.plant["rho_r_1"] == 0.5 and sc.controller["mu_1"] == 0.2
    assert sc.plant["rho_r_2"] == P.ROTOR_EFFECTIVENESS


def test_unknown_profile_is_refused_naming_the_valid_ones():
    with pytest.raises(ValueError, match=r"profile = 'fly' is not one of paper, flight"):
        P.scenario("fly")


def test_physical_scenario_magnitudes_follow_from_the_vehicle():
    """The authority table, recomputed from paper_x.ssv and the rotor effectiveness; then the
    bias is 20 % and the disturbance 10 % of it (docs/FLIGHT.md, "The physical scenario")."""
    v = vehicles.load("paper_x")
    m, g, a, f_max, k_m = v["m"], v["g"], v["a"], v["f_max"], v["k_m"]
    headroom = P.ROTOR_EFFECTIVENESS * f_max - m * g / 4  # N per rotor, up, at hover
    arm = a / math.sqrt(2)  # X layout
    roll = 4 * headroom * arm / a  # tau_phi units: the moment is a * tau_phi
    expected = (roll, roll, 4 * headroom * k_m, 4 * headroom, m * g * math.tan(math.radians(30)),
                m * g * math.tan(math.radians(30)))
    for got, want in zip(P.AUTHORITY, expected):
        assert got == pytest.approx(want, rel=2e-3)
    faults = P.physical_faults()
    g_i = PlantParameters(m=m, Ix=v["Ix"], Iy=v["Iy"], Iz=v["Iz"], a=a).g_i
    for i in range(6):
        assert faults[f"rho_{i + 1}"] == 1.0
        assert faults[f"b_amp_{i + 1}"] == pytest.approx(0.2 * expected[i], rel=2e-3)
        assert faults[f"d_amp_{i + 1}"] == pytest.approx(0.1 * expected[i] * g_i[i], rel=2e-3)
    assert [faults[f"rho_r_{k}"] for k in range(1, 5)] == [0.8] * 4


def test_campaign_profile_key():
    text = """
[campaign]
name = "x"
profile = "{profile}"
t_stop = 1.0
h = 0.005
[[vary]]
name = "rho"
targets = ["plant.rho_r_1"]
values = [1.0, 0.5]
"""
    spec = parse_spec(text.format(profile="flight"))
    assert spec.profile == "flight" and spec.settings()["profile"] == "flight"
    case = spec.cases()[1]
    assert case.plant["rho_r_1"] == 0.5 and case.plant["actuation"] == "rotors"
    assert case.controller == controller_profiles.load("flight")
    x500 = parse_spec(text.format(profile="x500")).cases()[1]
    assert x500.plant["Iz"] == vehicles.load("x500")["Iz"] and x500.plant["rho_r_1"] == 0.5
    assert x500.plant["b_amp_3"] == P.physical_faults("x500")["b_amp_3"]
    assert x500.controller == controller_profiles.load("x500")
    with pytest.raises(SpecError, match=r"profile = 'bogus' is not one of \('paper', 'flight', 'x500', 'x500_exact'\)"):
        parse_spec(text.format(profile="bogus"))


def _dataclass_kwargs(start_values: dict) -> dict:
    """FMU start values (flat names such as rho_r_1) as PlantParameters keyword arguments."""
    base = PlantParameters()
    out: dict = {}
    for name, value in start_values.items():
        if hasattr(base, name):
            out[name] = value
            continue
        field, _, idx = name.rpartition("_")
        vec = list(out.get(field, getattr(base, field)))
        vec[int(idx) - 1] = value
        out[field] = tuple(vec)
    return out


@pytest.mark.fmu
def test_simulate_runs_both_profiles_side_by_side(fmu_dir, tmp_path, capsys):
    from orchestration.cli import main

    out = tmp_path / "out"
    assert main(["--fmu-dir", str(fmu_dir), "simulate", "--stop-time", "0.5", "--no-plots", "-o", str(out),
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert printed.index("the paper's profile on the paper's plant") < printed.index("the flight profile on the physical vehicle")
    paper = json.loads((out / "summary.json").read_text())
    flight = json.loads((out / "flight" / "summary.json").read_text())
    assert paper["scenario"]["profile"] == "paper" and paper["scenario"]["h"] == 0.001
    assert flight["scenario"]["profile"] == "flight" and flight["scenario"]["h"] == 0.005
    assert flight["scenario"]["plant"]["actuation"] == "rotors"
    assert flight["time"]["channels"]["z"]["transmissions"] == 100  # 0.5 s at 5 ms
    assert paper["time"]["channels"]["z"]["transmissions"] == 500
    for folder in (out, out / "flight"):
        assert sorted(p.name for p in folder.glob("*.csv")) == ["result.csv", "result_time_triggered.csv"]


@pytest.mark.fmu
@pytest.mark.parametrize("profile", ["flight", "x500"])
def test_export_ssp_embeds_the_flight_profile(fmu_dir, tmp_path, capsys, profile):
    """`export-ssp --profile flight|x500`: the archive's parameter sets are the profile's start
    values (the vehicle's mass and rotor limit, the controller's), and libcosim runs the rotor
    plant from them."""
    import zipfile
    import xml.etree.ElementTree as ET

    from orchestration.cli import main
    from orchestration.interop.ssp import NS, run_libcosim_ssp

    path = tmp_path / f"{profile}.ssp"
    assert main(["--fmu-dir", str(fmu_dir), "export-ssp", "--profile", profile, "-o", str(path)]) == 0
    root = ET.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
    values = {}
    for comp in root.iter(f"{{{NS['ssd']}}}Component"):
        for p in comp.iter(f"{{{NS['ssv']}}}Parameter"):
            values[comp.get("name"), p.get("name")] = next(iter(p)).get("value")
    vehicle = vehicles.load("paper_x" if profile == "flight" else "x500")
    assert values["plant", "actuation"] == "rotors" and values["plant", "rho_r_1"] == "0.8"
    assert float(values["plant", "m"]) == vehicle["m"] and float(values["plant", "f_max"]) == vehicle["f_max"]
    start = controller_profiles.load(profile)
    assert float(values["controller", "f_max"]) == start["f_max"] and values["controller", "beta_form"] == "linear"
    assert values["controller", "mu_base"] == "feedback" and float(values["controller", "s2_1"]) == start["s2_1"]
    algo = root.find(".//{http://opensimulationplatform.com/SSP/OSPAnnotations}FixedStepAlgorithm")
    assert float(algo.get("baseStepSize")) == 0.005
    res = run_libcosim_ssp(path, t_stop=0.05, h=0.005)
    assert len(res) >= 10 and abs(float(res["plant.z"][-1]) - 1.0) < 0.05


@pytest.mark.fmu
def test_only_the_rotor_plant_reports_mixer_saturation(fmu_dir, tmp_path, capsys):
    from orchestration.cli import main

    out = tmp_path / "out"
    assert main(["--fmu-dir", str(fmu_dir), "simulate", "--stop-time", "3", "--trigger", "time", "--no-plots",
                 "-o", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    paper_table, flight_table = printed.split("the flight profile on the physical vehicle")
    assert "mixer saturated" not in paper_table and "mixer saturated after 2 s: time-triggered" in flight_table
    assert json.loads((out / "summary.json").read_text())["time"]["mixer_saturated_after_2s"] is None
    flight = json.loads((out / "flight" / "summary.json").read_text())["time"]["mixer_saturated_after_2s"]
    assert 0.0 <= flight <= 1.0


# --- the x500 profile (issue 8, item 2: a further profile per vehicle where the gains must differ) ---

def test_authority_derivation_reproduces_paper_x_constants():
    """AUTHORITY stays the constant the evidence was made with; the general derivation gives it."""
    for got, want in zip(P.authority(vehicles.load("paper_x")), P.AUTHORITY):
        assert got == pytest.approx(want, rel=2e-3)


def test_x500_scenario_magnitudes_recomputed_from_the_pdf_numbers():
    """The x500's physical scenario, recomputed from PX4's numbers (not from x500.ssv): 2.064 kg,
    rotors at (+-0.174, +-0.174) m, 8.54858e-06 x 1000^2 N per rotor, k_m 0.016 m, rotors at 0.8."""
    m = 2.0 + 4 * 0.016076923076923075
    f = 0.8 * 8.54858e-06 * 1000.0 ** 2
    up = f - m * 9.8 / 4  # N per rotor above hover
    roll_moment = 4 * up * 0.174  # N m: two rotors up, two down, each at 0.174 m from the roll axis
    a = math.hypot(0.174, 0.174)
    want = (roll_moment / a, roll_moment / a, 4 * up * 0.016, 4 * up, m * 9.8 / math.sqrt(3), m * 9.8 / math.sqrt(3))
    got = P.authority(vehicles.load("x500"))
    for g_, w in zip(got, want):
        assert g_ == pytest.approx(w, rel=1e-9)
    v = vehicles.load("x500")
    accel = (roll_moment / v["Ix"], roll_moment / v["Iy"], 4 * up * 0.016 / v["Iz"], 4 * up / m, 9.8 / math.sqrt(3),
             9.8 / math.sqrt(3))
    assert 50 < accel[0] < 54 and 2.4 < accel[2] < 2.8  # rad/s^2, the numbers the design log starts from
    faults = P.physical_faults("x500")
    for i in range(6):
        assert faults[f"b_amp_{i + 1}"] == pytest.approx(0.2 * want[i], abs=1e-5)
        assert faults[f"d_amp_{i + 1}"] == pytest.approx(0.1 * accel[i], abs=1e-5)
        assert faults[f"rho_{i + 1}"] == 1.0
    assert faults != P.physical_faults("paper_x")


def test_derivation_refuses_a_vehicle_that_cannot_hover():
    v = {**vehicles.load("x500"), "f_max": 5.0}
    with pytest.raises(ValueError, match=r"f_max = 5.0 N.*must exceed 6.32"):
        P.authority(v)
    with pytest.raises(ValueError, match=r"layout = 'y' is not one of x, plus"):
        P.authority({**vehicles.load("x500"), "layout": "y"})


def test_x500_profile_loads_with_the_vehicles_model_values():
    ctrl = controller_profiles.load("x500")
    v = vehicles.load("x500")
    for k in ("m", "Ix", "Iy", "Iz", "a", "f_max", "k_m"):
        assert ctrl[k] == v[k], k
    assert ctrl["rotor_layout"] == v["layout"]
    srcs = controller_profiles.sources("x500")
    assert set(srcs) == set(ctrl) and all(srcs.values())
    flight = controller_profiles.load("flight")
    assert set(flight) <= set(ctrl)  # every flight mechanism is on, with the x500's values where they differ
    assert ctrl["k1_1"] < flight["k1_1"] / 100 and ctrl["dob_wn_1"] == flight["dob_wn_1"]


def test_x500_profile_scenario():
    sc = P.scenario("x500")
    assert sc.profile == "x500" and sc.h == 0.005
    assert {k: sc.plant[k] for k in vehicles.load("x500")} == vehicles.load("x500")
    assert all(sc.plant[k] == v for k, v in P.physical_faults("x500").items())
    assert sc.controller == controller_profiles.load("x500")


@pytest.mark.fmu
def test_x500_flies_through_the_fmus(fmu_dir):
    """7 s at 5 ms, event-triggered, the x500 profile on the x500 with its physical scenario:
    no divergence, errors against the (shaped) references under 0.05 rad and m, tilt under
    tilt_max, mixer saturated under 5 % after 2 s. With flight.ssv's gains (designed for paper_x's
    23 times larger inertias; DESIGN_x500.md #1) the run is lost (yaw, at 7.3 s since mu_base)."""
    import numpy as np
    from orchestration.fmi.master import SimulationError
    from orchestration.study.scenario import run_closed_loop

    res = run_closed_loop(P.scenario("x500", t_stop=7.0), fmu_dir=fmu_dir, build_missing=False)
    assert res["time"][-1] == pytest.approx(7.0)
    for i in range(1, 7):
        assert np.abs(res[f"controller.v1_{i}"]).max() < 0.05, i
    tilt = controller_profiles.load("x500")["tilt_max"]
    assert np.abs(res["plant.phi"]).max() < tilt and np.abs(res["plant.theta"]).max() < tilt
    assert res["plant.mixer_saturated"][res["time"] >= 2.0].mean() < 0.05
    from controller_fmu.profiles.make_profiles import X500_GAINS

    flight = {**controller_profiles.load("paper"), **controller_profiles.load("flight")}  # with the defaults it keeps
    flight_gains = {k: flight[k] for k in X500_GAINS}
    with pytest.raises(SimulationError, match="yaw left"):
        run_closed_loop(P.scenario("x500", t_stop=10.0, controller=flight_gains), fmu_dir=fmu_dir, build_missing=False)
