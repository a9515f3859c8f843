"""Your own vehicle: `quadfmu tune` (orchestration/study/tune.py), `--vehicle` and
`--controller-profile`, and the worked example examples/px4_sih_quadx/ (PX4's SIH quadrotor)."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from controller_fmu import profiles as controller_profiles
from controller_fmu.adapter import PARAMETER_DOCS
from controller_fmu.parameters import ControllerParameters
from fmu_common import ssv
from fmu_common.tables import parameter_vars, replace_flat
from orchestration import sigint
from orchestration.cli import main
from orchestration.study import profiles, tune
from orchestration.study.profiles import _vehicle_g_i, load_vehicle
from orchestration.study.scenario import PAPER_TABLE2_ETC

ROOT = Path(__file__).resolve().parents[1]

SIH = str(ROOT / "examples" / "px4_sih_quadx" / "vehicle.ssv")
SIH_PROFILE = ROOT / "examples" / "px4_sih_quadx" / "controller.ssv"


def _values(derived: dict) -> dict:
    return {k: v for k, (v, _) in derived.items()}


# --- tier 1: the derivation and the search's parts ---------------------------------------------

def test_derived_on_the_profiles_own_vehicle_is_the_profile():
    assert _values(tune.derive("x500", "x500")) == controller_profiles.load("x500")
    # flight.ssv leaves the model values at the controller's defaults, which are paper_x's (Table 1)
    defaults = {v.name: v.start for v in parameter_vars(ControllerParameters(), PARAMETER_DOCS)}
    flight = controller_profiles.load("flight")
    for k, v in _values(tune.derive("paper_x", "flight")).items():
        assert v == flight.get(k, defaults[k]), k


def test_derived_profile_carries_the_vehicle_and_keeps_the_integral_action():
    v, v0 = load_vehicle(SIH), load_vehicle("x500")
    d, base = _values(tune.derive(SIH, "x500")), controller_profiles.load("x500")
    for k in tune.MODEL_VALUES:
        assert d[k] == v[k]
    assert d["rotor_layout"] == "x" and d["dob_tau"] == v["tau_motor"] == 0.05
    g, g0 = _vehicle_g_i(v), _vehicle_g_i(v0)
    for i in range(6):  # g Lambda_hat' = k1 g^2 zeta2: the same in rad/s^2 and m/s^2 on both vehicles
        assert math.isclose(d[f"k1_{i + 1}"] * g[i] ** 2, base[f"k1_{i + 1}"] * g0[i] ** 2, rel_tol=1e-12)
    # every other value is x500.ssv's
    assert {k for k in d if d[k] != base.get(k)} <= {*tune.MODEL_VALUES, "dob_tau", *(f"k1_{i}" for i in range(1, 7))}
    with pytest.raises(ValueError, match=r"base = 'paper': a controller profile is derived from a rotor profile"):
        tune.derive(SIH, "paper")


def test_scaling_all_ones_is_the_derived_profile_and_the_prediction_follows_the_filter():
    d = tune.derive(SIH)
    assert tune._scaled(d, {k: 1.0 for k in tune.KNOBS}) == _values(d)
    s = tune._scaled(d, {"attitude reference filter": 0.5, "x, y prediction beyond the filter": 2.0})
    base = _values(d)
    assert s["wn_d"] == base["wn_d"] * 0.5
    rest = base["dob_lead_5"] - 2 / base["wn_d"]
    assert math.isclose(s["dob_lead_5"], 2 / s["wn_d"] + 2 * rest, rel_tol=1e-12)
    assert s["p1_1"] == base["p1_1"]


def test_violations_are_one_at_the_targets_and_a_lost_vehicle_is_infinite():
    at = tune.Flight(np.full(6, 0.05), 0.05, np.asarray(PAPER_TABLE2_ETC, float))
    v = tune.violations(at, tune.Flight(np.full(6, 0.05 / 1.2), 0.0, np.full(6, 4000.0)))
    assert v == pytest.approx({"error": 1.0, "saturation": 1.0, "transmissions": 1.0, "event/time": 1.0})
    assert tune.score(v) == pytest.approx(1.0)
    lost = tune.Flight(np.full(6, np.inf), 1.0, np.full(6, 1e9), diverged=True)
    assert tune.score(tune.violations(lost, at)) == math.inf


def test_the_x500_profile_with_only_the_model_values_swapped_loses_the_sih_vehicle():
    """Why the search exists: the SIH's 0.05 s thrusters (the x500's: 0.02 s) need other bandwidths."""
    f = tune.fly(SIH, _values(tune.derive(SIH)), 0.005, "time")
    assert f.saturated > 0.5 and f.error.max() > 0.2


# --- tier 2: the search end to end, and the CLI ------------------------------------------------

def test_tune_writes_a_profile_the_controller_loads_with_every_searched_value_sourced(tmp_path):
    out = tmp_path / "p.ssv"
    rc = main(["tune", SIH, "--candidates", "3", "--refine", "1", "-o", str(out), "--quiet"])
    assert rc in (0, 1) and out.exists()
    values, sources = ssv.read(out), ssv.sources(out)
    assert ssv.set_name(out) == "px4_sih_quadx"
    replace_flat(ControllerParameters(), values)  # every value in its range
    for name in ("p1_1", "dob_wn_4", "wn_d", "dob_lead_5"):
        assert sources[name].startswith("quadfmu tune: "), name
    assert sources["m"] == f"model value: m of vehicle {SIH}"


def test_tune_keeps_the_best_finalist_flown_at_every_step():
    best, derived, pool = tune.tune(SIH, candidates=3, refine=2, finalists=2, seed=1)
    assert len(pool) == 5 and pool[0].values == _values(derived)
    finals = [c for c in pool if len(c.results) == 3]
    assert len(finals) == 2 and best in finals and best.score == min(c.score for c in finals)
    assert sorted(best.results) == list(tune.STEPS)


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--profile", "paper", "--vehicle", SIH],
     r"profile = 'paper': a vehicle or controller profile of one's own goes with a rotor profile"),
    (["simulate", "--vehicle", "nowhere.ssv"], r"vehicle 'nowhere\.ssv': no such file"),
    (["simulate", "--controller-profile", "fast"], r"controller profile 'fast' is not one of .*nor the path"),
    (["tune", "nowhere.ssv"], r"vehicle 'nowhere\.ssv': no such file"),
])
def test_own_files_are_refused_by_name(argv, message, tmp_path, caplog):
    assert main(argv + ["-o", str(tmp_path / "o")] if argv[0] == "simulate" else argv) == 2
    assert any(re.search(message, r.getMessage()) for r in caplog.records), caplog.text


def test_a_vehicle_file_without_a_value_is_refused_naming_it(tmp_path):
    bad = tmp_path / "v.ssv"
    values = ssv.read(SIH)
    del values["tau_motor"], values["k_m"]
    ssv.write(bad, values, name="v")
    with pytest.raises(ValueError, match=r"has no k_m, tau_motor: a rotor vehicle needs"):
        load_vehicle(str(bad))
    assert main(["tune", str(bad), "-o", str(bad)]) == 2  # and never overwrites its input


@pytest.mark.parametrize("change, message", [
    ({"m": "heavy"}, r"vehicle '.*': m = 'heavy' is not a number \(an ssv:Real\)"),
    ({"a": 0.0}, r"plant parameter a = 0\.0 is outside the valid range \(0, inf\)"),
    ({"f_max": math.inf}, r"plant parameter f_max = inf is outside the valid range \(0, inf\)"),
    ({"tau_motor": -0.05}, r"plant parameter tau_motor = -0\.05 is outside the valid range \[0, inf\)"),
    ({"k_m": 0.0}, r"plant parameter k_m = 0\.0 is outside the valid range \(0, inf\)"),
])
def test_a_bad_vehicle_value_is_refused_before_the_search(change, message, tmp_path):
    """Found by trying: text for m, a = 0 (ZeroDivisionError), and values the plant FMU refuses
    (the search ran to its end on them before, and wrote a profile)."""
    bad = tmp_path / "v.ssv"
    ssv.write(bad, {**ssv.read(SIH), **change}, name="v")  # text is written as an ssv:String
    with pytest.raises(ValueError, match=message):
        load_vehicle(str(bad))


def test_bad_files_and_outputs_are_refused_before_anything_runs(tmp_path, monkeypatch):
    ctrl = tmp_path / "c.ssv"
    ssv.write(ctrl, {**ssv.read(SIH_PROFILE), "mu_1": 5.0}, name="c")
    with pytest.raises(ValueError, match=r"controller parameter mu_1 = 5\.0 is outside the valid range \(0, 1\)"):
        profiles.with_files("x500", vehicle=SIH, controller_profile=str(ctrl))
    assert main(["simulate", "--vehicle", SIH, "--controller-profile", str(ctrl), "-o", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()
    assert main(["tune", SIH, "-o", str(tmp_path / "noext")]) == 2  # --controller-profile reads .ssv paths only
    assert main(["tune", SIH, "--name", "my/quad"]) == 2
    monkeypatch.setattr(tune, "fly", lambda *a, **k: pytest.fail("no candidate may fly after a Ctrl-C"))
    monkeypatch.setattr(sigint, "_pending", True)  # a Ctrl-C that came while numba loaded the kernels
    with pytest.raises(KeyboardInterrupt):
        tune.tune(SIH, candidates=2, refine=0)


def test_with_files_names_the_profile_by_its_parameter_sets():
    assert profiles.with_files("x500", vehicle=SIH).name == "x500_on_px4_sih_quadx"
    assert profiles.with_files("x500", vehicle="x500") is profiles.X500
    p = profiles.with_files("x500", vehicle=SIH, controller_profile=str(SIH_PROFILE))
    assert p.name == "px4_sih_quadx" and profiles.profile("px4_sih_quadx") == p


# --- tier 3: the worked example through the FMUs -----------------------------------------------

def test_the_example_profile_flies_the_sih_vehicle_through_the_fmus(fmu_dir, tmp_path):
    """examples/px4_sih_quadx/controller.ssv (written by quadfmu tune) on its vehicle, 20 s at 5 ms,
    event-triggered, through the two FMUs: issue 8's error, saturation and transmission targets."""
    rc = main(["--fmu-dir", str(fmu_dir), "simulate", "--vehicle", SIH, "--controller-profile", str(SIH_PROFILE),
               "--trigger", "event", "--no-plots", "--quiet", "-o", str(tmp_path)])
    assert rc == 0
    s = json.loads((tmp_path / "px4_sih_quadx" / "summary.json").read_text())
    assert s["scenario"]["plant"]["tau_motor"] == 0.05 and s["scenario"]["controller"]["dob_tau"] == 0.05
    ev = s["event"]
    for c, n in zip(("phi", "theta", "psi", "z", "x", "y"), PAPER_TABLE2_ETC):
        assert ev["channels"][c]["max_abs_after"] < 0.05, c
        assert ev["channels"][c]["transmissions"] <= n, c
    assert ev["mixer_saturated_after_2s"] < 0.05


