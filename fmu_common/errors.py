"""How our FMUs report a refused call to the host: a true FMI status, without crashing it.

What pythonfmu 0.7.0's C++ layer does with what the slave returns (pythonfmu-export/src/pythonfmu/
PySlaveInstance.cpp and fmi2.cpp, read for this module and pinned by tests/test_fmu_plumbing.py):
- every FMI call returns fmi2OK unless the Python method raises. ``ExitInitializationMode``,
  ``SetFMUstate``, ``Terminate`` and the setters drop the return value; ``GetReal`` and the other
  getters copy whatever list comes back;
- the only other status is fmi2DoStep's: ``status = PyObject_IsTrue(f)``, False -> fmi2Discard;
- a Python exception goes to ``handle_py_exception``, which throws ``fatal_error``, so the call
  returns fmi2Fatal and the logger gets "Fatal py exception encountered: [<call>] ...\\n" +
  ``repr(exception)``. fmi2Error needs a C++ ``std::exception`` that is not ``fatal_error``, and
  no value the slave returns leads to one (the getters' ``PyList_GetItem`` / ``PyFloat_AsDouble``
  on a bad list leave a Python error pending and still return fmi2OK).
So the one true failure status a pythonfmu 0.7 slave can give is fmi2Fatal, by raising.

Why raising used to crash the host: ``handle_py_exception`` first calls ``cleanPyObject()``, which
does ``Py_XDECREF(pClass_); Py_XDECREF(pInstance_); Py_XDECREF(pMessages_);`` and does not reset
them; ``~PySlaveInstance`` (fmi2FreeInstance) calls ``cleanPyObject()`` again, and every later
call still uses ``pInstance_``. Each exception thus releases the slave's class, the slave and its
log queue (what ``_get_log_queue`` returned) once more than pythonfmu ever took. ``refuse`` gives
each of the three one reference back (``Py_IncRef``) before the exception leaves the slave, so
the books balance: the host may go on calling the instance, or free it, without a crash. Were
a later pythonfmu to stop releasing, the cost is one leaked slave per refusal, never a crash.

What ``cleanPyObject`` also does: it flushes the log queue with the exception still pending,
and the exception is then lost ("unknown error"). So a refusal logs nothing itself: it moves
whatever the call had queued into the exception's text, and the exception's repr() is that
text ("ValueError: controller parameter mu_1 = 2.0 is outside the valid range (0, 1)").

pythonfmu only forwards log messages when the host instantiated with loggingOn, so a refusal is
also written to the Python logger ``REFUSAL_LOGGER`` at ERROR level: with no logging configured
(fmpy's command line, fmpy.simulate_fmu) Python prints it on stderr. A host that reads the FMI
log itself (orchestration.fmi.fmuinstance) gives that logger a NullHandler.

Stdlib + pythonfmu only: this file is bundled inside the FMUs.
"""
from __future__ import annotations

import ctypes
import functools
import logging
import math

REFUSAL_LOGGER = "quadfmu.fmu_refusal"
_log = logging.getLogger(REFUSAL_LOGGER)

# The slave methods pythonfmu 0.7 calls on the instance, and the FMI call each one serves.
# (_fmu_state_to_bytes / _fmu_state_from_bytes are called on the class, with no instance whose
# references could be given back: they must never raise, see fmu_common/state.py.)
ENTRY_POINTS = {
    "setup_experiment": "fmi2SetupExperiment",
    "enter_initialization_mode": "fmi2EnterInitializationMode",
    "exit_initialization_mode": "fmi2ExitInitializationMode",
    "do_step": "fmi2DoStep",
    "terminate": "fmi2Terminate",
    "get_real": "fmi2GetReal", "get_integer": "fmi2GetInteger",
    "get_boolean": "fmi2GetBoolean", "get_string": "fmi2GetString",
    "set_real": "fmi2SetReal", "set_integer": "fmi2SetInteger",
    "set_boolean": "fmi2SetBoolean", "set_string": "fmi2SetString",
    "_get_fmu_state": "fmi2GetFMUstate",
    "_set_fmu_state": "fmi2SetFMUstate",
}

# Lifecycle phases (FMI 2.0 co-simulation state machine, as far as this FMU checks it).
INSTANTIATED, INITIALIZATION, STEP, TERMINATED = "instantiated", "initialization", "step", "terminated"


class FmiRefusal(Exception):
    """What an entry point raises into pythonfmu. pythonfmu logs repr(), so repr is the message."""

    def __repr__(self) -> str:
        return str(self)


def refuse(slave, call: str, error: BaseException) -> FmiRefusal:
    """The FmiRefusal to raise from entry point `call` (FMI name) for `error`; gives back the
    references pythonfmu's exception handler releases (see the top of this module), once per
    exception, and remembers the first failure (every later fmi2DoStep refuses with it)."""
    if isinstance(error, FmiRefusal) and getattr(error, "released_for", None) is slave:
        return error  # an inner entry point already accounted for it
    text = error if isinstance(error, FmiRefusal) else f"{type(error).__name__}: {error}"
    queue = slave.log_queue
    pending = [m.msg for m in queue]
    del queue[:]
    refusal = FmiRefusal("\n".join([*pending, str(text)]))
    refusal.released_for = slave
    if getattr(slave, "_failure", None) is None:
        slave._failure = str(text) if str(text).startswith(call) else f"{call}: {text}"
    _give_back_references(slave)
    _log.error("%s (instance %r): %s refused: %s", type(slave).__name__,
               getattr(slave, "instance_name", "?"), call, text)
    return refusal


