"""A fixed-step co-simulation master over fmpy, generic in its components and connections.

Per communication step k (t_k = t0 + k*h, from the integer k, never accumulated):
- "gauss-seidel" (default): components in the given order get their inputs from the outputs
  available now, so with a controller (direct feedthrough) ordered before the plant the loop
  is: plant state x(t_k) -> controller -> u(t_k) -> plant over [t_k, t_k + h]. No hidden delay.
- "jacobi": every input is taken from the outputs read before any input of step k is set (the
  scheme of fmpy's SSP master and libcosim); a direct-feedthrough path gets one step of delay.
Then one row is recorded at t_k and every component steps from t_k to t_k + h.

One result format: a NumPy structured array, `time` first, then `component.variable` fields.

Ctrl-C: while `run` is active in the main thread, a first SIGINT only sets STOP.requested; the
loop polls it once per step and raises Interrupted with the rows recorded so far. A second
SIGINT kills the process. (Python's default KeyboardInterrupt would be raised wherever the
interpreter happens to be, usually inside an FMU's Python code or a ctypes callback, where
pythonfmu turns it into fmi2Fatal and the run looks failed.)
"""
from __future__ import annotations

import logging
import math
import numbers
import os
import signal
import threading
from ctypes import POINTER, addressof, c_int, cast
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable, Iterator, Mapping, Optional, Sequence

import numpy as np

from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from .. import sigint
from .fmuinstance import FmuError, FmuInstance
from .fmuinstance3 import open_instance  # FmuInstance or FmuInstance3 by the file's fmiVersion

COUPLINGS = ("gauss-seidel", "jacobi")
# Largest result array run() preallocates (rows x recorded variables x 8 bytes); a smaller
# step than this allows is refused before the run instead of exhausting memory.
MAX_RESULT_BYTES = 2e9

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Connection:
    """src 'component.variable' (an output) feeds dst 'component.variable' (an input)."""

    src: str
    dst: str


@dataclass(frozen=True)
class Limit:
    """A bound the run must respect: |component.variable| <= bound."""

    name: str
    bound: float
    why: str = "out of bounds"


class SimulationError(RuntimeError):
    """The run stopped early. `result` holds every row recorded up to the failure."""

    def __init__(self, message: str, *, time: float, result: np.ndarray, channel: Optional[str] = None):
        super().__init__(message)
        self.time = time
        self.result = result
        self.channel = channel


class Interrupted(KeyboardInterrupt):
    """The run was stopped on request (Ctrl-C) between two steps. `result` holds every row
    recorded up to then; `time` is the last recorded time (None when no row was recorded).
    A KeyboardInterrupt, so code that does not know it still stops."""

    def __init__(self, message: str, *, time: Optional[float], result: np.ndarray):
        super().__init__(message)
        self.time = time
        self.result = result


class FmuFileError(ValueError):
    """An FMU file that cannot be opened (missing, truncated, corrupt, not an FMU)."""


class _StopFlag:
    __slots__ = ("requested",)

    def __init__(self):
        self.requested = False


STOP = _StopFlag()  # set by deferred_sigint's handler, polled by the master once per step


@contextmanager
def deferred_sigint() -> Iterator[_StopFlag]:
    """Within the block, a first SIGINT sets STOP.requested (and nothing else); a second one
    kills the process with SIGINT at once. Nested blocks share the outer handler. Does nothing
    outside the main thread or when SIGINT already has a handler other than Python's default."""
    if (threading.current_thread() is not threading.main_thread()
            or not sigint.is_default(signal.getsignal(signal.SIGINT))):
        yield STOP
        return
    sigint.raise_if_pending()  # a Ctrl-C that C code swallowed before the run: no run

    def handler(signum, frame):
        if STOP.requested:  # the second Ctrl-C: no more waiting for the step to end
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGINT)
            return
        STOP.requested = True

    STOP.requested = False
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield STOP
    finally:
        signal.signal(signal.SIGINT, previous)
        pending, STOP.requested = STOP.requested, False
    if pending:  # arrived after the last poll (e.g. while the FMUs were freed): not lost
        raise KeyboardInterrupt