def test_a_campaign_spec_takes_ones_own_vehicle_and_profile():
    """quadfmu campaign/feasibility --vehicle/--controller-profile: the cases' start values are the
    files' (built in the parent, so the workers need nothing new), and the campaign is named after
    the profile (docs/evidence/campaigns/px4_sih_quadx_*)."""
    from orchestration.campaign.spec import load_spec

    spec = load_spec(ROOT / "campaigns" / "flight_trigger.toml", vehicle=SIH, controller_profile=str(SIH_PROFILE))
    assert (spec.name, spec.profile, spec.h) == ("px4_sih_quadx_trigger", "px4_sih_quadx", 0.005)
    assert spec.base_plant["m"] == 1.0 and spec.base_plant["tau_motor"] == 0.05 and spec.base_plant["n_sub"] == 5
    assert spec.base_plant["b_amp_3"] == profiles.physical_faults(SIH)["b_amp_3"]
    assert spec.base_controller["dob_tau"] == 0.05 and spec.base_controller == ssv.read(SIH_PROFILE)
    with pytest.raises(ValueError, match=r"profile = 'paper': a vehicle or controller profile of one's own"):
        load_spec(ROOT / "campaigns" / "rho_severity.toml", vehicle=SIH)


def test_an_ssp_archive_carries_ones_own_vehicle_and_profile(fmu_dir, tmp_path):
    """quadfmu export-ssp (and build-container) --vehicle/--controller-profile: the archive is named
    after the profile and binds the files' start values; run through the master, the SIH vehicle
    flies it (Jacobi, 5 ms, 20 s: every error after 12 s under 0.05)."""
    from orchestration.interop.ssp import read_ssp, run_ssp
    from orchestration.study.results import channel_metrics

    assert main(["--fmu-dir", str(fmu_dir), "export-ssp", "--vehicle", SIH, "--controller-profile",
                 str(SIH_PROFILE)]) == 0
    path = fmu_dir / "QuadrotorClosedLoop_px4_sih_quadx.ssp"
    params = {c.name: c.parameters for c in read_ssp(path).components}
    assert params["plant"]["m"] == 1.0 and params["plant"]["tau_motor"] == 0.05
    assert params["controller"]["dob_tau"] == 0.05 and params["controller"]["wn_d"] == ssv.read(SIH_PROFILE)["wn_d"]
    m = channel_metrics(run_ssp(path)[:-1], t_settle=12.0)
    assert all(m[c]["max_abs_after"] < 0.05 for c in m), m
    assert main(["export-ssp", "--profile", "paper", "--vehicle", SIH, "-o", str(tmp_path / "a.ssp")]) == 2


