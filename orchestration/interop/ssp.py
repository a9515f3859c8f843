"""The paper's closed loop as an SSP 1.0 archive, and three masters that run it.

`export_ssp()` writes QuadrotorClosedLoop.ssp: SystemStructure.ssd plus the two FMUs under
resources/. The .ssd holds:
- both components (controller first, then plant);
- their connectors: every output, the inputs that a connection drives, and a `parameter`
  connector for each bound parameter;
- `orchestration.study.scenario.CONNECTIONS`;
- one inline ParameterSet per component (the profile's start values: plant form=channel for the
  paper's, a rotor vehicle for the others; controller internal_reference=true, plus any overrides);
- DefaultExperiment start/stop, with the step size in the OSP annotation that libcosim reads
  (`osp:FixedStepAlgorithm baseStepSize`). SSP 1.0 itself has no field for a step size.

The reference inputs of the controller are not declared as connectors. An SSP system has no
reference source, so the controller makes the reference itself (`internal_reference`).
fmpy 0.3.32 also mis-wires any declared input that no connection drives (see below).

Three masters:
- `run_ssp()`: ours (`orchestration.fmi.master.run`), on the components, connections and
  parameters read back from the archive.
- `run_fmpy_ssp()`: fmpy's `fmpy.ssp.simulation.simulate_ssp`, with the two workarounds below.
- `run_libcosim_ssp()`: libcosim (libcosimpy), on the same archive through its SSP loader.

All three return a NumPy structured array: `time`, then `component.variable` fields, with
row k holding the values at t_k = t0 + k*h.

What each master does differently (fmpy 0.3.32, libcosimpy 0.0.6, pythonfmu 0.7 FMUs):
- fmpy's `simulate_ssp` ignores the .ssd's ParameterBindings. It applies only a
  `parameter_set` argument, whose names must be 'component.variable'. Its `set_value`
  raises "Unsupported type: String" for a String parameter such as the plant's `form`. It
  also sets a Boolean from the literal text as `value != 0.0`, so "false" becomes true.
  `run_fmpy_ssp` passes the .ssd's bindings as `parameter_set` and swaps in a typed
  `set_value` for that call only. fmpy's stepping loop is used unchanged.
- fmpy starts every connector at 0.0, so the first step runs on zero inputs, not on the
  plant's initial outputs. It records each row after the step, under the time the step
  started from. It advances time by accumulating `time += h` and loops `while time <
  stop_time`. So it never records t0, its rows are the values at t_k + h, and the row count
  can be one off. `run_fmpy_ssp` re-stamps the rows as t0 + (k+1)h.
- fmpy's `get_connections` binds an input that no connection drives to the source of the
  previous input (or fails with UnboundLocalError for the first one). This is why
  unconnected inputs are not declared.
- fmpy neither drops the FMUs' shim modules from sys.modules nor restores sys.path. A
  later instantiation of the same FMU from a deleted unzip folder then segfaults
  (orchestration/fmi/fmuinstance.py). `run_fmpy_ssp` and `run_libcosim_ssp` clean up around the
  call.
- libcosim applies the ParameterSets as initial values, so it needs no workaround. It keeps
  time as integer nanoseconds, so h must be a whole number of nanoseconds. Its t_k =
  (k*h_ns)/1e9 can differ from our t0 + k*h in the last bit, and the FMUs read t (the
  bias, the disturbances and the internal reference).
- Coupling: fmpy and libcosim are Jacobi masters, so the controller's direct feedthrough
  gets one step of delay. The comparable mode of ours is `coupling="jacobi"`.
  Gauss-Seidel is a different discrete-time system, not a numerical variant of it.
"""
from __future__ import annotations

import argparse
import math
import shutil
import tempfile
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence
from xml.etree import ElementTree as ET

import numpy as np

from .. import __version__
from ..fmi.fmuinstance import pythonfmu_host_hygiene
from ..fmi.master import Component, Connection, check_step, run
from ..study.results import atomic_path
from ..study.scenario import CONNECTIONS, Scenario
from .bindings import ARCHIVE_STEM, bind, default_archive, read_variables, scenario_parameters

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _p, _u in NS.items():
    ET.register_namespace(_p, _u)