@dataclass
class Component:
    name: str
    path: str
    parameters: Mapping[str, object] = field(default_factory=dict)


def _split(name: str) -> tuple[str, str]:
    comp, _, var = name.partition(".")
    if not var:
        raise ValueError(f"{name!r} must be 'component.variable'")
    return comp, var


class _Typed:
    """The variables of one instance grouped by FMI type for one get call per type.

    Integer and Boolean go through the raw fmi2GetInteger/fmi2GetBoolean into preallocated
    ctypes arrays (fmpy's wrappers build two ctypes arrays and a list at every call), with the
    checks of FmuInstance._call: the status, and any error the FMU logged."""

    def __init__(self, inst: FmuInstance, names: Sequence[str]):
        self.inst = inst
        self.names = list(names)
        fmu = inst._fmu
        self.groups = []  # (type, vrs, positions, call)
        for typ in ("Real", "Integer", "Boolean"):
            pos = [i for i, n in enumerate(self.names) if _type_of(inst, n) == typ]
            if pos:
                if typ == "Real":
                    vrs = inst.vr_array([self.names[i] for i in pos])
                    call = None
                else:
                    vrs = (fmi2ValueReference * len(pos))(*(inst.vr(self.names[i]) for i in pos))
                    if hasattr(inst, "typed_getter"):  # FmuInstance3: fmi3 types and nValues
                        fn, buf, fname = inst.typed_getter(typ, len(pos))
                    else:
                        fname = f"fmi2Get{typ}"
                        fn, buf = fmu._functions[fname], (c_int * len(pos))()  # both C int
                    call = (fn, fmu.component, vrs, len(pos), buf, fname)
                self.groups.append((typ, vrs, pos, call))

    def read_into(self, out: np.ndarray, cols: Sequence[int]) -> None:
        """out[cols[i]] = value of names[i]."""
        inst = self.inst
        for typ, vrs, pos, call in self.groups:
            if call is None:
                vals = inst.get_vrs(vrs)
            else:
                fn, comp, vrs, n, buf, fname = call
                m = len(inst.messages)
                status = fn(comp, vrs, n, buf)
                if status > 1:
                    raise inst._fail(fname, status, m)
                if len(inst.messages) != m and any(st >= 3 for st, _, _ in inst.messages[m:]):
                    raise inst._fail(fname, 3, m)  # logged an error: failed (FmuInstance._call)
                vals = buf
            for p, v in zip(pos, vals):
                out[cols[p]] = v


def _type_of(inst: FmuInstance, name: str) -> str:
    inst.vr(name)  # KeyError with close matches
    return inst.variables[name].type


_SETTABLE = ("parameter", "input")


def typed_parameters(component: str, variables: Mapping[str, object],
                     params: Mapping[str, object]) -> dict[str, object]:
    """Check parameter overrides against the FMU's modelDescription variables and convert them
    to their FMI type (a CLI's strings included). ValueError names component.name, the value,
    the variable's type and its description, which states the valid range."""
    out = {}
    for name, value in params.items():
        v = variables.get(name)
        if v is None:
            continue  # FmuInstance.vr raises the KeyError with close matches
        what = f"{component}.{name} is {'an' if v.type[0] in 'IE' else 'a'} {v.type} {v.causality}" + (
            f" ({v.description})" if v.description else "")
        if v.causality not in _SETTABLE:
            raise ValueError(f"{component}.{name} = {value!r}: {what}; only parameters and inputs can be set")
        number = _number(value)
        if v.type == "Real":
            if number is None:
                raise ValueError(f"{component}.{name} = {value!r} is not a number: {what}")
            value = float(number)
        elif v.type in ("Integer", "Enumeration"):
            if number is None or not math.isfinite(number) or not float(number).is_integer():
                raise ValueError(f"{component}.{name} = {value!r} is not an integer: {what}")
            if not -2**31 <= int(number) < 2**31:
                raise ValueError(f"{component}.{name} = {value!r} is outside the range of an FMI Integer "
                                 f"[-2**31, 2**31): {what}")
            value = int(number)
        elif v.type == "Boolean":
            text = str(value).strip().lower()
            if isinstance(value, bool):
                pass
            elif text in ("true", "1"):
                value = True
            elif text in ("false", "0"):
                value = False
            else:
                raise ValueError(f"{component}.{name} = {value!r} is not a Boolean (true or false): {what}")
        elif v.type == "String":
            value = str(value)
        out[name] = value
    return {**params, **out}


