"""Our master (orchestration.fmi.master) runs the FMI 3.0 pair (orchestration/fmi/fmuinstance3.py)
as it runs the FMI 2.0 pair: same columns, same values bit for bit, same CLI output."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestration.fmi.build import CONTROLLER, PLANT, build, fmu_path
from orchestration.fmi.build3 import build3, fmu_path3
from orchestration.fmi.fmuinstance import FmuError, FmuInstance
from orchestration.fmi.fmuinstance3 import FmuInstance3, fmi_version, open_instance
from orchestration.fmi.master import Component, InstancePool, run
from orchestration.study.profiles import scenario
from orchestration.study.scenario import CONNECTIONS, Scenario, reference_inputs, run_closed_loop

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmus23")
    build(folder)
    build3(folder)
    return folder


def _equal(a: np.ndarray, b: np.ndarray) -> list[str]:
    """Names of the columns that differ (NaN equal to NaN)."""
    assert a.dtype.names == b.dtype.names
    return [n for n in a.dtype.names if not np.array_equal(a[n], b[n], equal_nan=True)]


def test_open_instance_picks_the_class_by_fmi_version(fmus):
    for spec in (PLANT, CONTROLLER):
        assert fmi_version(fmu_path(spec, fmus)) == "2.0"
        assert fmi_version(fmu_path3(spec, fmus)) == "3.0"
        i2, i3 = open_instance(fmu_path(spec, fmus), "a"), open_instance(fmu_path3(spec, fmus), "b")
        try:
            assert type(i2) is FmuInstance and type(i3) is FmuInstance3
            # the arrays repeat scalars and are left out: the same variables, with FMI 2.0 type names
            assert {n: v.type for n, v in i2.variables.items()} == {
                n: v.type for n, v in i3.variables.items() if n != "time"}
        finally:
            i2.close()
            i3.close()


@pytest.mark.parametrize("trigger", ["event", "time"])
def test_master_runs_the_fmi3_pair_bit_for_bit_as_the_fmi2_pair(fmus, trigger):
    """1 s of the paper scenario at 1 ms, every output of both FMUs (100 columns: the plant's states,
    faulted inputs, the controller's outputs, Boolean event_i and Integer n_tx_i). Same cores, same
    arithmetic, same call order, so equality and not a tolerance."""
    sc = Scenario(t_stop=1.0, h=0.001, controller={"trigger": trigger})
    runs = {fmi: run_closed_loop(sc, fmu_dir=fmus, build_missing=False, fmi=fmi) for fmi in (2, 3)}
    assert len(runs[3].dtype.names) > 80 and len(runs[3]) == 1001
    assert np.ptp(runs[3]["plant.z"]) > 1e-3  # the loop did something
    assert runs[3]["controller.n_tx_1"][-1] > 0
    assert _equal(runs[2], runs[3]) == []


def test_flight_profile_rotor_plant_bit_for_bit(fmus):
    """The flight profile (rotor plant, mixer, 5 ms) over 1 s: the FMI 3.0 plant runs the same rotor code."""
    sc = scenario("flight", t_stop=1.0)
    runs = {fmi: run_closed_loop(sc, fmu_dir=fmus, build_missing=False, fmi=fmi) for fmi in (2, 3)}
    assert "plant.mixer_saturated" in runs[3].dtype.names
    assert _equal(runs[2], runs[3]) == []


def test_measurement_noise_bit_for_bit(fmus):
    """The flight profile with Gauss-Markov measurement noise over 1 s: the FMI 3.0 plant draws the
    same noise (plant_fmu/sensors.py) and wires the same measured outputs."""
    from plant_fmu.sensors import noise_parameters

    sc = scenario("flight", t_stop=1.0, plant=noise_parameters(3e-4, 3e-4, 1e-3, 1e-3, tc=0.02, seed=9))
    runs = {fmi: run_closed_loop(sc, fmu_dir=fmus, build_missing=False, fmi=fmi) for fmi in (2, 3)}
    assert np.abs(runs[3]["plant.phi_dot_m"] - runs[3]["plant.phi_dot"]).max() > 1e-4
    assert _equal(runs[2], runs[3]) == []


def test_pooled_fmi3_instances_reset_to_the_same_run(fmus):
    """InstancePool resets the FMI 3.0 instances with fmi3Reset: a second run equals the first."""
    sc = Scenario(t_stop=0.3, h=0.001, controller={"trigger": "event"})
    pool = InstancePool()
    try:
        first = run_closed_loop(sc, fmu_dir=fmus, build_missing=False, fmi=3, pool=pool)
        assert len(pool) == 2
        second = run_closed_loop(sc, fmu_dir=fmus, build_missing=False, fmi=3, pool=pool)
    finally:
        pool.close()
    assert _equal(first, second) == []


def test_fmi3_run_refuses_a_start_time_other_than_zero(fmus):
    comps = [Component("controller", str(fmu_path3(CONTROLLER, fmus))),
             Component("plant", str(fmu_path3(PLANT, fmus)), {"form": "channel"})]
    with pytest.raises(ValueError, match=r"t0 = 0\.5 s: an FMI 3\.0 run .* must start at t0 = 0"):
        run(comps, CONNECTIONS, t0=0.5, t_stop=0.6, h=0.001, external=reference_inputs)


def test_fmi3_refusal_names_the_fmi3_call_and_the_reason(fmus):
    with pytest.raises(FmuError, match=r"fmi3ExitInitializationMode failed at t=0 \(status fatal\): .*mu_1"):
        run_closed_loop(Scenario(t_stop=0.01, controller={"mu_1": 2.0}), fmu_dir=fmus, build_missing=False, fmi=3)


def test_run_closed_loop_refuses_an_unknown_fmi_version(fmus):
    with pytest.raises(ValueError, match=r"fmi = 4 .* 2 or 3"):
        run_closed_loop(Scenario(t_stop=0.01), fmu_dir=fmus, build_missing=False, fmi=4)


def _quadfmu(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestration.cli", *args], capture_output=True, text=True,
                          timeout=300)


def test_cli_simulate_fmi3_writes_what_fmi2_writes(fmus, tmp_path):
    common = ["--fmu-dir", str(fmus), "simulate", "--profile", "paper", "--stop-time", "0.2", "--no-plots",
              "--quiet"]
    out = {}
    for fmi in ("2", "3"):
        p = _quadfmu(*common, "--fmi", fmi, "-o", str(tmp_path / fmi))
        assert p.returncode == 0, p.stderr
        out[fmi] = tmp_path / fmi
    for name in ("result.csv", "result_time_triggered.csv"):
        assert (out["3"] / name).read_bytes() == (out["2"] / name).read_bytes()
    s2, s3 = (json.loads((out[f] / "summary.json").read_text()) for f in ("2", "3"))
    assert (s2["scenario"].pop("fmi"), s3["scenario"].pop("fmi")) == ("2.0", "3.0")
    for mode in ("event", "time"):
        s2[mode]["extra"].pop("wall_time_s"), s3[mode]["extra"].pop("wall_time_s")
    assert s2 == s3


def test_cli_simulate_refuses_another_fmi_version(fmus, tmp_path):
    p = _quadfmu("--fmu-dir", str(fmus), "simulate", "--fmi", "1", "-o", str(tmp_path))
    assert p.returncode == 2 and "--fmi: invalid choice: '1'" in p.stderr


# ------------------------------------------------------------------ SSP archive of the FMI 3.0 pair

@pytest.fixture(scope="module")
def ssps(fmus, tmp_path_factory):
    from orchestration.interop.ssp import export_ssp

    folder = tmp_path_factory.mktemp("ssp23")
    return {fmi: export_ssp(folder / f"loop{fmi}.ssp", fmu_dir=fmus, t_stop=1.0, h=0.001, build_missing=False,
                            fmi=fmi) for fmi in (2, 3)}


def test_ssp_fmi3_references_and_embeds_the_fmi3_fmus_which_validate(ssps, tmp_path):
    import zipfile
    from xml.etree import ElementTree as ET

    from fmpy.validation import validate_fmu
    from orchestration.interop.ssp import FMU_MIME, NS, read_ssp

    with zipfile.ZipFile(ssps[3]) as z:
        names = set(z.namelist())
        root = ET.fromstring(z.read("SystemStructure.ssd"))
        z.extractall(tmp_path)
    comps = {c.get("name"): c for c in root.iter(f"{{{NS['ssd']}}}Component")}
    assert {n: (c.get("type"), c.get("source")) for n, c in comps.items()} == {
        "controller": (FMU_MIME, "resources/EventTriggeredController_fmi3.fmu"),
        "plant": (FMU_MIME, "resources/QuadrotorPlant_fmi3.fmu")}
    assert names == {"SystemStructure.ssd", "resources/EventTriggeredController_fmi3.fmu",
                     "resources/QuadrotorPlant_fmi3.fmu"}
    for c in comps.values():
        fmu = tmp_path / c.get("source")
        assert fmi_version(fmu) == "3.0"
        assert validate_fmu(str(fmu)) == []
    # SSP 1.0 connector types only, no connector for an array (f, event, n_tx, Gamma_hat)
    kinds = {child.tag.split("}")[1] for conn in root.iter(f"{{{NS['ssd']}}}Connector") for child in conn}
    assert kinds == {"Real", "Integer", "Boolean", "String"}
    connectors = {conn.get("name") for conn in comps["controller"].iter(f"{{{NS['ssd']}}}Connector")}
    assert {"event_1", "n_tx_6", "Gamma_hat_1"} <= connectors and not {"event", "n_tx", "Gamma_hat"} & connectors
    # the same system as the FMI 2.0 archive, apart from the file names (read by fmpy's validating reader)
    s2, s3 = read_ssp(ssps[2]), read_ssp(ssps[3])
    assert s3.connections == s2.connections and [c.parameters for c in s3.components] == [
        c.parameters for c in s2.components]


def test_our_master_runs_the_fmi3_ssp_as_the_fmi2_ssp(ssps):
    from orchestration.interop.ssp import run_ssp

    a, b = run_ssp(ssps[2], t_stop=0.3), run_ssp(ssps[3], t_stop=0.3)
    assert np.ptp(b["plant.z"]) > 0 and _equal(a, b) == []


def test_fmpy_ssp_master_loads_every_component_as_fmi2(ssps):
    """fmpy 0.3.32's simulate_ssp makes an FMU2Slave of every component (fmpy/ssp/simulation.py,
    instantiate_fmu), so it looks for the FMI 2.0 binary path of an FMI 3.0 FMU and fails."""
    from orchestration.interop.ssp import run_fmpy_ssp

    with pytest.raises(Exception, match=r"Cannot find shared library .*/binaries/linux64/\w+\.so"):
        run_fmpy_ssp(ssps[3], t_stop=0.01)


# ------------------------------------------------------------------ fmpy's command line

def _fmpy_cli(fmu, out, *args) -> list[list[str]]:
    fmpy = Path(sys.executable).with_name("fmpy")
    p = subprocess.run([str(fmpy), "simulate", str(fmu), *args, "--output-file", str(out)], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    import csv

    with open(out) as f:
        return list(csv.reader(f))


def _columns(rows) -> dict[str, list[str]]:
    return {h: [r[j] for r in rows[1:]] for j, h in enumerate(rows[0])}


HOVER = ["--start-values", "tau_T", "19.6", "d_scale", "0", *[a for i in range(1, 7) for a in (f"b_onset_{i}", "1e9")]]


def test_fmpy_simulate_cli_runs_each_fmi3_fmu_as_the_fmi2_one(fmus, tmp_path):
    """The README's `fmpy simulate` commands (shorter runs): every column the FMI 2.0 FMU writes, the
    FMI 3.0 FMU writes with the same text; it adds its arrays, one column each (elements separated
    by spaces). The Model Exchange
    plant under fmpy's default CVode holds the hover trim as exactly as the RK4 plant."""
    root = Path(__file__).resolve().parents[1]
    runs = {}
    for name, fmu in (("plant2", fmu_path(PLANT, fmus)), ("plant3", fmu_path3(PLANT, fmus)),
                      ("me3", fmus / "QuadrotorPlantME_fmi3.fmu")):
        runs[name] = _columns(_fmpy_cli(fmu, tmp_path / f"{name}.csv", *HOVER, "--stop-time", "0.2",
                                        "--output-interval", "0.001"))
    for name, fmu in (("ctrl2", fmu_path(CONTROLLER, fmus)), ("ctrl3", fmu_path3(CONTROLLER, fmus))):
        runs[name] = _columns(_fmpy_cli(fmu, tmp_path / f"{name}.csv", "--input-file",
                                        str(root / "examples" / "controller_inputs.csv"), "--stop-time", "0.2",
                                        "--output-interval", "0.001"))
    assert len(runs["plant2"]["z"]) == 201 and len(runs["ctrl2"]["tau_T"]) == 201
    assert set(runs["plant3"]) - set(runs["plant2"]) == {"f"}
    assert set(runs["ctrl3"]) - set(runs["ctrl2"]) == {"event", "n_tx", "Gamma_hat"}
    assert set(runs["me3"]) - set(runs["plant2"]) == {"s_1", "s_2", "s_3", "s_4"}  # its motor states
    assert {h: runs["me3"][h] for h in runs["plant2"]} == runs["plant2"]
    for a, b in (("plant2", "plant3"), ("ctrl2", "ctrl3")):
        assert {h: runs[b][h] for h in runs[a]} == runs[a]
    # fmpy writes an array's elements with 16 significant digits, which do not always round-trip
    # (1.0527412069175714 is written 1.052741206917571), and a scalar with repr()
    arr = np.array([[float(x) for x in row.split()] for row in runs["ctrl3"]["Gamma_hat"]])
    sca = np.array([[float(x) for x in runs["ctrl2"][f"Gamma_hat_{i}"]] for i in (1, 2, 3)]).T
    assert np.allclose(arr, sca, rtol=1e-15, atol=0)
    assert len(set(runs["ctrl2"]["tau_T"])) > 10  # the controller's output moves