SYSTEM_NAME = ARCHIVE_STEM
FMU_MIME = "application/x-fmu-sharedlibrary"
OSP_ANNOTATION = "com.opensimulationplatform"


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


# ------------------------------------------------------------------------------ export

def _format_value(typ: str, value) -> str:
    if typ == "Real":
        return repr(float(value))
    if typ in ("Integer", "Enumeration"):
        if isinstance(value, float) and not value.is_integer():
            raise TypeError(f"non-integral value {value!r} for an {typ} parameter")
        return str(int(value))
    if typ == "Boolean":
        if isinstance(value, str):
            return "true" if _parse_bool(value) else "false"
        return "true" if value else "false"
    return str(value)


def _parse_bool(text) -> bool:
    if isinstance(text, bool):
        return text
    low = str(text).strip().lower()
    if low in ("true", "1"):
        return True
    if low in ("false", "0"):
        return False
    raise ValueError(f"{text!r} is not an xs:boolean literal")


def export_ssp(path: Path | str | None = None, *, fmu_dir: Path | str = "fmus", t_stop: float = 20.0,
               h: float = 0.001, t_start: float = 0.0, scenario: Optional[Scenario] = None,
               build_missing: bool = True, fmi: int = 2) -> Path:
    """Write the closed loop of the paper's scenario as an SSP 1.0 archive and return its path.

    fmi: 2 embeds the FMI 2.0 pair (NAME.fmu), 3 the FMI 3.0 co-simulation pair (NAME_fmi3.fmu).
    SSP 1.0 predates FMI 3.0 and has no connector type of its own for Float64 or Int32, so an FMI
    3.0 variable gets the SSP 1.0 type of its FMI 2.0 counterpart (Real, Integer; Boolean and String
    as they are), and the array variables, which repeat scalars, get no connector (docs/FMI3.md).

    The FMUs are taken from fmu_dir (built there first when missing or stale, unless
    build_missing is false); path defaults to fmu_dir/QuadrotorClosedLoop[_PROFILE][_fmi3].ssp.
    `scenario` supplies the parameter overrides (plant/controller); its t_stop/h/coupling are not
    used (t_stop and h are arguments here, and t_stop must be a whole number of steps h)."""
    check_step(h)
    if math.isfinite(t_stop) and t_stop > t_start:  # else refused below, by name
        from ..fmi.master import check_grid
        check_grid(t_start, t_stop, h)  # the fixed step a host steps with must end at stopTime
    path = path if path is not None else default_archive(".ssp", (scenario or Scenario()).profile, fmi, fmu_dir)
    if not (math.isfinite(t_stop) and t_stop > t_start):
        raise ValueError(f"stop time {t_stop!r} s must be finite and > start time {t_start!r} s")
    from ..fmi.build3 import pair_paths

    paths = pair_paths(fmu_dir, fmi, build_missing=build_missing)
    fmus = {"controller": paths["controller"], "plant": paths["plant"]}
    params = scenario_parameters(scenario)
    driven: dict[str, list[str]] = {name: [] for name in fmus}
    for conn in CONNECTIONS:
        comp, _, var = conn.dst.partition(".")
        driven[comp].append(var)

    root = ET.Element(_q("ssd", "SystemStructureDescription"), {
        "version": "1.0", "name": SYSTEM_NAME,
        "generationTool": f"quadfmu {__version__} orchestration/interop/ssp.py"})
    system = ET.SubElement(root, _q("ssd", "System"), {
        "name": SYSTEM_NAME,
        "description": "Quadrotor plant and event-triggered controller, closed loop of Sect. 5"})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    # every component checked before any XML is built: a bad value leaves no archive
    variables = {name: read_variables(name, fmu) for name, fmu in fmus.items()}
    bound = {name: bind(name, fmu, variables[name], params.get(name, {})) for name, fmu in fmus.items()}
    for name, fmu in fmus.items():
        comp = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": name, "type": FMU_MIME, "source": f"resources/{fmu.name}"})
        connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
        values, fmu_vars = bound[name], variables[name]
        for v in fmu_vars.values():
            if v.causality == "output" or (v.causality == "input" and v.name in driven[name]):
                kind = v.causality
            elif v.name in values:
                kind = "parameter"
            else:
                continue
            c = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": v.name, "kind": kind})
            ET.SubElement(c, _q("ssc", "Integer" if v.type == "Enumeration" else v.type))
        if values:
            pb = ET.SubElement(ET.SubElement(comp, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"))
            pset = ET.SubElement(ET.SubElement(pb, _q("ssd", "ParameterValues")), _q("ssv", "ParameterSet"),
                                 {"version": "1.0", "name": f"{name}_scenario"})
            plist = ET.SubElement(pset, _q("ssv", "Parameters"))
            for pname, value in values.items():
                typ = fmu_vars[pname].type
                typ = "Integer" if typ == "Enumeration" else typ
                p = ET.SubElement(plist, _q("ssv", "Parameter"), {"name": pname})
                ET.SubElement(p, _q("ssv", typ), {"value": _format_value(typ, value)})
    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for conn in CONNECTIONS:
        sc, _, sv = conn.src.partition(".")
        dc, _, dv = conn.dst.partition(".")
        ET.SubElement(conns, _q("ssd", "Connection"), {
            "startElement": sc, "startConnector": sv, "endElement": dc, "endConnector": dv})
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                       {"startTime": repr(float(t_start)), "stopTime": repr(float(t_stop))})
    ann = ET.SubElement(ET.SubElement(de, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        {"type": OSP_ANNOTATION})
    alg = ET.SubElement(ann, _q("osp", "Algorithm"))
    # One worker thread: both FMUs run Python in the host interpreter, so they would only
    # contend for the GIL.
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(float(h)), "numWorkerThreads": "1"})
    ET.indent(root)
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)

    path = Path(path)
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", xml)
        for fmu in fmus.values():
            z.write(fmu, f"resources/{fmu.name}")
    return path