def fmu_file_error(path, component: str, e: Exception) -> FmuFileError:
    """The FmuFileError for an exception raised while opening the FMU file `path`."""
    if isinstance(e, FileNotFoundError):
        return FmuFileError(f"FMU file {path} of component {component!r} does not exist")
    kind = type(e).__name__ if type(e).__module__ == "builtins" else f"{type(e).__module__}.{type(e).__name__}"
    return FmuFileError(f"FMU file {path} of component {component!r} is not a readable FMU "
                        f"(truncated or corrupt? rebuild it): {kind}: {e}")


def _number(value):
    """value as a real number (numpy scalars and numeric text included), None if it is none;
    bool is not a number here."""
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, numbers.Real):
        return value
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return None
    return None


def _open(c: "Component") -> FmuInstance:
    """FmuInstance(c.path), with an error that names the file when it is not a readable FMU."""
    try:
        return open_instance(c.path, instance_name=c.name)
    except (FmuError, KeyboardInterrupt):
        raise
    except Exception as e:  # zipfile.BadZipFile, a missing or malformed modelDescription.xml, ...
        raise fmu_file_error(c.path, c.name, e) from None


class InstancePool:
    """Instances kept alive between runs of one process, one per (FMU file, component name):
    a run takes the pooled instance and resets it (fmi2Reset, FmuInstance.reset) instead of
    extracting and instantiating the FMU again (0.07 to 0.12 s per run of the two FMUs in a
    campaign worker, against 7 to 9 ms for the two resets), and gives it back when it ended
    without an FMU error. An
    instance that failed or was interrupted is closed instead, and the next run opens a new one.
    close() frees every pooled instance."""

    def __init__(self):
        self._idle: dict[tuple[str, str], FmuInstance] = {}

    def __len__(self) -> int:
        return len(self._idle)

    def take(self, c: "Component") -> Optional[FmuInstance]:
        """The pooled instance of c, reset (removed from the pool), or None."""
        inst = self._idle.pop((str(c.path), c.name), None)
        if inst is not None:
            try:
                inst.reset()
            except (FmuError, ValueError) as e:  # the run opens a new instance instead
                log.warning("pooled instance of %s could not be reset (%s); opening a new one", c.name, e)
                inst.close()
                return None
        return inst

    def give_back(self, c: "Component", inst: FmuInstance) -> None:
        key = (str(c.path), c.name)
        old = self._idle.pop(key, None)
        if old is not None and old is not inst:
            old.close()
        inst.park()
        self._idle[key] = inst

    def close(self) -> None:
        idle, self._idle = self._idle, {}
        for inst in idle.values():
            inst.close()


def check_step(h: float) -> None:
    """A communication step must be a positive finite number of seconds."""
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ValueError(f"step h = {h!r} s is outside the valid range (0, inf)")


def check_grid(t0: float, t_stop: float, h: float) -> int:
    """The number of steps of h from t0 to t_stop; ValueError naming the value and the valid range
    when h is not a positive finite step or t_stop not a whole number of steps after t0."""
    check_step(h)
    if not (math.isfinite(t_stop) and t_stop > t0):
        raise ValueError(f"stop time t_stop = {t_stop!r} s must be finite and > t0 = {t0!r} s")
    n_steps = int(round((t_stop - t0) / h))
    if n_steps < 1 or abs(t0 + n_steps * h - t_stop) > 1e-9 * max(1.0, abs(t_stop)):
        k = max(n_steps, 1)
        raise ValueError(f"stop time {t_stop:g} s is not a whole number of steps h = {h:g} s from t0 = {t0:g} s: "
                         f"the valid stop times are t0 + k h, k >= 1, e.g. {t0 + k * h:.12g} s")
    return n_steps