@pytest.mark.parametrize("name, message", [
    ("../../escaped", r"its name '\.\./\.\./escaped' \(the ssv:ParameterSet name\) is not a plain name"),
    ("my ctrl", r"its name 'my ctrl' .* is not a plain name"),
    ("flight", r"its name 'flight' is the shipped controller profile 'flight''s; give the file a name of its own"),
])
def test_a_profile_file_is_named_plainly_and_not_as_a_shipped_one(name, message, tmp_path):
    """Found by trying: the ParameterSet name names the results folder, the archive and the
    container's model identifier, so '../../escaped' wrote outside -o, and a file named 'flight'
    took the shipped flight profile's folder on that vehicle."""
    ctrl = tmp_path / "c.ssv"
    ssv.write(ctrl, ssv.read(SIH_PROFILE), name=name)
    with pytest.raises(ValueError, match=message):
        profiles.with_files("x500", vehicle=SIH, controller_profile=str(ctrl))
    assert main(["simulate", "--vehicle", SIH, "--controller-profile", str(ctrl), "-o", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists() and not (tmp_path / "escaped").exists()
    # the shipped file itself, by its path, is that profile
    shipped = str(ROOT / "controller_fmu" / "profiles" / "flight.ssv")
    assert profiles.with_files("flight", controller_profile=shipped) is profiles.FLIGHT


def test_a_profile_file_with_a_name_the_fmu_lacks_is_refused_before_any_folder(tmp_path):
    """Found by trying: an unknown parameter was refused only when the FMU was instantiated, after
    the results folder was made and an earlier run's result.csv removed."""
    ctrl = tmp_path / "c.ssv"
    ssv.write(ctrl, {**ssv.read(SIH_PROFILE), "bogus": 1.0}, name="c")
    with pytest.raises(ValueError, match=r"controller profile '.*c\.ssv': bogus is not a parameter of the controller FMU"):
        profiles.with_files("x500", vehicle=SIH, controller_profile=str(ctrl))
    with pytest.raises(ValueError, match=r"controller profile '.*vehicle\.ssv': .* are not a parameter of the controller FMU"):
        profiles.with_files("x500", vehicle=SIH, controller_profile=SIH)  # a vehicle file in its place
    assert main(["feasibility", str(ROOT / "campaigns" / "flight_rotor_loss.toml"), "--controller-profile", str(ctrl)]) == 2
