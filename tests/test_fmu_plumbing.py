"""Generic FMU plumbing: build/validate, units, private imports, errors, staleness.

Uses toy adapter packages written into tmp dirs, so it does not depend on the
quadrotor code. Both toy packages are called `toypkg` on purpose (isolation).
"""
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from orchestration.fmi.fmubuild import build_fmu, is_stale, validate
from orchestration.fmi.fmuinstance import FmuError, FmuInstance

FMU_COMMON = Path(__file__).resolve().parents[1] / "fmu_common"

ADAPTER = '''
from pythonfmu import Fmi2Slave
from fmu_common import Var, register_variables
from . import core


class ToyAdapter(Fmi2Slave):
    VARIABLES = [
        Var("k", "parameter", "fixed", "1", "extra gain", start=1.0),
        Var("mode", "parameter", "fixed", None, "0 ok, 1 raise in init, 2 do_step False",
            start=0, type="Integer"),
        Var("u", "input", "continuous", "N", "input force", start=0.0),
        Var("y", "output", "continuous", "N", "GAIN*k*u (direct feedthrough)",
            depends_on=("u",)),
        Var("pos.x", "output", "continuous", "m", "integral of u (state)"),
    ]

    def __init__(self, **kw):
        super().__init__(**kw)
        self.dirty = True
        register_variables(self, self.VARIABLES, on_input_set=self._mark_dirty)

    # Lazy feedthrough, as the controller adapter does it.
    def _mark_dirty(self, name):
        self.dirty = True

    def __getattribute__(self, name):
        if name == "y" and object.__getattribute__(self, "dirty"):
            self.dirty = False
            self.y = core.GAIN * self.k * self.u
        return object.__getattribute__(self, name)

    def exit_initialization_mode(self):
        if self.mode == 1:
            raise ValueError("rho_1 = 1.5 outside (0, 1]")

    def do_step(self, t, dt):
        if self.mode == 2:
            return False
        self.pos_x += self.u * dt
        return True
'''


def make_pkg(root: Path, gain: float) -> Path:
    pkg = root / "toypkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "core.py").write_text(f"GAIN = {gain!r}\n")
    (pkg / "adapter.py").write_text(textwrap.dedent(ADAPTER))
    return pkg


def build(pkg: Path, name: str, dest: Path) -> Path:
    return build_fmu(model_name=name, adapter="toypkg.adapter:ToyAdapter",
                     packages=[pkg, FMU_COMMON], dest_dir=dest, description=f"toy {name}",
                     default_experiment=(0.0, 1.0, 0.01))


@pytest.fixture(scope="module")
def toys(tmp_path_factory):
    root = tmp_path_factory.mktemp("toys")
    pkg_a, pkg_b = make_pkg(root / "a", 2.0), make_pkg(root / "b", 3.0)
    return {"A": (pkg_a, build(pkg_a, "ToyA", root / "out")),
            "B": (pkg_b, build(pkg_b, "ToyB", root / "out"))}


def run_instance(fmu, name, u=1.0, k=1.0, mode=0, steps=10):
    with FmuInstance(fmu, name) as inst:
        inst.instantiate()
        inst.setup(0.0)
        inst.set_parameters({"k": k, "mode": mode})
        inst.enter_init()
        inst.exit_init()
        inst.set(["u"], [u])
        for i in range(steps):
            inst.do_step(i * 0.1, 0.1)
        return inst.get(["y", "pos.x"])


def test_build_and_validate(toys):
    for _, fmu in toys.values():
        assert fmu.is_file()
        assert validate(fmu) == []
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
        assert "resources/source_hash.txt" in names
        assert "resources/toypkg/core.py" in names and "resources/fmu_common/variables.py" in names
        assert not any("__pycache__" in n for n in names)


def test_plain_pythonfmu_build_is_rejected(tmp_path):
    # The fact that motivates the post-processing: pythonfmu's own XML fails validation.
    from pythonfmu import FmuBuilder
    script = tmp_path / "RawToy.py"
    script.write_text(textwrap.dedent('''
        from pythonfmu import Fmi2Slave, Fmi2Causality, Real
        class RawToy(Fmi2Slave):
            def __init__(self, **kw):
                super().__init__(**kw)
                self.y = 0.0
                self.register_variable(Real("y", causality=Fmi2Causality.output))
            def do_step(self, t, dt):
                return True
    '''))
    try:
        fmu = FmuBuilder.build_FMU(script, dest=tmp_path)
    finally:
        sys.modules.pop("RawToy", None)
        if str(tmp_path) in sys.path:
            sys.path.remove(str(tmp_path))
    assert any("InitialUnknowns" in p for p in validate(fmu))


