"""FmuInstance over fmpy's FMU3Slave: the FMI 3.0 co-simulation FMUs (docs/FMI3.md) for the master.

Same methods as fmuinstance.FmuInstance, so orchestration.fmi.master runs an FMI 3.0 pair as it runs
an FMI 2.0 pair (open_instance picks the class by the modelDescription's fmiVersion). What differs:

* Types. The master is written in FMI 2.0's type names; this class gives each variable the FMI 2.0
  name of its FMI 3.0 type (Float64 -> Real, Int32 -> Integer; Boolean, String, Enumeration as they
  are) and keeps the FMI 3.0 name in `fmi3_types`. Other FMI 3.0 types (Float32, Int8, ...) keep
  their names and are refused where a value is read or set. Our FMUs use none of them.
* Arrays. Every array variable of our FMI 3.0 FMUs repeats scalar variables of the same FMU
  (f = f_1..f_4, event = event_1..6, ...; tests/test_fmi3.py), so this class leaves them out of
  `variables` and of the model description's variable and output lists: a run records the same
  columns as with the FMI 2.0 FMU.
* Calls. fmi3GetFloat64/fmi3SetFloat64 take nValues after the values (= the number of value
  references, every variable being a scalar); fmi3DoStep returns eventHandlingNeeded,
  terminateSimulation, earlyReturn and lastSuccessfulTime through pointers; fmi3Boolean is a C
  bool and fmi3Int32 an int32_t (fmi2Boolean and fmi2Integer are both C int). The master calls
  this class through its methods (master._raw_ok is false for it), a Python call more per FMI call
  than the FMI 2.0 pair's raw calls.
* Log. fmi3LogMessageCallback has no varargs and no instance name, so each instance gets its own
  callback (FMU3Slave keeps it alive); the messages land in `messages` as for FMI 2.0.
* Start time. pythonfmu3 0.3.4 drops fmi3EnterInitializationMode's startTime (docs/FMI3.md): a
  run that starts at t0 != 0 would evaluate the fault profiles at t = 0 until the first step, so
  setup() refuses any start time other than 0.
"""
from __future__ import annotations

import re
import zipfile
from ctypes import byref, c_bool, c_double, c_int32
from pathlib import Path
import tempfile
from typing import Mapping, Optional

from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave, fmi3Float64

from .fmuinstance import FmuError, FmuInstance, FmuState, _LIVE, pythonfmu_host_hygiene

# FMI 3.0 type -> the FMI 2.0 name the master uses for it
FMI2_TYPE_NAMES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
                   "Enumeration": "Enumeration"}


def as_fmi2_scalars(md) -> dict[str, str]:
    """Make fmpy's FMI 3.0 ModelDescription `md` look like FMI 2.0 to code written for it (the
    master, the SSP export): leave out the array variables (ours repeat scalars) and give each
    variable the FMI 2.0 name of its type. Returns {name: FMI 3.0 type} of every variable."""
    types = {v.name: v.type for v in md.modelVariables}
    md.modelVariables = [v for v in md.modelVariables if not v.dimensions]
    md.outputs = [u for u in md.outputs if not u.variable.dimensions]
    for v in md.modelVariables:
        v.type = FMI2_TYPE_NAMES.get(v.type, v.type)
    return types


def fmi_version(path) -> str:
    """The fmiVersion attribute of the FMU file's modelDescription.xml (e.g. '2.0', '3.0')."""
    with zipfile.ZipFile(path) as z, z.open("modelDescription.xml") as f:
        head = f.read(4096).decode("utf-8", "replace")
    m = re.search(r"<fmiModelDescription\b[^>]*?\bfmiVersion\s*=\s*[\"']([^\"']+)", head, re.S)
    if m is None:
        raise ValueError(f"{path}: modelDescription.xml has no fmiVersion attribute in its first 4096 bytes")
    return m.group(1)


def instance_class(path) -> type[FmuInstance]:
    """FmuInstance3 for an FMI 3.0 FMU file, FmuInstance otherwise."""
    return FmuInstance3 if fmi_version(path).startswith("3.") else FmuInstance