def check_result_size(n_steps: int, h: float, n_columns: int) -> None:
    """ValueError when recording n_columns variables over n_steps + 1 rows would pass
    MAX_RESULT_BYTES, with the range of h that fits."""
    need = 8.0 * (n_steps + 1) * n_columns
    if need > MAX_RESULT_BYTES:
        h_min = 8.0 * n_columns * n_steps * h / MAX_RESULT_BYTES
        steps = str(n_steps) if n_steps < 10 ** 12 else f"{float(n_steps):.3g}"
        raise ValueError(
            f"step h = {h:g} s over {n_steps * h:g} s is {steps} steps; recording {n_columns} "
            f"variables that needs {need / 1e9:.3g} GB, more than the {MAX_RESULT_BYTES / 1e9:g} GB limit: "
            f"the valid range for this run is h >= {h_min:.3g} s (or a shorter run, or fewer variables)")


def run(components: Sequence[Component], connections: Sequence[Connection], *, t_stop: float, h: float,
        t0: float = 0.0, record: Optional[Sequence[str]] = None,
        external: Optional[Callable[[float], Mapping[str, float]]] = None,
        limits: Sequence[Limit] = (), coupling: str = "gauss-seidel",
        progress: Optional[Callable[[int, int], None]] = None,
        pool: Optional[InstancePool] = None) -> np.ndarray:
    """Co-simulate `components` (stepped in the given order) and return the structured result.

    external(t) returns values for inputs not driven by a connection (e.g. a reference), by
    'component.variable', with the same keys at every t. record defaults to every output of every component. Raises
    SimulationError (with the partial result) when an FMU fails or a limit is crossed. With a
    pool, the instances are taken from it (reset) and given back to it after a run that ended
    without an FMU error (a crossed limit included)."""
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling = {coupling!r} is not one of {COUPLINGS}")
    n_steps = check_grid(t0, t_stop, h)

    insts: dict[str, FmuInstance] = {}
    reusable = False
    with deferred_sigint():
        try:
            out = _run(components, connections, insts, t0, t_stop, h, n_steps, record, external, limits,
                       coupling, progress, pool)
            reusable = True
            return out
        except SimulationError as e:
            reusable = e.channel is not None  # a crossed limit; not an FMU that failed
            raise
        finally:
            for c in components:
                inst = insts.get(c.name)
                if inst is None:
                    continue
                if pool is not None and reusable and not inst._fatal:
                    pool.give_back(c, inst)
                else:
                    inst.close()


def _run(components, connections, insts, t0, t_stop, h, n_steps, record, external, limits, coupling, progress,
         pool=None):
    for c in components:
        inst = pool.take(c) if pool is not None else None
        fresh = inst is None
        if fresh:
            inst = _open(c)
        insts[c.name] = inst
        params = typed_parameters(c.name, inst.variables, c.parameters) if c.parameters else None
        if fresh:
            inst.instantiate()
        inst.setup(start_time=t0, stop_time=t_stop)
        inst.enter_init()
        if params:
            inst.set_parameters(params)
        if coupling != "jacobi":
            inst.exit_init()
    if coupling == "jacobi":
        # Jacobi takes every input from outputs read before any input is set, and at t0
        # there is no earlier step: without this, the first outputs of a direct-feedthrough
        # component are computed from its inputs' start values (the controller then
        # starts its filters from a vehicle at the origin). So, as libcosim does, propagate
        # the initial values in initialization mode (one Jacobi sweep per component).
        _propagate_initial_values(insts, connections, external, t0, sweeps=len(components))
        for c in components:
            insts[c.name].exit_init()
    return _loop(components, insts, connections, t0, h, n_steps, record, external, limits, coupling, progress)