def test_spread_runs_the_fmi3_pair_as_the_fmi2_pair(fmus):
    """`quadfmu spread --fmi 3` (orchestration.study.spread with fmi=3): the same figures per run."""
    from orchestration.study.spread import spread

    out = {fmi: spread(Scenario(t_stop=0.3, h=0.001), fmu_dir=str(fmus), runs=2, eps=1e-9, triggers=("event",),
                       workers=1, fmi=fmi) for fmi in (2, 3)}
    assert out[2]["modes"] == out[3]["modes"]
    assert out[3]["modes"]["event"]["stopped"] == []


# ------------------------------------------------------------------ fmu-manipulation-toolbox container

def test_fmu_manipulation_toolbox_container_runs_the_fmi3_pair(fmus, tmp_path):
    """`quadfmu build-container --fmi 3`: fmu-manipulation-toolbox 2.0 embeds the FMI 3.0 pair in
    an FMI 3.0 container, and fmpy's command line runs it: the 12 plant states equal those of the
    FMI 2.0 pair's container (`quadfmu build-container`) with the same text over 0.2 s."""
    from orchestration.cli import main
    from orchestration.interop.container import build_closed_loop_fmu

    c3 = tmp_path / "Loop3.fmu"
    assert main(["--fmu-dir", str(fmus), "build-container", "--fmi", "3", "--dest", str(c3)]) == 0
    assert fmi_version(c3) == "3.0"
    c2 = build_closed_loop_fmu(tmp_path / "Loop2.fmu", fmu_dir=fmus)
    args = ("--stop-time", "0.2", "--output-interval", "0.001")
    r3, r2 = (_columns(_fmpy_cli(c, tmp_path / f"{c.stem}.csv", *args)) for c in (c3, c2))
    assert len(r3["plant.z"]) == 201 and len(set(r3["plant.z"])) > 10
    assert {h: r2[h] for h in r3} == r3


