"""Reuse of the FMUs in one process with plain fmpy (orchestration/fmi/reuse.py, the fmubuild shim).

Before the fmubuild-3 shim, measured on this machine with the same counts as below: the second
plain fmpy.simulate_fmu call of either FMU died with SIGSEGV, and instantiate/free cycles grew
RSS by 333 MB (controller) and 228 MB (plant) per 1000 and sys.path by one entry per cycle.
"""
from __future__ import annotations

import gc
import sys
import textwrap
from pathlib import Path

import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave

from orchestration.fmi import fmubuild
from orchestration.fmi.build import SPECS, fmu_path
from orchestration.fmi.reuse import format_results, measure, measure_reuse

pytestmark = pytest.mark.fmu

FMU_COMMON = Path(__file__).resolve().parents[1] / "fmu_common"
CALLS, CYCLES = 100, 200
# MB per 1000 runs. The full benchmark (1000 calls, 2000 cycles) must stay under 10; at these
# counts the slope still carries part of the allocator's warm-up (measured 4 to 7 here), and
# before the fix it was 228 to 333 or a crash.
RSS_BOUND_SMALL = 20.0


@pytest.fixture(scope="module")
def reuse_results(fmu_dir):
    return measure_reuse([fmu_path(s, fmu_dir) for s in SPECS], calls=CALLS, cycles=CYCLES, timeout=600)


def test_plain_fmpy_reuse_does_not_crash_or_grow(reuse_results):
    table = format_results(reuse_results)
    assert {(r.fmu, r.kind) for r in reuse_results} == {(s.model_name, k) for s in SPECS
                                                          for k in ("simulate_fmu", "cycle")}
    for r in reuse_results:
        assert r.outcome == "ok", f"{r.fmu} {r.kind}: {r.outcome}\n{table}"
        assert r.completed == r.runs
        assert r.rss_per_1000 < RSS_BOUND_SMALL, table
        assert r.sys_path_growth == 0 and r.sys_modules_growth == 0, table
        assert r.binaries_mapped in (0, None), table  # fmpy unloads every copy it loaded
        assert r.folders_left == 0, table  # ... and deletes every folder it extracted


def test_a_crash_is_reported_not_raised(tmp_path):
    """The measuring process dying is an outcome: an FMU whose slave kills the process."""
    fmu = _toy_fmu(tmp_path, "ToyCrash", gain=1.0, init_body="import os; os.abort()")
    r = measure(fmu, "cycle", 12)
    assert r.outcome == "signal SIGABRT" and r.completed == 0 and r.rss_per_1000 is None


def _toy_fmu(root: Path, name: str, gain: float, init_body: str = "pass") -> Path:
    pkg = root / f"src_{name}_{gain}" / "toyreuse"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "core.py").write_text(f"GAIN = {gain!r}\n")
    (pkg / "adapter.py").write_text(textwrap.dedent(f'''
        from pythonfmu import Fmi2Slave
        from fmu_common import Var, register_variables
        from . import core


        class ToyAdapter(Fmi2Slave):
            VARIABLES = [
                Var("u", "input", "continuous", "1", "input", start=0.0),
                Var("y", "output", "continuous", "1", "GAIN*u", depends_on=("u",)),
            ]

            def __init__(self, **kw):
                super().__init__(**kw)
                register_variables(self, self.VARIABLES)

            def exit_initialization_mode(self):
                {init_body}

            def do_step(self, t, dt):
                self.y = core.GAIN * self.u
                return True
    '''))
    return fmubuild.build_fmu(model_name=name, adapter="toyreuse.adapter:ToyAdapter",
                              packages=[pkg, FMU_COMMON], dest_dir=root / f"out_{gain}")


def _step_once(unzipdir, md, u: float, name: str) -> float:
    s = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate()
    try:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        s.setReal([vr["u"]], [u])
        s.doStep(0.0, 0.1)
        return s.getReal([vr["y"]])[0]
    finally:
        s.terminate()
        s.freeInstance()


def _live_shim_namespaces(model: str) -> list:
    gc.collect()
    return [o for o in gc.get_objects()
            if type(o) is dict and o.get("__name__") == model and "_after_find_class" in o]