def open_instance(path, instance_name: Optional[str] = None, *, echo_log: bool = False) -> FmuInstance:
    """An FmuInstance (FMI 2.0) or FmuInstance3 (FMI 3.0) of the FMU file, by its fmiVersion."""
    return instance_class(path)(path, instance_name=instance_name, echo_log=echo_log)


class FmuInstance3(FmuInstance):
    """One FMI 3.0 co-simulation instance of an FMU file, addressed by variable names.
    exit_init, terminate and reset are FmuInstance's (fmpy's FMU3Slave has the same methods;
    pythonfmu3's fmi3Reset builds a new object of the slave class, as pythonfmu 0.7's fmi2Reset
    does)."""

    FMI = "fmi3"

    def __init__(self, path, instance_name: Optional[str] = None, *, echo_log: bool = False):
        self.path = Path(path)
        self.model_description = md = read_model_description(str(self.path))
        if not md.fmiVersion.startswith("3."):
            raise ValueError(f"{self.path} is an FMI {md.fmiVersion} FMU; FmuInstance3 runs FMI 3.0 FMUs")
        if md.coSimulation is None:
            raise ValueError(f"{self.path} has no CoSimulation interface")
        self.fmi3_types = as_fmi2_scalars(md)
        self.instance_name = instance_name or md.modelName
        self.echo_log = echo_log
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self.time: Optional[float] = None
        self._unzipdir = extract(str(self.path), unzipdir=tempfile.mkdtemp(prefix="fmuinst3_"))
        self._fmu = FMU3Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=self.instance_name)
        self._instantiated = False
        self._fatal = False
        self._closed = False
        self._vr_cache: dict[tuple, object] = {}
        self._states: list[FmuState] = []
        self._out_cache: dict[int, object] = {}
        self._start = (None, 0.0, None)  # tolerance, start and stop time for fmi3EnterInitializationMode
        f = self._fmu._functions
        self._raw_get_real, self._raw_set_real = f["fmi3GetFloat64"], f["fmi3SetFloat64"]
        self._raw_do_step = f["fmi3DoStep"]
        # fmi3DoStep's outputs, written by the FMU (pythonfmu3 writes only terminateSimulation)
        self._event, self._terminate, self._early, self._last = c_bool(), c_bool(), c_bool(), fmi3Float64()
        self._step_out = (byref(self._event), byref(self._terminate), byref(self._early), byref(self._last))
        self._true = c_bool(True)

    # ---------------------------------------------------------------- lifecycle

    def _log3(self, env, status, category, message):
        self._logger(status, category, message)

    def instantiate(self, visible: bool = False) -> "FmuInstance3":
        other = _LIVE.get(self.instance_name)
        if other is not None and other is not self:
            raise ValueError(f"an FmuInstance named {self.instance_name!r} is already live; "
                             "instance names must be unique")
        _LIVE[self.instance_name] = self
        try:
            with pythonfmu_host_hygiene([self.model_description.coSimulation.modelIdentifier]):
                self._call("fmi3InstantiateCoSimulation", self._fmu.instantiate, visible, True,
                           False, False, self._log3)
        except Exception as e:
            if isinstance(e, FmuError):
                raise
            raise FmuError(self.instance_name, "fmi3InstantiateCoSimulation", None,
                           [m for (_, _, m) in self.messages] + [str(e)]) from None
        self._instantiated = True
        return self

    def setup(self, start_time: float = 0.0, stop_time: Optional[float] = None,
              tolerance: Optional[float] = None) -> None:
        """FMI 3.0 has no fmi2SetupExperiment: the times go to fmi3EnterInitializationMode."""
        if start_time != 0.0:
            raise ValueError(
                f"start time t0 = {start_time!r} s: an FMI 3.0 run of {self.path.name} must start at "
                "t0 = 0 (pythonfmu3 0.3.4 drops fmi3EnterInitializationMode's startTime, so the FMU "
                "would evaluate its fault profiles at t = 0 until the first step; docs/FMI3.md)")
        self.time = start_time
        self._start = (tolerance, start_time, stop_time)

    def enter_init(self) -> None:
        tolerance, start, stop = self._start
        self._call("fmi3EnterInitializationMode", self._fmu.enterInitializationMode, tolerance, start, stop)

    def do_step(self, t: float, dt: float) -> None:
        """fmi3DoStep from t to t+dt (FmuError on discard/error/fatal or terminateSimulation)."""
        self.time = t
        n = len(self.messages)
        self._terminate.value = False
        status = self._raw_do_step(self._fmu.component, c_double(t), c_double(dt), self._true, *self._step_out)
        if status > 1:
            raise self._fail("fmi3DoStep", status, n)
        if self._terminate.value:
            raise FmuError(self.instance_name, "fmi3DoStep", t,
                           [m for (_, _, m) in self.messages[n:]] + ["the FMU asked to terminate the simulation"],
                           status)
        self.time = t + dt

    # ------------------------------------------------------------------ values

    def get_vrs(self, vrs, out=None) -> list[float]:
        n = len(vrs)
        buf = self._out_cache.get(n)
        if buf is None:
            buf = self._out_cache[n] = (fmi3Float64 * n)()
        first = len(self.messages)
        status = self._raw_get_real(self._fmu.component, vrs, n, buf, n)
        if status > 1:
            raise self._fail("fmi3GetFloat64", status, first)
        if out is None:
            return buf[:]
        out[:] = buf
        return out

    def set_vrs(self, vrs, values) -> None:
        n = len(vrs)
        buf = (fmi3Float64 * n)(*values)
        first = len(self.messages)
        status = self._raw_set_real(self._fmu.component, vrs, n, buf, n)
        if status > 1:
            raise self._fail("fmi3SetFloat64", status, first)

    def typed_getter(self, typ: str, n: int):
        """(fn, buffer, name) for n Integer or Boolean values: fn(instance, vrs, n, buffer) -> status,
        the raw fmi3GetInt32 / fmi3GetBoolean (name) with nValues = n (master._Typed)."""
        name, ctype = {"Integer": ("fmi3GetInt32", c_int32), "Boolean": ("fmi3GetBoolean", c_bool)}[typ]
        raw = self._fmu._functions[name]
        return (lambda comp, vrs, m, buf: raw(comp, vrs, m, buf, m)), (ctype * n)(), name

    def _fmi3_type(self, name: str) -> str:
        self.vr(name)  # KeyError with close matches
        t = self.fmi3_types[name]
        if t not in FMI2_TYPE_NAMES:
            raise TypeError(f"{name!r} is an FMI 3.0 {t}, which FmuInstance3 does not read or set "
                            f"(it handles {', '.join(FMI2_TYPE_NAMES)})")
        return "Int32" if t == "Enumeration" else t

    def set_parameters(self, params: Mapping[str, object]) -> None:
        """Set variables of any type by name, grouped into one FMI call per type."""
        groups: dict[str, tuple[list[int], list]] = {}
        for name, value in params.items():
            t = self._fmi3_type(name)
            if t == "Float64":
                value = float(value)
            elif t == "Int32":
                if isinstance(value, float) and not value.is_integer():
                    raise TypeError(f"{name!r} is {t}; got non-integral {value!r}")
                value = int(value)
            elif t == "Boolean":
                value = bool(value)
            else:
                value = str(value)
            vrs, vals = groups.setdefault(t, ([], []))
            vrs.append(self.variables[name].valueReference)
            vals.append(value)
        for t, (vrs, vals) in groups.items():
            self._call(f"fmi3Set{t}", getattr(self._fmu, f"set{t}"), vrs, vals)

    def get_value(self, name: str):
        """Typed get of a single variable of any type (slow path)."""
        t = self._fmi3_type(name)
        return self._call(f"fmi3Get{t}", getattr(self._fmu, f"get{t}"), [self.variables[name].valueReference])[0]

    # --------------------------------------------------------------- FMU state

    STATE_CALLS = {"get": ("fmi3GetFMUState", "getFMUState"), "set": ("fmi3SetFMUState", "setFMUState"),
                   "free": ("fmi3FreeFMUState", "freeFMUState"),
                   "serialize": ("fmi3SerializeFMUState", "serializeFMUState"),
                   "deserialize": ("fmi3DeserializeFMUState", "deserializeFMUState")}
    STATE_FLAGS = ("canGetAndSetFMUState", "canSerializeFMUState")
