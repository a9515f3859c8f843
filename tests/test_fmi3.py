"""FMI 3.0 versions of both FMUs (pythonfmu3; docs/FMI3.md): built into a temporary folder next to
the FMI 2.0 ones, validated by fmpy, run on their own by fmpy.simulate_fmu, and in closed loop,
where they must give the FMI 2.0 pair's result bit for bit."""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.sundials import CVodeSolver
from fmpy.validation import validate_fmu

from controller_fmu.adapter import EventTriggeredControllerAdapter
from controller_fmu.adapter3 import EventTriggeredControllerAdapter3
from orchestration.fmi.build import CONTROLLER, PLANT, build, fmu_path
from orchestration.fmi.build3 import PLANT_ME3, build3, fmu_path3
from orchestration.study.scenario import CONNECTIONS, PLANT_FORM, reference_inputs
from plant_fmu.adapter import QuadrotorPlantAdapter
from plant_fmu.adapter3 import QuadrotorPlantAdapter3

pytestmark = pytest.mark.fmu
ROOT = Path(__file__).resolve().parents[1]
HOVER = {"tau_T": 19.6, "d_scale": 0.0, **{f"b_onset_{i}": 1e9 for i in range(1, 7)}}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmus")
    build(folder)
    build3(folder)
    return {(spec.model_name, 2): fmu_path(spec, folder) for spec in (PLANT, CONTROLLER)} | {
        (spec.model_name, 3): fmu_path3(spec, folder) for spec in (PLANT, CONTROLLER, PLANT_ME3)}


def test_names_say_which_is_which(fmus):
    for (name, fmi), path in fmus.items():
        assert path.name == (f"{name}.fmu" if fmi == 2 else f"{name}_fmi3.fmu")
        md = read_model_description(str(path))
        assert md.fmiVersion == ("2.0" if fmi == 2 else "3.0")
        assert (md.modelExchange if name == PLANT_ME3.model_name else md.coSimulation).modelIdentifier == name


@pytest.mark.parametrize("name", [PLANT.model_name, CONTROLLER.model_name, PLANT_ME3.model_name])
def test_fmpy_validation_finds_no_problem(fmus, name):
    assert validate_fmu(str(fmus[name, 3])) == []


@pytest.mark.parametrize("name", [PLANT.model_name, CONTROLLER.model_name])
def test_same_interface_as_fmi2_with_units_and_descriptions(fmus, name):
    tables = {PLANT.model_name: QuadrotorPlantAdapter3.VARIABLES,
              CONTROLLER.model_name: EventTriggeredControllerAdapter3.VARIABLES}
    tables = {k: {v.name: v for v in t} for k, t in tables.items()}
    v2 = {v.name: v for v in read_model_description(str(fmus[name, 2])).modelVariables}
    md3 = read_model_description(str(fmus[name, 3]))
    v3 = {v.name: v for v in md3.modelVariables}
    arrays = {n for n, v in v3.items() if v.dimensions}
    assert set(v3) - set(v2) == {"time"} | arrays
    assert set(v2) <= set(v3)
    types = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
    for n, a in v2.items():
        b = v3[n]
        assert (b.valueReference, b.causality, b.variability, b.description, b.unit, types[a.type]) == (
            a.valueReference, a.causality, a.variability, a.description, a.unit, b.type), n
        if a.causality in ("parameter", "input") and a.type == "Real":
            # FMI 3.0 carries the table's start exactly (repr); pythonfmu 0.7 writes 16 digits,
            # which does not round-trip every double (b_phase_2 = pi/2: 1.570796326794897)
            assert float(b.start) == tables[name][n].start, n
            assert float(b.start) == pytest.approx(float(a.start), rel=1e-15, abs=0.0), n
    for n, v in v3.items():
        assert v.description, n
        if v.type == "Float64" and n not in ("time",):
            assert v.unit is not None or v2.get(n) is not None and v2[n].unit is None, n
    assert v3["time"].causality == "independent" and v3["time"].unit == "s"
    assert md3.coSimulation.canGetAndSetFMUstate and md3.coSimulation.canSerializeFMUstate
    assert md3.coSimulation.canHandleVariableCommunicationStepSize


