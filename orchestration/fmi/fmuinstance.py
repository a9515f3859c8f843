"""Thin, name-based wrapper over fmpy.fmi2.FMU2Slave with readable errors.

Empirical findings (pythonfmu 0.7.0 FMUs under fmpy 0.3.32, Linux; see
tests/test_fmu_plumbing.py, which pins the ones we rely on):

* The FMU's binary has no libpython of its own: it runs in the master's
  interpreter and shares sys.modules (hence the private-import shim in
  fmubuild.py). fmi2Instantiate inserts <unzipdir>/resources into sys.path
  on *every* instantiation and never removes it, imports
  resources/<modelIdentifier>.py by module name (reusing a module of that
  name left in sys.modules, even one whose unzip dir is gone), then runs that
  file's source again and drops a reference to the module's dict it never
  took (pythonfmu's findClass). With pythonfmu's own scripts this makes a
  second plain fmpy.simulate_fmu in one process SEGFAULT, and every
  instantiation keep a private copy of the bundled packages alive.
  Our shim (fmubuild-3) undoes all of it inside the FMU, so plain fmpy is
  safe (tests/test_reuse.py, `quadfmu bench-reuse`). FmuInstance still wraps
  fmi2Instantiate in pythonfmu_host_hygiene, for pythonfmu FMUs built
  otherwise (older builds of ours, other tools'); for ours it changes nothing.
* Slave raises in exit_initialization_mode / do_step / a setter (fmi2SetReal
  etc.): the call returns fmi2Fatal (4), not fmi2Error. The logger receives
  one message with status 4, category NULL and the text
  "Fatal py exception encountered: [exitInitializationMode] PyObject_CallMethod
  \nValueError('rho_1 = 1.5 outside (0, 1]')" -- i.e. the method name and
  repr() of the exception, no traceback. fmpy then raises
  FMICallException("fmi2ExitInitializationMode failed with status 4 (fatal).").
  FmuError keeps all messages and shows that last line. After fatal, only
  freeInstance is legal (close() does only that).
* do_step returning False: fmi2DoStep returns fmi2Discard (2) with nothing
  logged; fmpy raises FMICallException for it too (it raises for > warning).
* Slave.log(msg) messages are queued and delivered to the logger after the
  FMI call returns, with category "logAll" for status ok (or
  "logStatus<Status>"), instance name = our instance name.
* The logger is variadic in C; fmpy's addLoggerProxy() formats the message
  natively and forwards it to the Python function it finds in the struct --
  but it keeps that function in ONE static C variable (s_logger, seen with
  nm) for the whole process: per-instance ctypes loggers would receive each
  other's messages and leave a dangling pointer once collected. So a
  single module-level logger dispatches by instance name to the live
  FmuInstance (names must be unique among live instances) and falls back to
  fmpy's printLogMessage for FMUs not run through this wrapper. Each
  instance still gets its own callbacks struct (fmpy.fmi2.defaultCallbacks
  is a module global shared by every FMU).
"""
from __future__ import annotations

import difflib
import logging
from contextlib import contextmanager
import shutil
import sys
import tempfile
from ctypes import byref, c_double
from pathlib import Path
from typing import Mapping, Optional, Sequence

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    defaultCallbacks,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Real,
    fmi2ValueReference,
)

from fmpy.fmi1 import printLogMessage

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
_FMU_LOG = logging.getLogger("quadfmu.fmu")  # every message an FMU logs, at DEBUG (quadfmu --verbose)
# Our FMUs also write each refusal to this Python logger, for hosts that run with FMI logging off
# (fmu_common/errors.py, REFUSAL_LOGGER); FmuInstance reads the FMI log, so it keeps them quiet.
_REFUSALS = logging.getLogger("quadfmu.fmu_refusal")
_REFUSALS.addHandler(logging.NullHandler())
_REFUSALS.propagate = False


def _status_label(status: Optional[int]) -> str:
    return _STATUS[status] if status is not None and 0 <= status < len(_STATUS) else str(status)


# Live instances by instance name, for the process-wide logger (see top).
_LIVE: dict[str, "FmuInstance"] = {}


def _dispatch_log(component, instance_name, status, category, message):
    name = instance_name.decode("utf-8", "replace") if instance_name else ""
    inst = _LIVE.get(name)
    if inst is None:
        try:
            printLogMessage(component, instance_name, status, category, message or b"")
        except Exception:
            pass
        return
    inst._logger(status, category, message)