def _loop(components, insts, connections, t0, h, n_steps, record, external, limits, coupling, progress):
    order = [c.name for c in components]
    for conn in connections:
        for end in (conn.src, conn.dst):
            comp, var = _split(end)
            if comp not in insts:
                raise KeyError(f"connection {conn.src} -> {conn.dst}: no component {comp!r}")
            insts[comp].vr(var)
    # external inputs (same keys at every t) go into the same fmi2SetReal call as the connections
    ext_keys = {name: [] for name in order}
    for key in (external(t0) if external is not None else ()):
        comp, var = _split(key)
        if comp not in insts:
            raise KeyError(f"external input {key!r}: no component {comp!r}")
        ext_keys[comp].append(key)

    if record is None:
        record = [f"{c}.{v.name}" for c in order for v in insts[c].model_description.modelVariables
                  if v.causality == "output"]
    # a limit is checked on its recorded column: record every limit's signal, whatever was asked
    record = list(dict.fromkeys([*record, *(lim.name for lim in limits)]))
    rec_by_comp: dict[str, list[str]] = {}
    for r in record:
        comp, var = _split(r)
        if comp not in insts:
            raise KeyError(f"record {r!r}: no component {comp!r}")
        rec_by_comp.setdefault(comp, []).append(var)
    columns = [f"{c}.{n}" for c, names in rec_by_comp.items() for n in names]
    for c, names in rec_by_comp.items():
        for n in names:
            _type_of(insts[c], n)  # KeyError with close matches
    check_result_size(n_steps, h, len(columns))
    log.debug("%d steps of h = %g s (%s), recording %d variables", n_steps, h, coupling, len(columns))
    plan = _StepPlan(insts, order, connections, ext_keys, rec_by_comp, coupling)
    data = np.full((n_steps + 1, len(columns)), np.nan)
    times = t0 + h * np.arange(n_steps + 1)

    lim_idx = [(columns.index(l.name), l) for l in limits]  # every limit is recorded (above)
    lim_cols = np.array([j for j, _ in lim_idx], dtype=np.intp)
    lim_bounds = np.array([l.bound for _, l in lim_idx], dtype=float)
    lim_vals = np.empty(len(lim_idx))
    lim_ok = np.empty(len(lim_idx), dtype=bool)

    def result(rows: int) -> np.ndarray:
        dtype = [("time", "f8")] + [(c, "f8") for c in columns]
        out = np.empty(rows, dtype=dtype)
        out["time"] = times[:rows]
        for j, c in enumerate(columns):
            out[c] = data[:rows, j]
        return out

    def fail(msg: str, t: float, rows: int, channel=None):
        return SimulationError(msg, time=t, result=result(rows), channel=channel)

    def interrupted(rows: int) -> Interrupted:
        t_last = float(times[rows - 1]) if rows else None
        at = "before the first step" if t_last is None else f"after t = {t_last:g} s"
        return Interrupted(f"interrupted {at} ({rows} of {n_steps + 1} rows recorded)",
                           time=t_last, result=result(rows))

    # the loop below only indexes these: no attribute look-ups, no conversions to Python floats
    stages, ext_writes, tail_reads = plan.stages, plan.ext_writes, plan.tail_reads
    work, work_np, rec_pos, rec_cols, others = plan.work, plan.work_np, plan.rec_pos, plan.rec_cols, plan.others
    all_real = rec_cols is None
    steppers = [(insts[name], insts[name]._raw_do_step if _raw_ok(insts[name]) else
                 _via_methods(insts[name], "step", None, 0), insts[name]._fmu.component) for name in order]
    take_rec, less_equal, absolute = work_np.take, np.less_equal, np.absolute  # no np.take wrapper
    count_nonzero, n_lim = np.count_nonzero, len(lim_idx)
    stop = STOP
    k = 0
    rows = 0
    if stop.requested:
        raise interrupted(0)
    try:
        for k in range(n_steps + 1):
            t = t0 + k * h
            if external is not None:
                ext = external(t)
                for a, b, keys in ext_writes:
                    work[a:b] = [ext[key] for key in keys]
            for reads, sets in stages:
                for fn, comp, vrs, n, ptr, inst in reads:
                    m = len(inst.messages)
                    status = fn(comp, vrs, n, ptr)
                    if status > 1:
                        raise inst._fail("fmi2GetReal", status, m)
                for fn, comp, vrs, n, ptr, inst in sets:
                    m = len(inst.messages)
                    status = fn(comp, vrs, n, ptr)
                    if status > 1:
                        raise inst._fail("fmi2SetReal", status, m)
            for fn, comp, vrs, n, ptr, inst in tail_reads:
                m = len(inst.messages)
                status = fn(comp, vrs, n, ptr)
                if status > 1:
                    raise inst._fail("fmi2GetReal", status, m)
            row = data[k]
            if all_real:
                take_rec(rec_pos, out=row, mode="clip")  # indices valid by construction; no buffering
            else:
                row[rec_cols] = work_np[rec_pos]
                for reader, cols in others:
                    reader.read_into(row, cols)
            rows = k + 1
            if lim_idx:
                row.take(lim_cols, out=lim_vals, mode="clip")
                less_equal(absolute(lim_vals, out=lim_vals), lim_bounds, out=lim_ok)  # NaN: False
                if count_nonzero(lim_ok) != n_lim:  # not .all(): a ufunc reduce cost ~5 us per step
                    for j, lim in lim_idx:
                        v = row[j]
                        if not (abs(v) <= lim.bound):
                            raise fail(f"{lim.name} = {v:.6g} at t = {t:.6g} s: {lim.why} "
                                       f"(|{lim.name}| <= {lim.bound:g})", t, rows, channel=lim.name)
            if k == n_steps:
                break
            for inst, do_step, comp in steppers:
                inst.time = t
                m = len(inst.messages)
                status = do_step(comp, t, h, 1)
                if status > 1:
                    raise inst._fail("fmi2DoStep", status, m)
                inst.time = t + h
            if stop.requested:
                raise interrupted(rows)
            if progress is not None:
                progress(k + 1, n_steps)
    except FmuError as e:
        raise fail(f"{e}", t0 + k * h, rows) from None
    return result(n_steps + 1)