def test_arrays_hold_their_scalars(fmus):
    """Each array gathers scalar outputs of one unit; one fmpy run reads both."""
    md = read_model_description(str(fmus[CONTROLLER.model_name, 3]))
    v = {x.name: x for x in md.modelVariables}
    assert [d.start for d in v["event"].dimensions] == [6] and v["event"].type == "Boolean"
    assert v["Gamma_hat"].unit == "1"
    inputs = np.genfromtxt(ROOT / "examples" / "controller_inputs.csv", delimiter=",", names=True)
    r = simulate_fmu(str(fmus[CONTROLLER.model_name, 3]), input=inputs, stop_time=1.0, output_interval=0.001,
                     output=["event", "n_tx", "Gamma_hat"] + [f"n_tx_{i}" for i in range(1, 7)]
                     + [f"event_{i}" for i in range(1, 7)] + [f"Gamma_hat_{i}" for i in range(1, 4)])
    for i in range(6):
        assert np.array_equal(r["n_tx"][:, i], r[f"n_tx_{i + 1}"])
        assert np.array_equal(r["event"][:, i], r[f"event_{i + 1}"])
    for i in range(3):
        assert np.array_equal(r["Gamma_hat"][:, i], r[f"Gamma_hat_{i + 1}"])
    assert r["n_tx"][-1].sum() > 6  # the trigger did fire in that second
    p = read_model_description(str(fmus[PLANT.model_name, 3]))
    f = next(x for x in p.modelVariables if x.name == "f")
    assert [d.start for d in f.dimensions] == [4] and f.unit == "N"


def _simulate_both(fmus, name, **kwargs):
    out = [simulate_fmu(str(fmus[name, fmi]), **kwargs) for fmi in (2, 3)]
    common = [n for n in out[0].dtype.names if n in out[1].dtype.names]
    assert len(common) > 10
    return out, common


def test_fmpy_simulate_plant_hovers_as_fmi2(fmus):
    (r2, r3), common = _simulate_both(fmus, PLANT.model_name, start_values=HOVER, stop_time=1.0,
                                      output_interval=0.001)
    assert len(r3) == 1001
    assert np.all(r3["z"] == 1.0) and np.all(r3["psi"] == math.pi / 4)  # the trim holds exactly
    for n in common:
        assert np.array_equal(r2[n], r3[n]), n


def test_fmpy_simulate_controller_as_fmi2(fmus):
    inputs = np.genfromtxt(ROOT / "examples" / "controller_inputs.csv", delimiter=",", names=True)
    (r2, r3), common = _simulate_both(fmus, CONTROLLER.model_name, input=inputs, stop_time=1.0,
                                      output_interval=0.001)
    for n in common:
        assert np.array_equal(r2[n], r3[n]), n


# ------------------------------------------------------------------ closed loop, FMI 2.0 vs 3.0