_C_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)  # module lifetime: never collected


@contextmanager
def pythonfmu_host_hygiene(model_identifiers: Sequence[str]):
    """Around anything that instantiates pythonfmu FMUs not built by fmubuild-3 or later.

    pythonfmu 0.7's loader imports resources/<modelIdentifier>.py by module name and leaves
    resources/ on sys.path. With a plain pythonfmu script, a module of that name cached by an
    earlier instance whose unzip folder is gone makes the next fmi2Instantiate segfault, so the
    host keeps none of them: they are dropped before and after, and sys.path is put back.
    Our FMUs' shim does this itself (see the top of this module), so for them this is a
    no-op; it does not stop pythonfmu's per-instantiation leak in other FMUs."""
    saved_path = list(sys.path)
    for m in model_identifiers:
        sys.modules.pop(m, None)
    try:
        yield
    finally:
        for m in model_identifiers:
            sys.modules.pop(m, None)
        sys.path[:] = saved_path


class FmuError(RuntimeError):
    """An FMI call failed. str() names the FMU, the call, the time and what the FMU logged."""

    def __init__(self, instance_name: str, function: str, time: Optional[float],
                 messages: Sequence[str], status: Optional[int] = None):
        self.instance_name = instance_name
        self.function = function
        self.time = time
        self.messages = list(messages)
        self.status = status
        super().__init__(str(self))

    def __reduce__(self):  # to come back whole from a worker process (spread, campaign)
        return type(self), (self.instance_name, self.function, self.time, self.messages, self.status)

    @property
    def fmu_message(self) -> str:
        """The FMU's own last logged line, e.g. 'ValueError: rho_1 = 1.5 outside (0, 1]'."""
        for m in reversed(self.messages):
            lines = [ln for ln in m.strip().splitlines() if ln.strip()]
            if lines:
                return lines[-1].strip()
        return ""

    def __str__(self) -> str:
        t = "?" if self.time is None else f"{self.time:g}"
        head = f"FMU {self.instance_name!r}: {self.function} failed at t={t}"
        if self.status is not None:
            head += f" (status {_status_label(self.status)})"
        if self.fmu_message:
            return f"{head}: {self.fmu_message}"
        if self.status == 2 and self.function == "fmi2DoStep":
            return f"{head}: the slave's do_step returned False (nothing was logged)"
        return f"{head}: the FMU logged nothing"


class FmuState:
    """An FMU state (fmi2FMUstate) of one FmuInstance; free it with FmuInstance.free_state
    (or leave it: FmuInstance.close frees the states still alive)."""

    __slots__ = ("owner", "handle", "time")

    def __init__(self, owner: "FmuInstance", handle, time: Optional[float]):
        self.owner = owner
        self.handle = handle  # fmpy.fmi2.fmi2FMUstate (c_void_p); None once freed
        self.time = time  # the instance's communication time when the state was taken

    @property
    def freed(self) -> bool:
        return self.handle is None