# ------------------------------------------------------------------------------ read

@dataclass
class SspComponent:
    name: str
    source: str                     # path inside the archive, e.g. resources/QuadrotorPlant.fmu
    parameters: dict = field(default_factory=dict)   # name -> typed Python value


@dataclass
class SspSystem:
    name: str
    components: list[SspComponent]
    connections: list[Connection]
    start_time: float = 0.0
    stop_time: Optional[float] = None
    step_size: Optional[float] = None   # from the OSP FixedStepAlgorithm annotation, if any

    def master_components(self, unzipdir: Path | str) -> list[Component]:
        return [Component(c.name, str(Path(unzipdir) / c.source), dict(c.parameters)) for c in self.components]


_CONVERT = {"Real": float, "Integer": int, "Enumeration": int, "Boolean": _parse_bool, "String": str}


def read_ssp(path: Path | str) -> SspSystem:
    """Read an SSP (flat system of FMU components) with fmpy's reader, which validates the .ssd
    against the SSP 1.0 schema, into components, connections, typed parameters and experiment."""
    from fmpy.ssp.ssd import Component as SsdComponent, read_ssd

    ssd = read_ssd(str(path))
    comps = []
    for el in ssd.system.elements:
        if not isinstance(el, SsdComponent):
            raise ValueError(f"{path}: element {el.name!r} is not a component (nested systems are not supported)")
        params = {}
        for binding in el.parameterBindings:
            if binding.prefix:
                raise ValueError(f"{path}: component {el.name!r}: ParameterBinding prefix is not supported")
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    params[p.name] = _CONVERT[p.type](p.value)
        comps.append(SspComponent(el.name, el.source, params))
    conns = []
    for c in ssd.system.connections:
        if c.startElement is None or c.endElement is None:
            raise ValueError(f"{path}: connection to the system boundary ({c}) is not supported")
        conns.append(Connection(f"{c.startElement}.{c.startConnector}", f"{c.endElement}.{c.endConnector}"))
    start, stop, step = _read_experiment(path)
    return SspSystem(ssd.name, comps, conns, start, stop, step)