EXIT_UNDER_ANOTHER_SPELLING = """
import ctypes, os, shutil, sys
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave
md = read_model_description(sys.argv[1])
d = str(extract(sys.argv[1]))
s = FMU3Slave(guid=md.guid, unzipDirectory=d.rstrip("/") + "//", modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="left_alive")
s.instantiate()
shutil.rmtree(d)  # as fmpy does after a run; the library stays loaded
registry = next(m for k, m in sys.modules.items() if k.startswith("_fmubuild3_bundles_"))
(path,) = registry.exit_guard_paths
try:
    ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NOW)
    by_path = True
except OSError:
    by_path = False
print("by path", by_path, "by the loader's name", registry.loaded_name(path) == d.rstrip("/") + "//binaries/x86_64-linux/"
      + md.coSimulation.modelIdentifier + ".so")
"""


def test_exit_release_finds_a_binary_loaded_under_another_spelling(fmus):
    """fmu-manipulation-toolbox's FMI 3.0 container loads the embedded binaries as
    '.../resources//00/binaries/...', and fmpy deletes the extracted files before exit. A
    dlopen(RTLD_NOLOAD) by the shim's spelling of the path then misses the loaded library, the
    PyState was not released before the C destructors, and `fmpy simulate` of the container
    aborted at exit ("corrupted double-linked list") in 17 of 20 runs from a shell. The release
    looks the library up by the loader's own name; the process exits cleanly."""
    proc = subprocess.run([sys.executable, "-c", EXIT_UNDER_ANOTHER_SPELLING, str(fmu_path3(PLANT, fmus))],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "by path False by the loader's name True" in proc.stdout, proc.stdout


def test_cli_simulate_fmi3_refused_parameter_is_bad_input_named_by_the_fmu(fmus, tmp_path):
    p = _quadfmu("--fmu-dir", str(fmus), "simulate", "--fmi", "3", "--profile", "paper", "--stop-time", "0.01",
                 "--set", "controller.mu_1=2", "--no-plots", "--quiet", "-o", str(tmp_path))
    assert p.returncode == 2
    assert ("FMU 'controller': fmi3ExitInitializationMode failed at t=0 (status fatal): ValueError: "
            "controller parameter mu_1 = 2.0 is outside the valid range (0, 1)") in p.stderr
    assert "Traceback" not in p.stderr