def test_model_description_units_structure(toys):
    md = read_model_description(str(toys["A"][1]))
    units = {u.name: u for u in md.unitDefinitions}
    assert set(units) == {"1", "N", "m"}
    assert (units["N"].baseUnit.kg, units["N"].baseUnit.m, units["N"].baseUnit.s) == (1, 1, -2)
    v = {x.name: x for x in md.modelVariables}
    assert v["u"].unit == "N" and v["pos.x"].unit == "m" and v["k"].unit == "1"
    assert v["pos.x"].description == "integral of u (state)"
    deps = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    assert deps == {"y": ["u"], "pos.x": []}
    assert {x.variable.name for x in md.initialUnknowns} == {"y", "pos.x"}
    de = md.defaultExperiment  # fmpy keeps these as strings
    assert tuple(map(float, (de.startTime, de.stopTime, de.stepSize))) == (0.0, 1.0, 0.01)
    cs = md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize is True
    assert cs.canBeInstantiatedOnlyOncePerProcess is False
    assert cs.canGetAndSetFMUstate is False
    assert "PythonFMU" in md.generationTool and "fmubuild" in md.generationTool


def test_private_import_isolation(toys, tmp_path, monkeypatch):
    # A third, host-importable `toypkg` with yet another gain, imported before the FMUs load.
    host = make_pkg(tmp_path / "host", 100.0)
    monkeypatch.syspath_prepend(str(host.parent))
    for m in [m for m in sys.modules if m.partition(".")[0] == "toypkg"]:
        monkeypatch.delitem(sys.modules, m)
    import toypkg.core
    path_before = list(sys.path)

    # Interleave live instances of both FMUs in one process.
    insts = []
    try:
        for key in "AB":
            for j in range(2):
                inst = FmuInstance(toys[key][1], f"iso{key}{j}")
                inst.instantiate()
                inst.setup(0.0)
                inst.enter_init()
                inst.exit_init()
                inst.set(["u"], [1.0 + j])
                inst.do_step(0.0, 0.5)
                insts.append((key, j, inst))
        got = {(key, j): inst.get(["y", "pos.x"]) for key, j, inst in insts}
    finally:
        for *_, inst in insts:
            inst.close()
    assert got[("A", 0)] == [2.0, 0.5] and got[("A", 1)] == [4.0, 1.0]
    assert got[("B", 0)] == [3.0, 0.5] and got[("B", 1)] == [6.0, 1.0]
    # The host is untouched: its own toypkg, no FMU shim, no resources dirs on sys.path.
    assert sys.modules["toypkg.core"] is toypkg.core and toypkg.core.GAIN == 100.0
    assert "ToyA" not in sys.modules and "ToyB" not in sys.modules
    assert sys.path == path_before
    # And sequential re-runs (fresh unzip dir each time) still work.
    assert run_instance(toys["A"][1], "seq1", u=2.0) == pytest.approx([4.0, 2.0])
    assert run_instance(toys["B"][1], "seq2", u=2.0, k=0.5) == pytest.approx([3.0, 2.0])


def test_fmu_error_carries_slave_message(toys):
    with pytest.raises(FmuError) as ei:
        run_instance(toys["A"][1], "badinit", mode=1)
    e = ei.value
    assert e.function == "fmi2ExitInitializationMode" and e.time == 0.0 and e.status == 4
    text = str(e)
    assert "badinit" in text and "fmi2ExitInitializationMode" in text and "t=0" in text
    assert "rho_1 = 1.5 outside (0, 1]" in text and "ValueError" in text
    assert "ctypes" not in text and "Traceback" not in text


def test_do_step_false_is_discard(toys):
    with pytest.raises(FmuError) as ei:
        run_instance(toys["A"][1], "discard", mode=2)
    assert ei.value.function == "fmi2DoStep" and ei.value.status == 2


def test_unknown_name_lists_close_matches(toys):
    with FmuInstance(toys["A"][1], "names") as inst:
        with pytest.raises(KeyError, match="pos.x"):
            inst.vr("pos_x")
        with pytest.raises(KeyError, match="no variable"):
            inst.get(["nothing_like_it_at_all"])