def _read_experiment(path) -> tuple[float, Optional[float], Optional[float]]:
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    de = root.find("ssd:DefaultExperiment", NS)
    if de is None:
        return 0.0, None, None
    start = float(de.get("startTime", 0.0))
    stop = float(de.get("stopTime")) if de.get("stopTime") is not None else None
    alg = de.find(".//osp:FixedStepAlgorithm", NS)
    step = float(alg.get("baseStepSize")) if alg is not None else None
    return start, stop, step


def _experiment(system: SspSystem, t_stop, h) -> tuple[float, float, float]:
    t_stop = system.stop_time if t_stop is None else t_stop
    h = system.step_size if h is None else h
    if t_stop is None or h is None:
        raise ValueError("the SSP gives no stop time / step size: pass t_stop and h")
    return system.start_time, float(t_stop), float(h)


@contextmanager
def _extracted(path):
    folder = Path(tempfile.mkdtemp(prefix="ssp_"))
    try:
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# ------------------------------------------------------------------------------ masters

def run_ssp(path: Path | str, *, t_stop: Optional[float] = None, h: Optional[float] = None,
            coupling: str = "jacobi", record: Optional[Sequence[str]] = None, limits=()) -> np.ndarray:
    """Run an SSP through our master (orchestration.fmi.master.run). t_stop and h default to the
    SSP's DefaultExperiment and step-size annotation. coupling defaults to "jacobi", the scheme
    of fmpy's SSP master and libcosim."""
    system = read_ssp(path)
    t0, t_stop, h = _experiment(system, t_stop, h)
    with _extracted(path) as folder:
        return run(system.master_components(folder), system.connections, t_stop=t_stop, h=h, t0=t0,
                   record=record, limits=limits, coupling=coupling)


def _model_identifiers(path) -> list[str]:
    from fmpy import read_model_description

    ids = []
    with _extracted(path) as folder:
        for fmu in sorted(folder.glob("resources/*.fmu")):
            md = read_model_description(str(fmu), validate=False)
            if md.coSimulation is not None:
                ids.append(md.coSimulation.modelIdentifier)
    return ids


def _typed_set_value(component, name, value):
    """fmpy.ssp.simulation.set_value with String parameters and xs:boolean literals."""
    variable = component.variables[name]
    vr = [variable.valueReference]
    if variable.type == "Real":
        component.fmu.setReal(vr, [float(value)])
    elif variable.type in ("Integer", "Enumeration"):
        component.fmu.setInteger(vr, [int(value)])
    elif variable.type == "Boolean":
        component.fmu.setBoolean(vr, [_parse_bool(value) if isinstance(value, str) else bool(value)])
    elif variable.type == "String":
        component.fmu.setString(vr, [str(value)])
    else:
        raise TypeError(f"unsupported type {variable.type} of {name!r}")


def _as_fmpy_parameter_set(system: SspSystem):
    from fmpy.ssp.ssd import Parameter, ParameterSet

    pset = ParameterSet(name="bindings")
    for c in system.components:
        for name, value in c.parameters.items():
            typ = {bool: "Boolean", int: "Integer", float: "Real", str: "String"}[type(value)]
            pset.parameters.append(Parameter(name=f"{c.name}.{name}", type=typ,
                                             value=_format_value(typ, value) if typ == "Boolean" else value))
    return pset