def test_plain_instantiation_leaves_the_host_as_it_was(fmu_dir):
    """No FmuInstance, no hygiene: the shim itself leaves sys.path and sys.modules as they were,
    and no copy of its module outlives fmi2Instantiate (the reference pythonfmu drops is given
    back exactly: one short and the namespace would be freed under live functions, one too many
    and every instantiation would keep one alive)."""
    path = fmu_path(SPECS[0], fmu_dir)
    md = read_model_description(str(path))
    model = md.coSimulation.modelIdentifier
    path_before, modules_before = list(sys.path), set(sys.modules)
    unzipdir = extract(str(path))
    for i in range(5):
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=model, instanceName=f"host{i}")
        s.instantiate()
        assert sys.path == path_before and model not in sys.modules
        assert _live_shim_namespaces(model) == []
        s.freeInstance()
    # two plain simulate_fmu calls of the packed FMU (this was the segfault)
    for _ in range(2):
        assert len(simulate_fmu(str(path), stop_time=0.01, output_interval=0.001)) == 11
    assert sys.path == path_before
    assert set(sys.modules) - modules_before <= {fmubuild._REGISTRY}


def test_builds_with_the_same_name_never_share_modules(tmp_path):
    """The shared import is keyed by the source hash: a rebuilt FMU with other sources, under
    the same model name and in the same process, runs its own code."""
    results = {}
    for gain in (2.0, 3.0):
        fmu = _toy_fmu(tmp_path, "ToyReuse", gain)
        md = read_model_description(str(fmu))
        for k in range(2):  # two copies of the same build: both run it
            results[gain, k] = _step_once(extract(str(fmu)), md, 1.5, f"same_name_{gain}_{k}")
    assert results == {(2.0, 0): 3.0, (2.0, 1): 3.0, (3.0, 0): 4.5, (3.0, 1): 4.5}
    keys = [k for k in sys.modules[fmubuild._REGISTRY].entries if k[0] == "ToyReuse"]
    assert len(keys) == 2 and keys[0][1] != keys[1][1]


# fmpy's SSP master and libcosim, each run twice in one process with no pythonfmu_host_hygiene
# around them (orchestration.interop.ssp still wraps its runs in it; here it is a no-op).
SSP_TWICE = """
import sys
from contextlib import nullcontext
import orchestration.interop.ssp as ssp
ssp.pythonfmu_host_hygiene = lambda ids: nullcontext()
path = ssp.export_ssp(sys.argv[2], fmu_dir=sys.argv[1], t_stop=0.05, build_missing=False)
path0 = list(sys.path)
rows = [len(ssp.run_fmpy_ssp(path, t_stop=0.05, h=0.001)) for _ in range(2)]
rows += [len(ssp.run_libcosim_ssp(path, t_stop=0.05, h=0.001)) for _ in range(2)]
print("rows", rows, "sys.path unchanged", sys.path == path0)
"""


def test_ssp_masters_twice_in_one_process_without_hygiene(fmu_dir, tmp_path):
    import subprocess
    proc = subprocess.run([sys.executable, "-c", SSP_TWICE, str(fmu_dir), str(tmp_path / "loop.ssp")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "rows [50, 50, 51, 51] sys.path unchanged True" in proc.stdout


EXIT_WITH_LIVE_INSTANCE = """
import ctypes, os, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="left_alive")
s.instantiate()
registry = next(m for k, m in sys.modules.items() if k.startswith("_fmubuild_bundles_"))
paths = sorted(registry.exit_guard_paths)
loaded = [bool(ctypes.CDLL(p, mode=os.RTLD_NOLOAD | os.RTLD_NOW)) for p in paths]
print("guarded", len(paths), "loaded", loaded)
"""


def test_exit_with_a_live_instance_releases_the_py_state_first(fmu_dir):
    """pythonfmu 0.7's PyState is freed by a C++ static destructor and then written to by the
    library's destructor when a process exits with the library loaded (valgrind: invalid read in
    finalizePythonInterpreter, 8 bytes inside a freed block of 128). The shim registers the
    binary of every instance for release at interpreter exit (before the C destructors); this is
    the registration. The run under valgrind, before and after, is in the README."""
    import subprocess
    path = fmu_path(SPECS[0], fmu_dir)
    proc = subprocess.run([sys.executable, "-c", EXIT_WITH_LIVE_INSTANCE, str(path)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "guarded 1 loaded [True]" in proc.stdout, proc.stdout
