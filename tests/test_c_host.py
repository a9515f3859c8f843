"""The controller FMU run from C, outside any Python process (the way Simulink loads an FMU).

tests/c_host/fmu_host.c is a plain FMI 2.0 host. What a pythonfmu 0.7.0 FMU needs from such a
host (measured here, Linux):

* The Python C-API symbols: binaries/linux64/<model>.so has no NEEDED libpython (it has ~45
  undefined Py* symbols), so dlopen() of the FMU alone fails with "undefined symbol:
  _Py_NoneStruct". The host must put libpython3.X.so in the global scope first: dlopen() it with
  RTLD_GLOBAL, LD_PRELOAD it, or link the host with `python3-config --ldflags --embed`
  (plus -Wl,--no-as-needed, else the linker drops it: the host calls no Py* itself).
* PYTHONHOME = sys.base_prefix (the interpreter the venv was made from). Without it the embedded
  interpreter (pythonfmu calls Py_Initialize with no program name) finds "python3" on PATH and
  takes its stdlib: on this machine /usr/bin/python3, Debian's, which fails with
  "No module named 'math'". A venv is no PYTHONHOME (it has no stdlib: fatal error).
* PYTHONPATH = the venv's site-packages, for numpy (the FMU bundles only its own code).
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from fmpy import extract, read_model_description

from orchestration.fmi.fmuinstance import FmuInstance

pytestmark = [pytest.mark.fmu,
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the C host is Linux-only")]

HOST_SOURCE = Path(__file__).resolve().parent / "c_host" / "fmu_host.c"
N_STEPS = 300
H = 0.001
# Hover-like measurement: the Sect. 5 initial state (0, 0, pi/4, 1, 1, 0) at rest.
INPUTS = {"phi": 0.0, "theta": 0.0, "psi": math.pi / 4, "z": 1.0, "x": 1.0, "y": 0.0,
          **{f"{c}_dot": 0.0 for c in ("phi", "theta", "psi", "z", "x", "y")}}
OUTPUTS = ("tau_T", "tau_phi", "tau_theta", "tau_psi", "u_a_4", "u_a_5", "u_a_6",
           "phi_d", "theta_d", "v1_4")


def libpython_path() -> Path | None:
    """The shared libpython of the running interpreter (None for a static build)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    libdir = Path(sysconfig.get_config_var("LIBDIR"))
    path = libdir / sysconfig.get_config_var("INSTSONAME")
    return path if path.is_file() else None


def host_environment(*, preload: Path | None = None) -> dict[str, str]:
    """What the embedded interpreter needs, computed from the running one."""
    env = {
        "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
        "PYTHONHOME": sys.base_prefix if sys.base_prefix == sys.base_exec_prefix
        else f"{sys.base_prefix}{os.pathsep}{sys.base_exec_prefix}",
        "PYTHONPATH": os.pathsep.join(dict.fromkeys([sysconfig.get_paths()["purelib"],
                                                     sysconfig.get_paths()["platlib"]])),
        "PYTHONNOUSERSITE": "1",
    }
    if preload is not None:
        env["LD_PRELOAD"] = str(preload)
    return env