def run_fmpy_ssp(path: Path | str, *, t_stop: Optional[float] = None, h: Optional[float] = None,
                 patch_set_value: bool = True) -> np.ndarray:
    """Run an SSP through fmpy's SSP master (fmpy.ssp.simulation.simulate_ssp).

    The .ssd's ParameterBindings are passed as simulate_ssp's parameter_set, because
    simulate_ssp ignores them. With patch_set_value, fmpy's set_value is replaced for this
    call by one that also sets String parameters and parses Boolean literals. Without it,
    the plant's `form` fails with "Unsupported type: String". Rows are re-stamped to the time
    their values belong to, t0 + (k+1)h: fmpy records after each step, under the step's start
    time."""
    from unittest import mock

    import fmpy.ssp.simulation as fsim

    system = read_ssp(path)
    t0, t_stop, h = _experiment(system, t_stop, h)
    pset = _as_fmpy_parameter_set(system)
    patch = mock.patch.object(fsim, "set_value", _typed_set_value) if patch_set_value else _null()
    with pythonfmu_host_hygiene(_model_identifiers(path)), patch:
        raw = fsim.simulate_ssp(str(path), start_time=t0, stop_time=t_stop, step_size=h, parameter_set=pset)
    out = raw.copy()
    out["time"] = t0 + h * np.arange(1, len(raw) + 1)
    return out


@contextmanager
def _null():
    yield


def run_libcosim_ssp(path: Path | str, *, t_stop: Optional[float] = None, h: Optional[float] = None,
                     record: Optional[Sequence[str]] = None) -> np.ndarray:
    """Run an SSP in libcosim (libcosimpy): its SSP loader (parameters as initial values, the
    connections) and its fixed-step Jacobi algorithm, with a time-series observer.

    record: 'component.variable' names of Real/Integer variables (default: every Real output).
    Row k holds the observed values at step k, t = t0 + k*h, k = 0 being after initialization."""
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)  # its default level logs every FMI call
    system = read_ssp(path)
    t0, t_stop, h = _experiment(system, t_stop, h)
    h_ns = round(h * 1e9)
    if h_ns <= 0 or abs(h_ns * 1e-9 - h) > 1e-15 * max(1.0, h):
        raise ValueError(f"libcosim counts time in whole nanoseconds; h = {h!r} s is not")
    n_steps = int(round((t_stop - t0) / h))
    with pythonfmu_host_hygiene(_model_identifiers(path)), _extracted(path) as folder:
        execution = CosimExecution.from_ssp_file(str(folder), step_size=h_ns)
        observer = CosimObserver.create_time_series(buffer_size=n_steps + 2)
        execution.add_observer(observer)
        index = {s.name.decode(): s.index for s in execution.slave_infos()}
        variables = {}
        for comp, idx in index.items():
            for v in execution.slave_variables(idx):
                variables[f"{comp}.{v.name.decode()}"] = v
        if record is None:
            record = [n for n, v in variables.items()
                      if v.causality == CosimVariableCausality.OUTPUT.value and v.type == CosimVariableType.REAL.value]
        typed = []
        for name in record:
            v = variables.get(name)
            if v is None:
                raise KeyError(f"libcosim: no variable {name!r}")
            vtype = CosimVariableType(v.type)
            if vtype not in (CosimVariableType.REAL, CosimVariableType.INTEGER):
                raise TypeError(f"libcosim's time-series observer records Real and Integer only, not {name!r}")
            comp = name.partition(".")[0]
            observer.start_time_series(index[comp], v.reference, vtype)
            typed.append((name, index[comp], v.reference, vtype))
        if not execution.simulate_until(round(t_stop * 1e9)):
            from libcosimpy._internal import get_last_error_message
            raise RuntimeError(f"libcosim: simulate_until failed: {get_last_error_message()}")
        columns = {}
        times = None
        for name, idx, ref, vtype in typed:
            tp, vals = _libcosim_samples(observer, idx, ref, vtype, n_steps + 1)
            columns[name] = vals
            if times is None:
                times = tp
        del observer, execution
    rows = len(times)
    out = np.empty(rows, dtype=[("time", "f8")] + [(n, "f8") for n in columns])
    out["time"] = times / 1e9
    for n, col in columns.items():
        out[n] = col[:rows]
    return out