# FmuInstance's own methods; a subclass or a test that replaces one (to give the run another
# master's conventions) is called through the methods instead of the raw FMI functions.
_METHODS = {name: getattr(FmuInstance, name) for name in ("get_vrs", "set_vrs", "do_step")}


def _raw_ok(inst: FmuInstance) -> bool:
    return all(getattr(type(inst), name) is fn for name, fn in _METHODS.items())


def _via_methods(inst: FmuInstance, kind: str, work, off: int):
    """A raw-call stand-in (same arguments, returns fmi2OK) that goes through inst's methods."""
    if kind == "get":
        def fn(comp, vrs, n, ptr):
            work[off:off + n] = inst.get_vrs(vrs)
            return 0
    elif kind == "set":
        def fn(comp, vrs, n, ptr):
            inst.set_vrs(vrs, work[off:off + n])
            return 0
    else:
        def fn(comp, t, h, _no_set_prior):
            inst.do_step(t, h)
            return 0
    return fn


def _depends_on_no_input(inst: FmuInstance) -> set[str]:
    """Names of the outputs whose modelDescription declares no direct dependency on any input
    (dependencies=""); a missing attribute means "depends on every input"."""
    out = set()
    for u in inst.model_description.outputs:
        if u.dependencies is not None and len(u.dependencies) == 0:
            out.add(u.variable.name)
    return out