def _give_back_references(slave) -> None:
    # the FMU runs in the host's interpreter, so ctypes.pythonapi is that interpreter's C API
    for obj in (type(slave), slave, slave._get_log_queue()):
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def _entry(method, call: str, check):
    if check is _check_step:
        return _step_entry(method)

    @functools.wraps(method)
    def entry(self, *args):
        try:
            if check is not None:
                check(self, *args)
            return method(self, *args)
        except BaseException as e:  # noqa: BLE001 - everything that leaves here reaches pythonfmu
            raise refuse(self, call, e) from None

    entry.fmi_call = call
    return entry


def _step_entry(method):
    """_entry for do_step, with _check_step's conditions inline (it runs at every step; the
    two calls it saves were a measurable part of a step): _check_step runs, and raises naming
    the problem, only when one of them fails."""
    isfinite = math.isfinite

    @functools.wraps(method)
    def entry(self, *args):
        try:
            t, h = args
            if (self._failure is not None or self._phase != STEP or not isfinite(t)
                    or not (isfinite(h) and h > 0.0)):
                _check_step(self, *args)
            return method(self, t, h)
        except BaseException as e:  # noqa: BLE001 - everything that leaves here reaches pythonfmu
            raise refuse(self, "fmi2DoStep", e) from None

    entry.fmi_call = "fmi2DoStep"
    return entry


class FmiGuard:
    """Mixin (put it first) for a pythonfmu Fmi2Slave: every entry point of ENTRY_POINTS turns an
    exception into an FmiRefusal (fmi2Fatal for the host, no crash), and the co-simulation
    lifecycle is checked: fmi2ExitInitializationMode once, before any step; fmi2DoStep only
    after it, before fmi2Terminate, with a finite time and a finite step size > 0, and never
    after a refusal. The adapter's own methods only do the work; they raise ValueError /
    ArithmeticError naming the value, and return True from do_step. A method that carries an
    ``fmi_call`` attribute is taken as guarded already (FastRealAccess.get_real / set_real call
    ``refuse`` inline: a wrapper's extra frame cost about 1 us per call)."""

    _phase = INSTANTIATED
    _failure = None  # "fmi2Xxx: <error>" of the first refusal

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for name, call in ENTRY_POINTS.items():
            method = getattr(cls, name, None)
            if method is None or getattr(method, "fmi_call", None) is not None:
                continue  # absent, or inherited already wrapped
            setattr(cls, name, _entry(method, call, _CHECKS.get(name)))
        for name, after in _AFTER.items():
            setattr(cls, name, _then(getattr(cls, name), after))

    @property
    def fmi_phase(self) -> str:
        return self._phase


def _then(entry, after):
    """Run `after(self)` once the wrapped entry point has succeeded (it is not re-wrapped)."""
    if getattr(entry, "fmi_then", None) is after:
        return entry

    @functools.wraps(entry)
    def done(self, *args):
        result = entry(self, *args)
        after(self)
        return result

    done.fmi_call, done.fmi_then = entry.fmi_call, after
    return done


def lifecycle_checks(fmi: str, instantiate: str, step_phase: str) -> dict:
    """The checks before the lifecycle calls of one FMI version, by slave method name. fmi: the
    calls' prefix ("fmi2", "fmi3"); instantiate: its instantiate call; step_phase: where its
    fmiXDoStep is valid. fmu_common/fmi3.py uses them for FMI 3.0."""

    def not_failed(slave, call: str) -> None:
        if slave._failure is not None:
            raise FmiRefusal(f"{call} after an earlier refusal ({slave._failure}); "
                             "the instance must be freed or reset")

    def check_enter(slave, *_):
        if slave._phase != INSTANTIATED:
            raise FmiRefusal(f"{fmi}EnterInitializationMode in the {slave._phase} phase "
                             f"(valid only once, after {instantiate})")

    def check_exit(slave, *_):
        not_failed(slave, f"{fmi}ExitInitializationMode")
        if slave._phase not in (INSTANTIATED, INITIALIZATION):
            raise FmiRefusal(f"{fmi}ExitInitializationMode in the {slave._phase} phase "
                             "(valid only once, in initialization mode)")

    def check_step(slave, current_time, step_size):
        not_failed(slave, f"{fmi}DoStep")
        if slave._phase != STEP:
            raise FmiRefusal(f"{fmi}DoStep in the {slave._phase} phase (valid only {step_phase})")
        if not math.isfinite(current_time):
            raise FmiRefusal(f"{fmi}DoStep: currentCommunicationPoint = {current_time!r} is not finite")
        if not (math.isfinite(step_size) and step_size > 0.0):
            raise FmiRefusal(f"{fmi}DoStep: communicationStepSize = {step_size!r} is outside the valid "
                             "range (0, inf)")

    return {"enter_initialization_mode": check_enter, "exit_initialization_mode": check_exit,
            "do_step": check_step}


_CHECKS = lifecycle_checks("fmi2", "fmi2Instantiate", "after fmi2ExitInitializationMode and before fmi2Terminate")
_check_step = _CHECKS["do_step"]  # _entry's fast path for fmi2DoStep


def _to(phase):
    def after(slave):
        slave._phase = phase
    return after


_AFTER = {"enter_initialization_mode": _to(INITIALIZATION), "exit_initialization_mode": _to(STEP),
          "terminate": _to(TERMINATED)}


def check_finite_inputs(slave, names, t: float) -> None:
    """ValueError naming the first input that is nan or inf (called from do_step: the setters
    refuse non-finite inputs already; this also covers values restored with an FMU state)."""
    for name in names:
        v = getattr(slave, name)
        if not math.isfinite(v):
            raise ValueError(f"input {name} = {v!r} at t = {t:g} s is not finite")