class _Slave:
    """The fmpy calls a Gauss-Seidel loop needs, by variable name, for either FMI version."""

    def __init__(self, path, fmi, name, parameters):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        types = {v.name: v.type for v in md.modelVariables}
        cls = FMU2Slave if fmi == 2 else FMU3Slave
        self.fmu = cls(guid=md.guid, unzipDirectory=extract(str(path)),
                       modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        if fmi == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
            self.get, self.set = self.fmu.getReal, self.fmu.setReal
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
            self.get, self.set = self.fmu.getFloat64, self.fmu.setFloat64
        setters = {"String": self.fmu.setString, "Integer": getattr(self.fmu, "setInteger", None),
                   "Int32": getattr(self.fmu, "setInt32", None), "Boolean": self.fmu.setBoolean}
        for k, v in parameters.items():
            setters.get(types[k], self.set)([self.vr[k]], [v])
        self.fmu.exitInitializationMode()

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def gauss_seidel(plant_path, controller_path, fmi, *, t_stop, h, plant_params=None, controller_params=None,
                 plant=None):
    """The master's Gauss-Seidel step (orchestration/fmi/master.py) with plain fmpy: controller
    from x(t_k) and the reference, plant from u(t_k), record, both step from t_k = k*h.
    plant: a ready plant with vr, get, set, step(t, h), close (default: the co-simulation FMU)."""
    ctrl = _Slave(controller_path, fmi, "controller", controller_params or {})
    if plant is None:
        plant = _Slave(plant_path, fmi, "plant", {"form": PLANT_FORM, **(plant_params or {})})
    to_ctrl = [(plant.vr[c.src.split(".")[1]], ctrl.vr[c.dst.split(".")[1]]) for c in CONNECTIONS
               if c.dst.startswith("controller.")]
    to_plant = [(ctrl.vr[c.src.split(".")[1]], plant.vr[c.dst.split(".")[1]]) for c in CONNECTIONS
                if c.dst.startswith("plant.")]
    ref_keys = list(reference_inputs(0.0))
    ref_vrs = [ctrl.vr[k.split(".")[1]] for k in ref_keys]
    rec_plant = [plant.vr[n] for n in ("phi", "theta", "psi", "z", "x", "y", "u_f_1", "u_f_4")]
    rec_ctrl = [ctrl.vr[n] for n in ("tau_T", "tau_phi", "u_a_4", "u_a_5", "Lambda_hat_1", "Gamma_hat_1")]
    n = int(round(t_stop / h))
    rows = np.empty((n + 1, len(rec_plant) + len(rec_ctrl)))
    try:
        for k in range(n + 1):
            t = k * h
            ref = reference_inputs(t)
            ctrl.set([d for _, d in to_ctrl] + ref_vrs,
                     plant.get([s for s, _ in to_ctrl]) + [ref[key] for key in ref_keys])
            plant.set([d for _, d in to_plant], ctrl.get([s for s, _ in to_plant]))
            rows[k] = plant.get(rec_plant) + ctrl.get(rec_ctrl)
            if k < n:
                ctrl.step(t, h)
                plant.step(t, h)
    finally:
        ctrl.close()
        plant.close()
    return rows


def test_closed_loop_fmi3_pair_equals_fmi2_pair_bit_for_bit(fmus):
    """2 s of the paper scenario at 1 ms: every recorded plant state, faulted input and controller
    output equal, bit for bit. Same cores, same arithmetic, same call order: there is nothing that
    may round differently, so the test asserts equality, not a tolerance."""
    runs = {fmi: gauss_seidel(fmus[PLANT.model_name, fmi], fmus[CONTROLLER.model_name, fmi], fmi,
                              t_stop=2.0, h=0.001) for fmi in (2, 3)}
    assert np.all(np.isfinite(runs[3]))
    assert np.ptp(runs[3][:, 3]) > 1e-3  # z moved: the loop did something
    assert np.array_equal(runs[2], runs[3])


def test_the_simple_loop_is_the_masters(fmus):
    """The FMI 2.0 loop above equals our master's Gauss-Seidel run (orchestration.fmi.master),
    so the FMI 3.0 pair also reproduces what `quadfmu simulate` computes, over 0.5 s."""
    from orchestration.study.scenario import Scenario, run_closed_loop

    folder = fmus[PLANT.model_name, 2].parent
    res = run_closed_loop(Scenario(t_stop=0.5, h=0.001), fmu_dir=folder, build_missing=False,
                          record=["plant.z", "plant.phi", "controller.tau_T"])
    rows = gauss_seidel(fmus[PLANT.model_name, 3], fmus[CONTROLLER.model_name, 3], 3, t_stop=0.5, h=0.001)
    assert np.array_equal(res["plant.z"], rows[:, 3])
    assert np.array_equal(res["plant.phi"], rows[:, 0])
    assert np.array_equal(res["controller.tau_T"], rows[:, 8])


# ------------------------------------------------------------------ FMU state, refusals, hygiene

def _run_script(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=120)


def test_fmu_state_replays_and_crosses_versions(fmus):
    """fmi3GetFMUState/SetFMUState replay bit for bit; a state serialized by the FMI 2.0 plant
    restores in the FMI 3.0 plant (the same kind of state)."""
    def plant(fmi):
        return _Slave(fmus[PLANT.model_name, fmi], fmi, f"p{fmi}", {"form": PLANT_FORM})

    p3, p2 = plant(3), plant(2)
    z, u = p3.vr["z"], [p3.vr["tau_T"], p3.vr["tau_phi"]]
    try:
        for p in (p2, p3):
            p.set(u, [21.0, 0.3])
        for k in range(200):
            p3.step(k * 0.001, 0.001)
            p2.step(k * 0.001, 0.001)
        s3 = p3.fmu.getFMUState()
        blob = p2.fmu.serializeFMUState(p2.fmu.getFMUState())
        ahead = []
        for k in range(200, 400):
            p3.step(k * 0.001, 0.001)
            ahead.append(p3.get([z])[0])
        p3.fmu.setFMUState(s3)
        again = []
        for k in range(200, 400):
            p3.step(k * 0.001, 0.001)
            again.append(p3.get([z])[0])
        assert again == ahead and ahead[0] != ahead[-1]
        p3.fmu.setFMUState(p3.fmu.deserializeFMUState(blob))  # the FMI 2.0 plant's state at 0.2 s
        crossed = []
        for k in range(200, 400):
            p3.step(k * 0.001, 0.001)
            crossed.append(p3.get([z])[0])
        assert crossed == ahead
    finally:
        p3.close()
        p2.close()


def test_refused_parameter_is_fatal_with_its_reason_and_the_host_survives(fmus):
    """mu_1 = 2: fmi3ExitInitializationMode returns fmi3Fatal naming it; a new instance of the
    same FMU then runs, and the process ends normally (pythonfmu3 over-releases on an exception
    as pythonfmu 0.7 does; fmu_common.errors.refuse gives the references back)."""
    r = _run_script(f"""
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave
        path = {str(fmus[CONTROLLER.model_name, 3])!r}
        md = read_model_description(path)
        vr = {{v.name: v.valueReference for v in md.modelVariables}}
        d = extract(path)
        messages = []
        def log(env, status, category, message):
            messages.append((status, message.decode()))
        s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="c")
        s.instantiate(logMessage=log)
        s.enterInitializationMode()
        s.setFloat64([vr["mu_1"]], [2.0])
        try:
            s.exitInitializationMode()
        except Exception as e:
            print("refused:", e)
        print(messages[-1])
        s2 = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                       instanceName="c2")
        s2.instantiate()
        s2.enterInitializationMode()
        s2.exitInitializationMode()
        for k in range(10):
            s2.doStep(k * 0.001, 0.001)
        print("steps:", s2.getFloat64([vr["time"]]))
        s2.terminate(); s2.freeInstance()
    """)
    assert r.returncode == 0, r.stderr
    assert "fmi3ExitInitializationMode failed with status 4" in r.stdout
    assert "controller parameter mu_1 = 2.0 is outside the valid range (0, 1)" in r.stdout
    assert "steps: [0.01" in r.stdout


def test_repeated_instances_leave_the_host_as_it_was(fmus):
    """pythonfmu3's loader puts resources/ on sys.path and the shim module in sys.modules; the
    shim takes both back, so 20 instantiate/free cycles leave sys.path and sys.modules as they were."""
    r = _run_script(f"""
        import sys
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave
        path = {str(fmus[PLANT.model_name, 3])!r}
        md = read_model_description(path)
        d = extract(path)
        def cycle(i):
            s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=f"p{{i}}")
            s.instantiate(); s.enterInitializationMode(); s.exitInitializationMode()
            s.doStep(0.0, 0.001); s.terminate(); s.freeInstance()
        cycle(0)
        path0, mods0 = list(sys.path), set(sys.modules)
        for i in range(1, 21):
            cycle(i)
        print("path", sys.path == path0, "modules", sorted(set(sys.modules) ^ mods0))
        print("shim", [m for m in sys.modules if m.endswith("_fmi3")], "resources", [p for p in sys.path if str(d) in str(p)])
    """)
    assert r.returncode == 0, r.stderr
    assert "path True modules []" in r.stdout
    assert "shim [] resources []" in r.stdout


def test_pythonfmu3_clock_call_aborts_the_host(fmus):
    """docs/FMI3.md: pythonfmu3 0.3.4 has no clocks; fmi3GetClock throws a C++ exception out of
    a C function (fmi_functions.cpp, NOT_IMPLEMENTED), and the host process aborts (SIGABRT).
    Pinned so that a pythonfmu3 that implements clocks is noticed."""
    r = _run_script(f"""
        import ctypes
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave, fmi3ValueReference, fmi3Clock
        path = {str(fmus[CONTROLLER.model_name, 3])!r}
        md = read_model_description(path)
        s = FMU3Slave(guid=md.guid, unzipDirectory=extract(path),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
        s.instantiate()
        print("calling", flush=True)
        vr = (fmi3ValueReference * 1)(0)
        out = (fmi3Clock * 1)()
        s.dll.fmi3GetClock(s.component, vr, ctypes.c_size_t(1), out)
        print("returned")
    """)
    assert "calling" in r.stdout and "returned" not in r.stdout
    assert r.returncode == -6, (r.returncode, r.stderr[-500:])


def test_pythonfmu3_get_with_too_many_values_kills_the_host(fmus):
    """docs/FMI3.md: pythonfmu3 0.3.4's getters read nValues items from the slave's list without
    checking its length, and the slave never sees nValues: an fmi3GetBoolean of one scalar with
    nValues 3 is a SIGSEGV. Pinned so that a pythonfmu3 that checks it is noticed."""
    r = _run_script(f"""
        import ctypes
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave, fmi3ValueReference, fmi3Boolean
        path = {str(fmus[CONTROLLER.model_name, 3])!r}
        md = read_model_description(path)
        s = FMU3Slave(guid=md.guid, unzipDirectory=extract(path),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
        s.instantiate(); s.enterInitializationMode(); s.exitInitializationMode()
        vr = (fmi3ValueReference * 1)(next(v.valueReference for v in md.modelVariables if v.name == "event_1"))
        out = (fmi3Boolean * 8)()
        s.fmi3GetBoolean(s.component, vr, 1, out, 1)
        print("one value", flush=True)
        s.fmi3GetBoolean(s.component, vr, 1, out, 3)
        print("returned", flush=True)
    """)
    assert "one value" in r.stdout and "returned" not in r.stdout, (r.stdout, r.stderr[-500:])
    assert r.returncode == -11, (r.returncode, r.stderr[-500:])


def test_cli_build_fmi3_writes_only_the_fmi3_fmus(tmp_path):
    r = subprocess.run([sys.executable, "-m", "orchestration.cli", "--fmu-dir", str(tmp_path), "build", "--fmi", "3"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.glob("*.fmu")) == [
        "EventTriggeredController_fmi3.fmu", "QuadrotorPlantME_fmi3.fmu", "QuadrotorPlant_fmi3.fmu"]
    assert r.stdout.count(": valid") == 3


# ------------------------------------------------------------------ in process (adapter tier)

def _names(slave):
    return {v.name: vr for vr, v in slave.vars.items()}


def _refused(fn, pattern, monkeypatch):
    import logging

    from fmu_common import errors
    from fmu_common.errors import REFUSAL_LOGGER, FmiRefusal

    monkeypatch.setattr(logging.getLogger(REFUSAL_LOGGER), "disabled", True)
    monkeypatch.setattr(errors, "_give_back_references", lambda slave: None)  # no C++ layer here
    with pytest.raises(FmiRefusal, match=pattern):
        fn()


@pytest.mark.parametrize("adapter", [QuadrotorPlantAdapter3, EventTriggeredControllerAdapter3])
def test_every_pythonfmu3_entry_point_is_guarded_under_its_fmi3_name(adapter):
    from fmu_common.fmi3 import ENTRY_POINTS

    for name, call in ENTRY_POINTS.items():
        assert getattr(adapter, name).fmi_call == call, name


@pytest.mark.parametrize("call, args, pattern", [
    ("do_step", (0.0, 1e-3), r"fmi3DoStep in the instantiated phase"),
    ("get_float64", ([99999],), r"fmi3GetFloat64: valueReference 99999 names no variable of this FMU"),
    ("set_float64", (["z"], [1.0]), r"fmi3SetFloat64: 'z' \(valueReference \d+, causality output\) cannot be set"),
    ("get_boolean", (["tau_T"],), r"fmi3GetBoolean: valueReference \d+ is 'tau_T', of type Float64, not Boolean"),
    ("set_float64", (["tau_T"], [math.nan]), r"input tau_T = nan is not finite"),
    ("_set_fmu_state", ({"format": "x"},), r"fmi3SetFMUState refused the state: format 'x'"),
])
def test_plant3_refuses_with_fmi3_names(call, args, pattern, monkeypatch):
    p = QuadrotorPlantAdapter3(instance_name="p")
    names = _names(p)
    vrs = [names[v] if isinstance(v, str) else v for v in args[0]] if isinstance(args[0], list) else args[0]
    _refused(lambda: getattr(p, call)(vrs, *args[1:]), pattern, monkeypatch)


def test_fixed_parameter_after_initialization_is_refused_under_the_fmi3_name(monkeypatch):
    c = EventTriggeredControllerAdapter3(instance_name="c")
    c.enter_initialization_mode()
    c.exit_initialization_mode()
    mu_1 = _names(c)["mu_1"]
    _refused(lambda: c.set_float64([mu_1], [0.3]),
             r"parameter mu_1 is fixed: it can be set only before fmi3ExitInitializationMode", monkeypatch)


def test_pythonfmu3_drops_the_start_time(fmus):
    """fmi3EnterInitializationMode(startTime=5) reaches no Python code (docs/FMI3.md): the
    controller's time is 0 until the first fmi3DoStep, which then brings it to t + h."""
    path = fmus[CONTROLLER.model_name, 3]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
    fmu.instantiate()
    try:
        fmu.enterInitializationMode(startTime=5.0)
        fmu.exitInitializationMode()
        assert fmu.getFloat64([vr["time"]]) == [0.0]
        fmu.doStep(5.0, 0.001)
        assert fmu.getFloat64([vr["time"]]) == [5.001]
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_pythonfmu3_to_xml_flag_bug_is_why_the_build_sets_every_flag():
    """pythonfmu3 0.3.4's to_xml writes canHandleVariableCommunicationStepSize with the value of
    canSerializeFMUState (default false), though its own default is true (fmi3slave.py)."""
    from pythonfmu3 import Fmi3Slave

    class Probe(Fmi3Slave):
        def do_step(self, current_time, step_size):
            return True

    cs = Probe(instance_name="x").to_xml().find("CoSimulation")
    assert cs.get("canSerializeFMUState") == "false"
    assert cs.get("canHandleVariableCommunicationStepSize") == "false"


# ------------------------------------------------------------------ the plant as Model Exchange

class _MEPlant:
    """The Model Exchange plant under fmpy's CVode, as a host integrates it: inputs held between
    communication points (the integrator restarts at each), stopping at every time event the FMU
    announces (fmi3UpdateDiscreteStates' nextEventTime)."""

    class _NoInput:
        def apply(self, t, **kwargs):
            pass

    def __init__(self, path, parameters, rtol):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        types = {v.name: v.type for v in md.modelVariables}
        f = self.fmu = FMU3Model(guid=md.guid, unzipDirectory=extract(str(path)),
                                 modelIdentifier=md.modelExchange.modelIdentifier, instanceName="plant")
        f.instantiate()
        f.enterInitializationMode(startTime=0.0)
        for k, v in parameters.items():
            (f.setString if types[k] == "String" else f.setFloat64)([self.vr[k]], [v])
        f.exitInitializationMode()
        self.next_event = self._event_iteration()
        f.enterContinuousTimeMode()
        self.solver = CVodeSolver(set_time=f.setTime, startTime=0.0, maxStep=1e-3, relativeTolerance=rtol,
                                  nx=md.numberOfContinuousStates, nz=0, get_x=f.getContinuousStates,
                                  set_x=f.setContinuousStates, get_dx=f.getContinuousStateDerivatives,
                                  get_z=f.getEventIndicators, get_nominals=f.getNominalsOfContinuousStates,
                                  input=self._NoInput())
        self.get, self.set = f.getFloat64, f.setFloat64
        self.time, self.events = 0.0, []

    def _event_iteration(self):
        needs = True
        while needs:
            needs, _, _, _, defined, t_next = self.fmu.updateDiscreteStates()
        return t_next if defined else None

    def step(self, t, h):
        t_end = t + h
        eps = 1e-12 * max(1.0, abs(t_end))  # times closer than this are the same instant
        self.solver.reset(self.time)  # the inputs were set at t
        while True:
            if self.next_event is not None and self.next_event - self.time <= eps:
                self.time = self.next_event
                self.fmu.setTime(self.time)
                self.events.append(self.time)
                self.fmu.enterEventMode()
                self.next_event = self._event_iteration()
                self.fmu.enterContinuousTimeMode()
                self.solver.reset(self.time)
                continue
            if t_end - self.time <= eps:
                break
            target = t_end if self.next_event is None else min(t_end, self.next_event)
            _, _, self.time = self.solver.step(self.time, target)
            self.fmu.setTime(self.time)
        self.time = t_end

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def test_fmpy_simulate_model_exchange_plant_on_its_own(fmus):
    """fmpy's CVode on the Model Exchange plant: the hover trim holds exactly, and with the Table 1
    disturbances (open loop, 2 s) it follows the co-simulation plant's RK4 at 1 ms to 1e-8."""
    me = str(fmus[PLANT_ME3.model_name, 3])
    r = simulate_fmu(me, start_values=HOVER, stop_time=1.0, output_interval=0.001)
    assert np.all(r["z"] == 1.0) and np.all(r["psi"] == math.pi / 4)
    r_me = simulate_fmu(me, start_values={"tau_T": 19.6}, stop_time=2.0, output_interval=0.001,
                        relative_tolerance=1e-10)
    r_cs = simulate_fmu(str(fmus[PLANT.model_name, 3]), start_values={"tau_T": 19.6}, stop_time=2.0,
                        output_interval=0.001)
    for n in ("phi", "theta", "psi", "z", "x", "y"):
        assert np.ptp(r_cs[n]) > 0.1, n  # the disturbances move every channel
        assert np.max(np.abs(r_me[n] - r_cs[n])) < 1e-8, n


def test_model_exchange_plant_announces_the_fault_onsets_as_time_events():
    from plant_fmu.adapter_me3 import QuadrotorPlantME3

    m = QuadrotorPlantME3(instance_name="m")
    m.enter_initialization_mode()
    m.b_onset_1, m.b_onset_4, m.t_rho_2 = 0.5, 0.7, 0.25
    m.exit_initialization_mode()
    seen = []
    while (r := m.update_discrete_states()).nextEventTimeDefined:
        seen.append(r.nextEventTime)
        m.set_time(r.nextEventTime)
    assert seen == [0.25, 0.5, 0.7, 8.0, 10.0]  # the other biases start at Sect. 5's 8 s and 10 s


def test_model_exchange_plant_refuses_a_stuck_motor_without_lag(monkeypatch):
    """Without motor lag the co-simulation plant samples the mixer's command up to t_stuck at its
    sub-steps; no continuous state does that, so the Model Exchange plant refuses the pair."""
    from plant_fmu.adapter_me3 import QuadrotorPlantME3

    m = QuadrotorPlantME3(instance_name="m")
    m.enter_initialization_mode()
    m.form, m.actuation, m.tau_motor, m.t_stuck_3 = "rigid_body", "rotors", 0.0, 0.5
    _refused(m.exit_initialization_mode, r"parameter t_stuck_3 = 0\.5 s with tau_motor = 0 is not supported by the "
             r"Model Exchange plant \(valid: t_stuck_3 = 1e300, never, or tau_motor > 0", monkeypatch)


def test_model_exchange_plant_refuses_measurement_noise(monkeypatch):
    """Measurement noise is drawn at communication points (plant_fmu/sensors.py); Model Exchange
    has none, so a nonzero sd is refused, naming it; its measured outputs are the states."""
    from plant_fmu.adapter_me3 import QuadrotorPlantME3

    m = QuadrotorPlantME3(instance_name="m")
    m.enter_initialization_mode()
    m.sd_eta_dot_4 = 0.01
    _refused(m.exit_initialization_mode, r"parameter sd_eta_dot_4 = 0\.01 is not supported by the Model Exchange "
             r"plant \(valid: 0; .*use QuadrotorPlant_fmi3\.fmu\)", monkeypatch)
    m = QuadrotorPlantME3(instance_name="m2")
    m.enter_initialization_mode()
    m.exit_initialization_mode()
    assert [m.phi_m, m.psi_m, m.x_m] == [m.phi, m.psi, m.x]


def _me_loop(fmus, rtol, t_stop, plant_params=None):
    plant = _MEPlant(fmus[PLANT_ME3.model_name, 3], {"form": PLANT_FORM, **(plant_params or {})}, rtol)
    rows = gauss_seidel(None, fmus[CONTROLLER.model_name, 3], 3, t_stop=t_stop, h=0.001,
                        controller_params={"trigger": "time"}, plant=plant)
    return rows, plant.events


def _rk4_loop(fmus, t_stop, plant_params=None):
    return gauss_seidel(fmus[PLANT.model_name, 3], fmus[CONTROLLER.model_name, 3], 3, t_stop=t_stop, h=0.001,
                        plant_params=plant_params, controller_params={"trigger": "time"})


def test_closed_loop_model_exchange_plant_converges_to_the_rk4_plant(fmus):
    """1 s of the paper scenario at 1 ms, time-triggered: the Model Exchange plant under CVode in
    closed loop with the controller, against the co-simulation plant (RK4 at 1 ms). The difference
    shrinks with CVode's tolerance, so it is integration error, not another model. (Event-triggered,
    a difference this small can flip a transmission; the README gives that figure.)"""
    rk4 = _rk4_loop(fmus, 1.0)
    err = {}
    for rtol in (1e-8, 1e-10):
        rows, events = _me_loop(fmus, rtol, 1.0)
        assert events == []  # Sect. 5's onsets are at 8 s and 10 s
        err[rtol] = np.max(np.abs(rows[:, :6] - rk4[:, :6]), axis=0)  # phi theta psi [rad], z x y [m]
    assert np.all(err[1e-10] < err[1e-8] / 10)
    assert np.all(err[1e-10][:3] < 1e-5) and np.all(err[1e-10][3:] < 1e-7)


def test_model_exchange_plant_stops_at_the_fault_onsets(fmus):
    """Two bias onsets moved into the run (0.5 s on phi, 0.7 s on z): CVode stops at both (time
    events). RK4's last stage of the step that ends at an onset already sees the jump, so the
    co-simulation plant's error there is of order h: its z (a double integrator of the jump)
    approaches the Model Exchange plant's by about 10x per 10x RK4 sub-steps."""
    params = {"b_onset_1": 0.5, "b_onset_4": 0.7}
    rows, events = _me_loop(fmus, 1e-10, 1.0, params)
    assert events == [0.5, 0.7]
    dz = [np.max(np.abs(rows[:, 3] - _rk4_loop(fmus, 1.0, {**params, "n_sub": n})[:, 3])) for n in (1, 10, 100)]
    assert dz[1] < dz[0] / 5 and dz[2] < dz[1] / 5, dz


def _vehicle_open_loop(path, n_sub=1, **kwargs):
    """The physical vehicle (paper_x with the flight profile's faults, as the campaign loads it) in
    open loop for 2 s at 1 ms, inputs held between steps: roll steps at 0.45 s (the motor lag
    moves), thrust steps past 4 f_max at 1.5 s (the mixer saturates); rotor 1 sticks at 0.5 s,
    rotor 2 loses 20 % at 0.75 s, rotor 3 gets a -0.4 N bias at 1.2 s."""
    from orchestration.study.profiles import FLIGHT, plant_start_values

    sv = {**plant_start_values(FLIGHT, 0.001), "n_sub": n_sub, "tau_theta": -0.03, "tau_psi": 0.01,
          "t_stuck_1": 0.5, "t_rho_r_2": 0.75, "b_r_3": -0.4, "t_b_r_3": 1.2}
    u = np.array([(0.0, 24.5, 0.05), (0.45, 24.5, 0.05), (0.45, 24.5, 0.4), (1.5, 24.5, 0.4), (1.5, 40.0, 0.4),
                  (2.0, 40.0, 0.4)], dtype=[("time", float), ("tau_T", float), ("tau_phi", float)])
    return simulate_fmu(str(path), start_values=sv, input=u, stop_time=2.0, output_interval=0.001, **kwargs)


def test_model_exchange_plant_with_rotors_converges_to_the_rk4_plant(fmus):
    """The physical vehicle (actuation 'rotors', tau_motor = 20 ms) under fmpy's CVode (rtol 1e-10)
    against the co-simulation plant's RK4 at 1 ms. CVode stops at every onset (fmpy records the
    instant twice, before and after the event); RK4's last stage of the step ending at an onset
    already sees the jump, so its error is of order h: it shrinks about 10x with 10 sub-steps."""
    me = _vehicle_open_loop(fmus[PLANT_ME3.model_name, 3], relative_tolerance=1e-10)
    t = me["time"]
    for onset in (0.45, 0.5, 0.75, 1.2, 1.5):  # the input steps and the rotor onsets
        assert np.count_nonzero(np.abs(t - onset) < 1e-12) == 2, onset
    assert len(t) == 2001 + 5
    names = ("phi", "theta", "psi", "z", "x", "y", "s_1", "f_1", "f_2", "f_3", "f_4")
    err = {}
    for n_sub in (1, 10):
        cs = _vehicle_open_loop(fmus[PLANT.model_name, 3], n_sub)
        at = [int(np.searchsorted(t, tk, side="right")) - 1 for tk in cs["time"]]  # after each event
        err[n_sub] = {n: np.max(np.abs(me[n][at] - cs[n])) for n in names if n != "s_1"}
        # at 1.5 s fmpy records the co-simulation outputs before it sets the new thrust input
        assert np.array_equal(me["mixer_saturated"][at], (cs["time"] >= 1.5) * 1.0)
        assert np.array_equal(cs["mixer_saturated"], (cs["time"] > 1.5) * 1.0)
    assert np.ptp(me["s_1"]) > 0.05 and np.all(me["s_1"][t >= 0.5] == me["s_1"][np.searchsorted(t, 0.5)])  # stuck
    for n in ("phi", "theta", "z", "x", "y", "f_1"):  # psi and f_2..f_4: below RK4's own error
        assert np.ptp(cs[n]) > 0.05, n
        assert err[10][n] < err[1][n] / 5, (n, err)
    assert max(err[1][n] for n in ("phi", "theta", "psi")) < 2e-4  # rad
    assert max(err[1][n] for n in ("z", "x", "y")) < 5e-4  # m
    assert max(err[1][n] for n in ("f_1", "f_2", "f_3", "f_4")) < 1e-4  # N


@pytest.mark.parametrize("fmi2_cls, fmi3_cls", [
    (QuadrotorPlantAdapter, QuadrotorPlantAdapter3), (EventTriggeredControllerAdapter, EventTriggeredControllerAdapter3)])
def test_fmi3_adapter_runs_the_fmi2_adapters_own_code(fmi2_cls, fmi3_cls):
    """Every method and computed output the FMI 2.0 adapter defines (but __init__) is the FMI 3.0
    adapter's too: the same function object under FmiGuard's and Fmi3Guard's wrappers."""
    import inspect

    own = [n for n, v in vars(fmi2_cls).items() if not n.startswith("__") and (isinstance(v, property) or (
        callable(v) and inspect.unwrap(v).__qualname__.startswith(fmi2_cls.__name__ + ".")))]
    assert len(own) > 10
    for n in own:
        a, b = vars(fmi2_cls)[n], getattr(fmi3_cls, n)
        if isinstance(a, property):
            assert b is a, n
        else:
            assert inspect.unwrap(b) is inspect.unwrap(a), n
    assert fmi3_cls.VARIABLES is fmi2_cls.VARIABLES


def test_libcosim_does_not_load_an_fmi3_fmu(fmus):
    """docs/FMI3.md: libcosimpy 0.0.6 adds and steps the FMI 2.0 plant, but adding the FMI 3.0
    plant ends the process with SIGSEGV. Pinned so that a libcosim that reads FMI 3.0 is noticed."""
    code = """
        import sys
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimSlave import CosimLocalSlave
        log_output_level(CosimLogLevel.ERROR)
        ex = CosimExecution.from_step_size(step_size=1000000)
        index = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=sys.argv[1], instance_name="p"))
        print("added", index, "stepped", ex.step(), flush=True)
    """
    runs = {fmi: subprocess.run([sys.executable, "-c", textwrap.dedent(code), str(fmus[PLANT.model_name, fmi])],
                                capture_output=True, text=True, timeout=120) for fmi in (2, 3)}
    assert runs[2].returncode == 0 and "added 0 stepped True" in runs[2].stdout, runs[2].stderr[-500:]
    assert runs[3].returncode == -11 and "added" not in runs[3].stdout