def test_is_stale_after_edit(toys):
    pkg, fmu = toys["B"]
    assert not is_stale(fmu, [pkg, FMU_COMMON])
    core = pkg / "core.py"
    original = core.read_text()
    try:
        core.write_text(original + "# edited\n")
        assert is_stale(fmu, [pkg, FMU_COMMON])
    finally:
        core.write_text(original)
    assert not is_stale(fmu, [pkg, FMU_COMMON])
    assert is_stale(fmu.with_name("missing.fmu"), [pkg, FMU_COMMON])


def test_a_build_that_fails_midway_leaves_the_old_fmu_and_no_temporary_file(toys, tmp_path):
    """The post-processing writes under a private temporary name and renames when complete: a
    build interrupted there (here: its transform raises, as a Ctrl-C would) leaves the FMU under
    the final name as it was, and nothing else. Before, pythonfmu wrote the raw FMU to the final
    name and the rewrite used a fixed X.fmu.tmp: an interrupted build left an unreadable or
    unprocessed FMU there, and two builds at once read each other's half-written .tmp."""
    from orchestration.fmi.fmubuild import rewrite_zip
    _, fmu = toys["B"]
    dest = tmp_path / "B.fmu"
    dest.write_bytes(fmu.read_bytes())
    before = dest.read_bytes()

    def interrupted(xml: bytes) -> bytes:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rewrite_zip(fmu, dest, interrupted, extra={})
    assert dest.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["B.fmu"]
    rewrite_zip(fmu, dest, lambda xml: xml, extra={"x.txt": "1\n"})
    assert zipfile.ZipFile(dest).read("x.txt") == b"1\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["B.fmu"]


# --------------------------------------------------------------------------------------------
# What pythonfmu 0.7's C++ layer does with an exception, and how fmu_common.errors.FmiGuard
# keeps the host alive (read in PySlaveInstance.cpp: handle_py_exception -> cleanPyObject()
# releases pClass_, pInstance_ and pMessages_ once more than pythonfmu took).

GUARDED_ADAPTER = '''
from pythonfmu import Fmi2Slave
from fmu_common import Var, register_variables
from fmu_common.errors import FmiGuard
from fmu_common.variables import FastRealAccess


class GuardedToy(FmiGuard, FastRealAccess, Fmi2Slave):
    VARIABLES = [
        Var("mode", "parameter", "fixed", None, "0 ok, 1 raise in init", start=0, type="Integer"),
        Var("u", "input", "continuous", "N", "input force", start=0.0),
        Var("x", "output", "continuous", "m", "integral of u"),
    ]

    def __init__(self, **kw):
        super().__init__(**kw)
        register_variables(self, self.VARIABLES)

    def exit_initialization_mode(self):
        if self.mode == 1:
            raise ValueError("mode = 1 is refused")

    def do_step(self, t, dt):
        self.x += self.u * dt
        return True
'''


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    root = tmp_path_factory.mktemp("guarded")
    pkg = root / "guardpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "adapter.py").write_text(textwrap.dedent(GUARDED_ADAPTER))
    return build_fmu(model_name="GuardedToy", adapter="guardpkg.adapter:GuardedToy",
                     packages=[pkg, FMU_COMMON], dest_dir=root / "out", description="guarded toy")