class _StepPlan:
    """One communication step as flat lists of raw FMI calls over one ctypes double array.

    Per destination component D (in the order of the step) one slice of the work array holds
    D's inputs: first the external ones, then those of each source component C, which one
    fmi2GetReal of C writes there in place; D's fmi2SetReal takes the slice as it is. A recorded
    Real output rides along with a read of its component when that read sees what the old
    master recorded after all inputs were set: C's inputs are not set later in the step, or
    the output depends on no input (modelDescription dependencies=""). The last read of a
    slice may carry extra recorded outputs past its end. Every other recorded Real output is
    read once at the end of the step. Recording copies from the work array with one np.take."""

    def __init__(self, insts, order, connections, ext_keys, rec_by_comp, coupling):
        groups: dict[str, dict[str, list[tuple[str, str]]]] = {name: {} for name in order}
        for conn in connections:
            sc, sv = _split(conn.src)
            dc, dv = _split(conn.dst)
            groups[dc].setdefault(sc, []).append((sv, dv))
        dests = [name for name in order if groups[name] or ext_keys[name]]
        stage_of = {name: i for i, name in enumerate(dests)}  # when each component's inputs are set
        jacobi = coupling == "jacobi"
        pending = {c: [n for n in names if _type_of(insts[c], n) == "Real"] for c, names in rec_by_comp.items()}
        free = {c: _depends_on_no_input(insts[c]) for c in pending}
        where: dict[tuple[str, str], int] = {}  # (component, recorded variable) -> work index
        size = 0

        def final(c, n, i):  # does a read before the set of stage i see the end-of-step value?
            return c not in stage_of or n in free[c] or (not jacobi and stage_of[c] < i)

        specs = []  # per stage: (reads, set) as (kind, instance, names, offset)
        self.ext_writes = []
        for i, d in enumerate(dests):
            def extras_of(item):
                c, pairs = item
                src = {sv for sv, _ in pairs}
                return [n for n in pending.get(c, ()) if n not in src and final(c, n, i)]

            srcs = sorted(groups[d].items(), key=lambda item: bool(extras_of(item)))  # stable
            start = size
            keys = ext_keys[d]
            d_vars = [_split(k)[1] for k in keys]
            if keys:
                self.ext_writes.append((size, size + len(keys), list(keys)))
                size += len(keys)
            reads = []
            for j, (c, pairs) in enumerate(srcs):
                names = [sv for sv, _ in pairs] + (extras_of((c, pairs)) if j == len(srcs) - 1 else [])
                for q, n in enumerate(names):
                    if n in pending.get(c, ()) and final(c, n, i):
                        where[(c, n)] = size + q
                        pending[c].remove(n)
                reads.append(("get", insts[c], names, size))
                d_vars += [dv for _, dv in pairs]
                size += len(names)
            specs.append((reads, ("set", insts[d], d_vars, start)))
        tail = []
        for c, names in pending.items():
            if names:
                tail.append(("get", insts[c], list(names), size))
                where.update({(c, n): size + q for q, n in enumerate(names)})
                size += len(names)

        self.work = work = (fmi2Real * max(size, 1))()
        self.work_np = np.frombuffer(work, dtype=np.float64)
        base = addressof(work)

        def call(spec):
            kind, inst, names, off = spec
            ptr = cast(base + 8 * off, POINTER(fmi2Real))  # work keeps the memory alive
            if _raw_ok(inst):
                fn = inst._raw_get_real if kind == "get" else inst._raw_set_real
            else:
                fn = _via_methods(inst, kind, work, off)
            return (fn, inst._fmu.component, inst.vr_array(names), len(names), ptr, inst)

        self.stages = [([call(r) for r in reads], [call(st)]) for reads, st in specs]
        if jacobi:  # every read before any input is set
            self.stages = [([r for rs, _ in self.stages for r in rs], [s for _, ss in self.stages for s in ss])]
        self.tail_reads = [call(r) for r in tail]
        # result columns: the Real ones from the work array, the others (Integer, Boolean) per call
        pos, cols, self.others = [], [], []
        j = 0
        for c, names in rec_by_comp.items():
            others = []
            for n in names:
                if (c, n) in where:
                    pos.append(where[(c, n)])
                    cols.append(j)
                else:
                    others.append((n, j))
                j += 1
            if others:
                self.others.append((_Typed(insts[c], [n for n, _ in others]), [jj for _, jj in others]))
        self.rec_pos = np.array(pos, dtype=np.intp)
        self.rec_cols = np.array(cols, dtype=np.intp) if self.others else None


def _propagate_initial_values(insts, connections, external, t0, sweeps):
    """Jacobi sweeps of the connections (and external(t0)) in initialization mode."""
    by_dst: dict[str, tuple[list[str], list[tuple[str, str]]]] = {}
    for conn in connections:
        dc, dv = _split(conn.dst)
        by_dst.setdefault(dc, ([], []))[0].append(dv)
        by_dst[dc][1].append(_split(conn.src))
    ext = dict(external(t0)) if external is not None else {}
    for _ in range(sweeps):
        staged = []
        for dc, (dvs, srcs) in by_dst.items():
            vals = [insts[sc].get([sv])[0] for sc, sv in srcs]
            staged.append((dc, dvs, vals))
        for dc, dvs, vals in staged:
            insts[dc].set(dvs, vals)
        for key, value in ext.items():
            comp, var = _split(key)
            insts[comp].set([var], [value])