@pytest.fixture(scope="module")
def c_host(fmu_dir, tmp_path_factory):
    """Compiled host, unzipped controller FMU and its value references (by name)."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no C compiler (cc, gcc or clang) on PATH")
    lib = libpython_path()
    if lib is None:
        pytest.skip("this interpreter has no shared libpython (built without --enable-shared)")
    import fmpy
    include = Path(fmpy.__file__).parent / "c-code"
    assert (include / "fmi2FunctionTypes.h").is_file()
    work = tmp_path_factory.mktemp("c_host")
    exe = work / "fmu_host"
    subprocess.run([cc, "-std=c99", "-O1", "-Wall", "-Wextra", f"-I{include}", str(HOST_SOURCE),
                    "-o", str(exe), "-ldl"], check=True, capture_output=True, text=True)
    fmu = fmu_dir / "EventTriggeredController.fmu"
    md = read_model_description(str(fmu))
    unzipdir = Path(extract(str(fmu), unzipdir=str(work / "controller")))
    variables = {v.name: v for v in md.modelVariables}
    for name in (*INPUTS, *OUTPUTS):
        assert variables[name].type == "Real", name
    assert variables["internal_reference"].type == "Boolean"
    return {
        "exe": exe, "fmu": fmu, "libpython": lib, "guid": md.guid,
        "so": unzipdir / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so",
        "resources": (unzipdir / "resources").as_uri(),
        "vr": {n: v.valueReference for n, v in variables.items()},
    }


def host_command(h, libpython: str) -> list[str]:
    vr = h["vr"]
    cmd = [str(h["exe"]), str(h["so"]), h["guid"], h["resources"], libpython,
           str(vr["internal_reference"]), str(N_STEPS), repr(H)]
    for name, value in INPUTS.items():
        cmd += ["-i", str(vr[name]), repr(value)]
    for name in OUTPUTS:
        cmd += ["-o", str(vr[name])]
    return cmd


def parse_host_output(stdout: str) -> list[tuple[float, list[float]]]:
    lines = stdout.splitlines()
    assert lines and lines[-1] == "DONE", stdout[-2000:]
    rows = []
    for k, line in enumerate(lines[:-1]):
        tag, step, t, *values = line.split()
        assert tag == "OUT" and int(step) == k and len(values) == len(OUTPUTS)
        rows.append((float(t), [float(v) for v in values]))
    assert len(rows) == N_STEPS
    return rows


def run_in_process(fmu, parameters: dict) -> list[tuple[float, list[float]]]:
    """The host's call sequence and inputs on `fmu`, in this process through fmpy, with
    `parameters` set in initialization mode."""
    rows = []
    with FmuInstance(fmu, instance_name="c_host_reference") as inst:
        inst.instantiate()
        inst.setup(0.0, N_STEPS * H)
        inst.set_parameters(parameters)
        inst.enter_init()
        inst.set(list(INPUTS), list(INPUTS.values()))
        inst.exit_init()
        for k in range(N_STEPS):
            t = k * H
            inst.set(list(INPUTS), list(INPUTS.values()))
            rows.append((t, inst.get(OUTPUTS)))
            inst.do_step(t, H)
        inst.terminate()
    return rows


@pytest.fixture(scope="module")
def in_process(c_host):
    """The same controller, same call sequence and inputs, in this process through fmpy."""
    return run_in_process(c_host["fmu"], {"internal_reference": True})


def run_host(h, libpython: Path) -> list[tuple[float, list[float]]]:
    proc = subprocess.run(host_command(h, str(libpython)), env=host_environment(), capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return parse_host_output(proc.stdout)


@pytest.mark.parametrize("mode", ["dlopen", "ld_preload"])
def test_c_host_matches_fmpy(c_host, in_process, mode):
    lib = c_host["libpython"]
    if mode == "dlopen":   # the host dlopen()s libpython with RTLD_GLOBAL before the FMU
        cmd, env = host_command(c_host, str(lib)), host_environment()
    else:                  # the host knows nothing of Python; the loader preloads libpython
        cmd, env = host_command(c_host, "-"), host_environment(preload=lib)
    env["PYTHONVERBOSE"] = "1"  # to check where numpy and the stdlib were imported from
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-3000:]
    # the embedded interpreter used this interpreter's stdlib and this venv's numpy
    purelib = sysconfig.get_paths()["purelib"]
    assert f"code object from '{os.path.join(purelib, 'numpy', '__pycache__', '__init__.')}" in proc.stderr
    stdlib = sysconfig.get_paths(vars={"installed_base": sys.base_prefix, "base": sys.base_prefix})["stdlib"]
    assert f"code object from '{os.path.join(stdlib, 'encodings', '__pycache__', '__init__.')}" in proc.stderr

    rows = parse_host_output(proc.stdout)
    # bit-identical: the host prints %.17g, which reads back as the same double, and both
    # compute t_k = k*h
    assert [t for t, _ in rows] == [t for t, _ in in_process]
    for k, ((_, got), (_, ref)) in enumerate(zip(rows, in_process)):
        assert got == ref, (k, [n for n, a, b in zip(OUTPUTS, got, ref) if a != b])
    # the run did something: positive finite thrust, and with constant measurements the z error
    # v1_4 changes only because internal_reference = true makes z_d(t) move inside the FMU
    tau_T = [r[OUTPUTS.index("tau_T")] for _, r in rows]
    assert all(math.isfinite(v) and v > 0 for v in tau_T)
    v1_4 = [r[OUTPUTS.index("v1_4")] for _, r in rows]
    assert max(v1_4) - min(v1_4) > 1e-6


def test_fmu_binary_needs_libpython_from_the_host(c_host):
    """Without libpython in the global scope the FMU's .so cannot even be loaded."""
    proc = subprocess.run(host_command(c_host, "-"), env=host_environment(), capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 3
    assert "undefined symbol: _Py" in proc.stderr or "undefined symbol: Py" in proc.stderr


def test_c_host_runs_a_profile_without_its_ssv(c_host, in_process, tmp_path):
    """EventTriggeredController_flight.fmu (`quadfmu build --profile flight`) in the C host, which
    sets nothing but internal_reference: its outputs are bit-identical to the plain controller's
    in this process with flight.ssv's 116 values set, and differ from the plain controller's own
    defaults (the paper's gains)."""
    from controller_fmu import profiles
    from orchestration.fmi.build import build

    fmu = build(tmp_path, profiles=["flight"])["EventTriggeredController_flight"]
    md = read_model_description(str(fmu))
    unzipdir = Path(extract(str(fmu), unzipdir=str(tmp_path / "profiled")))
    variables = {v.name: v.valueReference for v in md.modelVariables}
    assert variables == c_host["vr"]  # the same interface, so the same command line
    profiled = {**c_host, "guid": md.guid, "resources": (unzipdir / "resources").as_uri(),
                "so": unzipdir / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"}
    rows = run_host(profiled, c_host["libpython"])
    want = run_in_process(c_host["fmu"], {**profiles.load("flight"), "internal_reference": True})
    assert [t for t, _ in rows] == [t for t, _ in want]
    for k, ((_, got), (_, ref)) in enumerate(zip(rows, want)):
        assert got == ref, (k, [n for n, a, b in zip(OUTPUTS, got, ref) if a != b])
    assert any(got != ref for (_, got), (_, ref) in zip(rows, in_process))