def _raw_instance(fmu, name):
    """A plain fmpy FMU2Slave (logging on) and the slave object it runs, found by instance name."""
    import gc

    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    from orchestration.fmi.fmuinstance import pythonfmu_host_hygiene

    md = read_model_description(str(fmu))
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    with pythonfmu_host_hygiene([md.coSimulation.modelIdentifier]):
        f.instantiate(loggingOn=True)
    slave = next(o for o in gc.get_objects()
                 if getattr(o, "instance_name", None) == name and hasattr(o, "log_queue"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return f, slave, vr


def _counts(objs):
    import gc
    gc.collect()
    return [sys.getrefcount(o) for o in objs]


def test_pythonfmu_releases_once_more_per_exception(toys):
    """The C++ behaviour FmiGuard compensates: an unguarded slave that raises loses one
    reference of its class, itself and its log queue (given back here by hand, or this test
    process would crash later)."""
    import ctypes

    from fmpy.fmi1 import FMICallException
    f, slave, vr = _raw_instance(toys["A"][1], "unguarded")
    objs = (type(slave), slave, slave.log_queue)
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setInteger([vr["mode"]], [1])
    before = _counts(objs)
    with pytest.raises(FMICallException) as info:
        f.exitInitializationMode()
    after = _counts(objs)
    for o in objs:  # repair before anything else can free them
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(o))
    assert info.value.status == 4
    assert after == [n - 1 for n in before]


def test_guarded_refusal_is_fatal_balanced_and_survives_the_host_going_on(guarded, monkeypatch):
    """With FmiGuard: fmi2Fatal, no reference lost; the instance still answers (a careless
    host), and fmi2FreeInstance then releases exactly pythonfmu's own reference of each."""
    import logging

    from fmpy.fmi1 import FMICallException

    from fmu_common.errors import REFUSAL_LOGGER
    # pytest's log capture keeps references of its own (without it the counts balance too)
    monkeypatch.setattr(logging.getLogger(REFUSAL_LOGGER), "disabled", True)
    f, slave, vr = _raw_instance(guarded, "guarded")
    objs = (type(slave), slave, slave.log_queue)
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setInteger([vr["mode"]], [1])
    before = _counts(objs)
    with pytest.raises(FMICallException) as info:
        f.exitInitializationMode()
    assert info.value.status == 4
    assert _counts(objs) == before
    for call in (lambda: f.getReal([99999]), lambda: f.doStep(0.0, 0.1), lambda: f.setReal([vr["u"]], [float("nan")])):
        with pytest.raises(FMICallException) as info:
            call()
        assert info.value.status == 4
    assert _counts(objs) == before
    f.terminate()
    f.freeInstance()
    assert _counts(objs) == [n - 1 for n in before]


def test_guarded_refusal_reaches_fmu_instance_with_its_reason(guarded):
    with FmuInstance(guarded, "guarded_msg") as inst:
        inst.instantiate()
        inst.setup(0.0)
        inst.set_parameters({"mode": 1})
        inst.enter_init()
        with pytest.raises(FmuError) as info:
            inst.exit_init()
    e = info.value
    assert e.status == 4 and e.fmu_message == "ValueError: mode = 1 is refused"
    assert str(e).endswith("(status fatal): ValueError: mode = 1 is refused")


# --------------------------------------------------------------------------------------------
# fmi2Reset (FmuInstance.reset, for master.InstancePool) and the Integer/Boolean getter lists

def _started(inst, mode=0):
    inst.setup(0.0)
    inst.enter_init()
    inst.set_parameters({"mode": mode})
    inst.exit_init()


def test_reset_gives_back_an_instance_at_its_start_values(guarded):
    with FmuInstance(guarded, "reset_toy") as inst:
        inst.instantiate()
        _started(inst)
        inst.set(["u"], [2.0])
        for i in range(10):
            inst.do_step(i * 0.1, 0.1)
        assert inst.get(["x"]) == [pytest.approx(2.0)]
        inst.reset()
        assert inst.time is None and inst.messages == []
        _started(inst)
        assert inst.get(["x", "u"]) == [0.0, 0.0]  # the start values, not those of the last run
        inst.set(["u"], [1.0])
        inst.do_step(0.0, 0.1)
        assert inst.get(["x"]) == [pytest.approx(0.1)]


def test_reset_after_a_fatal_refusal_is_refused(guarded):
    with FmuInstance(guarded, "reset_fatal") as inst:
        inst.instantiate()
        with pytest.raises(FmuError):
            _started(inst, mode=1)
        with pytest.raises(ValueError, match="'reset_fatal' is fatal: it cannot be reset"):
            inst.reset()


def test_integer_getter_list_is_kept_and_a_wrong_reference_still_refused(guarded):
    md = read_model_description(str(guarded))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    with FmuInstance(guarded, "typed_toy") as inst:
        inst.instantiate()
        _started(inst)
        for _ in range(2):  # the second call takes the list checked by the first
            assert inst._call("fmi2GetInteger", inst._fmu.getInteger, [vr["mode"]]) == [0]
        with pytest.raises(FmuError) as info:
            inst._call("fmi2GetInteger", inst._fmu.getInteger, [vr["mode"], vr["u"]])
    assert info.value.status == 4
    assert "valueReference" in info.value.fmu_message and "'u', of type Real, not Integer" in info.value.fmu_message


def test_minimal_pythonfmu_fmu_of_the_bench_runs_both_call_paths(tmp_path):
    from orchestration.bench import build_minimal, minimal_pattern

    fmu = build_minimal(tmp_path)
    assert validate(fmu) == []
    for via in ("ctypes", "fmpy"):
        assert minimal_pattern(str(fmu), 20, 0.001, via=via) > 0.0