class FmuInstance:
    """One co-simulation instance of an FMU file, addressed by variable names."""

    FMI = "fmi2"  # prefix of the FMI function names in errors (FmuInstance3: "fmi3")

    def __init__(self, path, instance_name: Optional[str] = None, *, echo_log: bool = False):
        self.path = Path(path)
        self.model_description = read_model_description(str(self.path))
        md = self.model_description
        if md.coSimulation is None:
            raise ValueError(f"{self.path} has no CoSimulation interface")
        self.instance_name = instance_name or md.modelName
        self.echo_log = echo_log
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []   # (status, category, message)
        self.time: Optional[float] = None
        self._unzipdir = extract(str(self.path), unzipdir=tempfile.mkdtemp(prefix="fmuinst_"))
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=self.instance_name)
        self._instantiated = False
        self._fatal = False
        self._closed = False
        self._vr_cache: dict[tuple, object] = {}
        self._states: list["FmuState"] = []  # live FMU states, freed before the instance
        self._out_cache: dict[int, object] = {}
        # Raw ctypes entry points for the fast path (no fmpy per-call wrapper).
        self._raw_get_real = self._fmu._functions["fmi2GetReal"]
        self._raw_set_real = self._fmu._functions["fmi2SetReal"]
        self._raw_do_step = self._fmu._functions["fmi2DoStep"]

    # ------------------------------------------------------------------ names

    def vr(self, name: str) -> int:
        """Value reference of `name`; KeyError with close matches if unknown."""
        try:
            return self.variables[name].valueReference
        except KeyError:
            close = difflib.get_close_matches(name, self.variables, n=5, cutoff=0.5)
            hint = f"; close matches: {', '.join(close)}" if close else ""
            raise KeyError(f"FMU {self.instance_name!r} has no variable {name!r}{hint}") from None

    def vr_array(self, names: Sequence[str]):
        """ctypes array of the value references of `names` (cached), for get_vrs/set_vrs."""
        key = tuple(names)
        arr = self._vr_cache.get(key)
        if arr is None:
            for n in key:
                if self.variables.get(n) is not None and self.variables[n].type != "Real":
                    raise TypeError(f"{n!r} is {self.variables[n].type}, not Real")
            arr = (fmi2ValueReference * len(key))(*(self.vr(n) for n in key))
            self._vr_cache[key] = arr
        return arr

    # ---------------------------------------------------------- logging/errors

    def _logger(self, status, category, message):
        # NULL pointers arrive as None (pythonfmu passes category NULL on fatal).
        cat = category.decode("utf-8", "replace") if category else ""
        msg = message.decode("utf-8", "replace") if message else ""
        self.messages.append((status, cat, msg))
        _FMU_LOG.debug("[%s:%s:%s] %s", self.instance_name, _status_label(status), cat, msg)
        if self.echo_log:
            print(f"[{self.instance_name}:{_status_label(status)}:{cat}] {msg}", file=sys.stderr)

    def _fail(self, function: str, status: Optional[int], first_msg: int):
        if status is not None and status >= 4:
            self._fatal = True
        new = [m for (_, _, m) in self.messages[first_msg:]]
        return FmuError(self.instance_name, function, self.time, new, status)

    def _call(self, function: str, fn, *args):
        n = len(self.messages)
        try:
            result = fn(*args)
        except FMICallException as e:
            raise self._fail(function, e.status, n) from None
        # Our adapters refuse with fmi2Fatal (fmu_common/errors.py); an FMU that only logs an
        # error has failed all the same, whatever the call returned.
        if any(status >= 3 for status, _, _ in self.messages[n:]):
            raise self._fail(function, 3, n)
        return result

    # ------------------------------------------------------------- lifecycle

    def instantiate(self, visible: bool = False) -> "FmuInstance":
        other = _LIVE.get(self.instance_name)
        if other is not None and other is not self:
            raise ValueError(f"an FmuInstance named {self.instance_name!r} is already live; "
                             "instance names must be unique (they route the FMU's log)")
        _LIVE[self.instance_name] = self
        cb = fmi2CallbackFunctions()
        cb.logger = _C_LOGGER
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        try:
            from fmpy.logging import addLoggerProxy   # formats the C varargs for us
            addLoggerProxy(byref(cb))
        except Exception:  # pragma: no cover - platform without the helper
            pass
        self._callbacks = cb  # keep alive: the FMU stores the pointer
        try:
            with pythonfmu_host_hygiene([self.model_description.coSimulation.modelIdentifier]):
                self._call("fmi2Instantiate", self._fmu.instantiate, visible, cb, True)
        except Exception as e:
            if isinstance(e, FmuError):
                raise
            raise FmuError(self.instance_name, "fmi2Instantiate", None,
                           [m for (_, _, m) in self.messages] + [str(e)]) from None
        self._instantiated = True
        return self

    def setup(self, start_time: float = 0.0, stop_time: Optional[float] = None,
              tolerance: Optional[float] = None) -> None:
        self.time = start_time
        self._call("fmi2SetupExperiment", self._fmu.setupExperiment, tolerance, start_time, stop_time)

    def enter_init(self) -> None:
        self._call("fmi2EnterInitializationMode", self._fmu.enterInitializationMode)

    def exit_init(self) -> None:
        self._call(f"{self.FMI}ExitInitializationMode", self._fmu.exitInitializationMode)

    def do_step(self, t: float, dt: float) -> None:
        """One communication step from t to t+dt (FmuError on discard/error/fatal)."""
        self.time = t
        n = len(self.messages)
        status = self._raw_do_step(self._fmu.component, c_double(t), c_double(dt), 1)
        if status > 1:
            raise self._fail("fmi2DoStep", status, n)
        self.time = t + dt

    def terminate(self) -> None:
        self._call(f"{self.FMI}Terminate", self._fmu.terminate)

    def reset(self) -> None:
        """fmi2Reset: the instance as right after fmi2Instantiate, for another run without a new
        extraction and instantiation (orchestration.fmi.master.InstancePool).

        pythonfmu 0.7's fmi2Reset builds a new object of the FMU's slave class, as
        fmi2Instantiate did (PySlaveInstance::Reset -> initialize), so every parameter and input
        is back at its start value. The FMU states of this instance are freed first (they belong
        to the old object); the log is cleared and the name registered again (see instantiate).
        Refused after fmi2Fatal (only fmi2FreeInstance is legal then) and on a closed instance."""
        if self._closed or not self._instantiated or self._fatal:
            state = "closed" if self._closed else "not instantiated" if not self._instantiated else "fatal"
            raise ValueError(f"FMU {self.instance_name!r} is {state}: it cannot be reset")
        other = _LIVE.get(self.instance_name)
        if other is not None and other is not self:
            raise ValueError(f"an FmuInstance named {self.instance_name!r} is already live; "
                             "instance names must be unique")
        _LIVE[self.instance_name] = self
        for st in list(self._states):
            self.free_state(st)
        self.messages.clear()
        self.time = None
        self._call(f"{self.FMI}Reset", self._fmu.reset)

    def park(self) -> None:
        """Leave the registry of live names while unused (a parked instance gets no FMI call, so
        another instance may take its name); reset() takes it back."""
        if _LIVE.get(self.instance_name) is self:
            del _LIVE[self.instance_name]

    def close(self) -> None:
        """Free the instance (after a fatal error only freeInstance is legal) and the temp dir."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._instantiated and self._fatal:
                # pythonfmu 0.7 releases a slave's Python objects when it reports a Python
                # exception as fatal and again in fmi2FreeInstance: freeing such an instance
                # corrupts reference counts and crashes the host later. Leak it instead.
                pass
            elif self._instantiated:
                for st in list(self._states):  # fmi2FreeFMUstate needs the live instance
                    try:
                        self.free_state(st)
                    except FmuError:
                        pass
                self._fmu.freeInstance()
            else:
                self._fmu.freeLibrary()
        finally:
            if _LIVE.get(self.instance_name) is self:
                del _LIVE[self.instance_name]
            shutil.rmtree(self._unzipdir, ignore_errors=True)

    def __enter__(self) -> "FmuInstance":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- values

    def set(self, names: Sequence[str], values: Sequence[float]) -> None:
        """Set Real variables by name."""
        self.set_vrs(self.vr_array(names), values)

    def get(self, names: Sequence[str]) -> list[float]:
        """Get Real variables by name."""
        return self.get_vrs(self.vr_array(names))

    def get_vrs(self, vrs, out=None) -> list[float]:
        """Fast path: raw fmi2GetReal on a vr_array(); returns a list, or fills `out`
        (any mutable sequence / numpy array) and returns it."""
        n = len(vrs)
        buf = self._out_cache.get(n)
        if buf is None:
            buf = self._out_cache[n] = (fmi2Real * n)()
        first = len(self.messages)
        status = self._raw_get_real(self._fmu.component, vrs, n, buf)
        if status > 1:
            raise self._fail("fmi2GetReal", status, first)
        if out is None:
            return buf[:]
        out[:] = buf
        return out

    def set_vrs(self, vrs, values) -> None:
        """Fast path: raw fmi2SetReal on a vr_array()."""
        n = len(vrs)
        buf = (fmi2Real * n)(*values)
        first = len(self.messages)
        status = self._raw_set_real(self._fmu.component, vrs, n, buf)
        if status > 1:
            raise self._fail("fmi2SetReal", status, first)

    def set_parameters(self, params: Mapping[str, object]) -> None:
        """Set variables of any type by name, grouped into one FMI call per type."""
        groups: dict[str, tuple[list[int], list]] = {}
        for name, value in params.items():
            v = self.variables.get(name)
            if v is None:
                self.vr(name)  # raises the KeyError with close matches
            t = v.type
            if t == "Real":
                value = float(value)
            elif t in ("Integer", "Enumeration"):
                if isinstance(value, float) and not value.is_integer():
                    raise TypeError(f"{name!r} is {t}; got non-integral {value!r}")
                value, t = int(value), "Integer"
            elif t == "Boolean":
                value = bool(value)
            elif t == "String":
                value = str(value)
            else:
                raise TypeError(f"{name!r}: unsupported type {t}")
            vrs, vals = groups.setdefault(t, ([], []))
            vrs.append(v.valueReference)
            vals.append(value)
        setters = {"Real": self._fmu.setReal, "Integer": self._fmu.setInteger,
                   "Boolean": self._fmu.setBoolean, "String": self._fmu.setString}
        for t, (vrs, vals) in groups.items():
            self._call(f"fmi2Set{t}", setters[t], vrs, vals)

    def get_value(self, name: str):
        """Typed get of a single variable of any type (slow path)."""
        v = self.variables.get(name)
        if v is None:
            self.vr(name)
        getter = {"Real": self._fmu.getReal, "Integer": self._fmu.getInteger,
                  "Enumeration": self._fmu.getInteger, "Boolean": self._fmu.getBoolean,
                  "String": self._fmu.getString}[v.type]
        return self._call(f"fmi2Get{'Integer' if v.type == 'Enumeration' else v.type}",
                          getter, [v.valueReference])[0]

    # ------------------------------------------------------------------ FMU state

    @property
    def can_get_and_set_state(self) -> bool:
        return bool(self.model_description.coSimulation.canGetAndSetFMUstate)

    @property
    def can_serialize_state(self) -> bool:
        return bool(self.model_description.coSimulation.canSerializeFMUstate)

    # FMU-state calls: (name in messages, fmpy method) each; FmuInstance3 has FMI 3.0's. The
    # modelDescription flags they need are named in _need's messages.
    STATE_CALLS = {"get": ("fmi2GetFMUstate", "getFMUstate"), "set": ("fmi2SetFMUstate", "setFMUstate"),
                   "free": ("fmi2FreeFMUstate", "freeFMUstate"),
                   "serialize": ("fmi2SerializeFMUstate", "serializeFMUstate"),
                   "deserialize": ("fmi2DeSerializeFMUstate", "deSerializeFMUstate")}
    STATE_FLAGS = ("canGetAndSetFMUstate", "canSerializeFMUstate")

    def _need(self, flag: bool, what: str) -> None:
        if not flag:
            raise FmuError(self.instance_name, what, self.time,
                           [f"the modelDescription of {self.path.name} does not declare "
                            f"{self.STATE_FLAGS[1] if 'erialize' in what else self.STATE_FLAGS[0]}"])

    def _own(self, state: "FmuState", what: str) -> None:
        if not isinstance(state, FmuState) or state.owner is not self:
            raise ValueError(f"{what}: the state does not belong to FMU instance {self.instance_name!r}")
        if state.freed:
            raise ValueError(f"{what}: the state was already freed")

    def _state_call(self, key: str, *args):
        name, method = self.STATE_CALLS[key]
        return self._call(name, getattr(self._fmu, method), *args)

    def get_state(self) -> FmuState:
        """Get the FMU state: a snapshot of the whole internal state (and the communication time)."""
        self._need(self.can_get_and_set_state, self.STATE_CALLS["get"][0])
        st = FmuState(self, self._state_call("get"), self.time)
        self._states.append(st)
        return st

    def set_state(self, state: FmuState) -> None:
        """Set the FMU state: go back to `state` (which stays valid and may be set again)."""
        what = self.STATE_CALLS["set"][0]
        self._need(self.can_get_and_set_state, what)
        self._own(state, what)
        self._state_call("set", state.handle)
        if state.time is not None:
            self.time = state.time

    def free_state(self, state: FmuState) -> None:
        self._own(state, self.STATE_CALLS["free"][0])
        handle, state.handle = state.handle, None
        if state in self._states:
            self._states.remove(state)
        self._state_call("free", handle)

    def serialize_state(self, state: FmuState) -> bytes:
        """The state as bytes (fmi2SerializedFMUstateSize + fmi2SerializeFMUstate in FMI 2.0)."""
        what = self.STATE_CALLS["serialize"][0]
        self._need(self.can_serialize_state, what)
        self._own(state, what)
        return bytes(self._state_call("serialize", state.handle))

    def deserialize_state(self, data: bytes, time: Optional[float] = None) -> FmuState:
        """A state from serialize_state bytes (of this or another instance of the same FMU); pass
        it to set_state. `time` is what set_state will set self.time to (a serialized state does
        not carry the master's clock)."""
        self._need(self.can_serialize_state, self.STATE_CALLS["deserialize"][0])
        st = FmuState(self, self._state_call("deserialize", bytes(data)), time)
        self._states.append(st)
        return st