def _libcosim_samples(observer, slave_index, reference, vtype, count):
    """(time points in ns, values) of one time series, read with libcosimc directly.
    libcosimpy 0.0.6's time_series_real_samples trims its result by the number of zero step
    numbers, so the sample of step 0 costs the last sample."""
    from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32

    from libcosimpy._internal import libcosimc, wrap_function
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    ctype = c_double if vtype == CosimVariableType.REAL else c_int
    kind = "real" if vtype == CosimVariableType.REAL else "integer"
    fn = wrap_function(lib=libcosimc(), funcname=f"cosim_observer_slave_get_{kind}_samples",
                       argtypes=[POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t,
                                 ctype * count, c_int64 * count, c_int64 * count],
                       restype=c_int64)
    values, steps, times = (ctype * count)(), (c_int64 * count)(), (c_int64 * count)()
    n = fn(observer.ptr(), slave_index, reference, 0, count, values, steps, times)
    if n < 0:
        from libcosimpy._internal import get_last_error_message
        raise RuntimeError(f"libcosim: cannot read the samples of variable {reference} "
                           f"of slave {slave_index}: {get_last_error_message()}")
    if list(steps[:n]) != list(range(n)):
        raise RuntimeError(f"libcosim: samples are not steps 0..{n - 1}: {list(steps[:n])[:5]}...")
    return np.asarray(times[:n], dtype=np.int64), np.asarray(values[:n], dtype=float)


# ------------------------------------------------------------------------------ CLI

def register(subparsers) -> None:
    """Add the `export-ssp` subcommand to an argparse subparsers object (cli.py wires it)."""
    from ..study.profiles import PROFILES
    from ..cli import output_file, own_vehicle_options

    p = subparsers.add_parser(
        "export-ssp", help="write the paper's closed loop as an SSP 1.0 archive",
        description="Write the closed loop (both FMUs, their connections and the scenario's "
                    "parameters: the profile's start values, and controller internal_reference=true) as an SSP 1.0 archive.")
    p.add_argument("--output", "-o", default=None, type=output_file,
                   help=f"archive to write (default {default_archive('[_PROFILE][_fmi3].ssp', folder='FMU_DIR')}, in "
                        "--fmu-dir: the profile's name except for paper, _fmi3 with --fmi 3)")
    p.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="FMI version of the embedded pair: 2.0 (NAME.fmu, default) or 3.0 (NAME_fmi3.fmu)")
    # the global `quadfmu --fmu-dir DIR export-ssp` works too: SUPPRESS keeps this one from resetting it
    p.add_argument("--fmu-dir", default=argparse.SUPPRESS,
                   help="folder of the FMUs, built there when missing (default: the global --fmu-dir, fmus)")
    p.add_argument("--profile", choices=PROFILES, default=None,
                   help="whose start values the archive embeds: the paper's profile (default), the flight "
                        "profile on the physical vehicle or the x500 profile on the PX4 x500 "
                        "(orchestration/study/profiles.py)")
    own_vehicle_options(p, base="--profile's, x500 when not given", named="the archive is named after its ssv:ParameterSet name")
    p.add_argument("--stop-time", type=float, default=20.0, help="DefaultExperiment stopTime in s (default %(default)s)")
    p.add_argument("--step", type=float, default=None,
                   help="fixed step in s (OSP annotation; default: the profile's, 0.001 paper, 0.005 flight and x500)")
    p.add_argument("--set", action="append", default=[], metavar="COMPONENT.NAME=VALUE",
                   help="parameter override, e.g. --set controller.mu_1=0.3 (repeatable)")
    p.set_defaults(func=_cmd_export_ssp)


def _cmd_export_ssp(args) -> int:
    from ..study.profiles import chosen, scenario
    from ..study.scenario import parse_overrides

    plant, controller = parse_overrides(args.set)
    prof = chosen(args.profile, vehicle=args.vehicle, controller_profile=args.controller_profile)
    sc = scenario(prof, h=args.step, plant=plant, controller=controller)
    output = args.output or default_archive(".ssp", sc.profile, int(args.fmi), args.fmu_dir)
    path = export_ssp(output, fmu_dir=args.fmu_dir, t_stop=args.stop_time, h=sc.h, scenario=sc, fmi=int(args.fmi))
    print(f"wrote {path}")
    return 0
