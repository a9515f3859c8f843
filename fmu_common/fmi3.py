"""FMI 3.0 layer for pythonfmu3 slaves, over the FMI 2.0 adapters' tables and behaviour.

An FMI 3.0 adapter is its FMI 2.0 adapter with another FMI layer underneath (docs/FMI3.md):
- the same declarative `Var` table (fmu_common.variables, fmu_common.tables), registered here as
  pythonfmu3 Float64 / Int32 / Boolean / String variables with the same names, units,
  descriptions and order (so the same value references);
- the same behaviour: `share_behaviour` copies the FMI 2.0 adapter's own methods and computed
  outputs (properties) into the FMI 3.0 class, with FmiGuard's wrappers taken off, and
  `Fmi3Guard` wraps them again under their FMI 3.0 names;
- the same FMU state (fmu_common.state.FmuStateMixin, same kind): a state serialized by one
  version restores in the other.

What pythonfmu3 0.3.4's C++ layer does with a slave is pinned in docs/FMI3.md with file and line;
the parts this module relies on:
- a Python exception turns into fmi3Fatal through handle_py_exception, which releases the class,
  the instance and the log queue once more than it took, as pythonfmu 0.7 does; so every entry
  point raises through fmu_common.errors.refuse, which gives those references back;
- fmi3EnterInitializationMode drops its startTime: no Python method sees it (setup_experiment
  is never called), so the adapters keep their start time 0 until the first fmi3DoStep;
- fmi3DoStep copies only `status` and `terminateSimulation` from what do_step returns.

Stdlib + pythonfmu3 only: this file is bundled inside the FMUs (the FMI 2.0 ones never import it).
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Callable, Iterable, Optional, Tuple

from pythonfmu3 import Boolean, Dimension, Float64, Int32, String, Unit
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Variability

from .errors import _AFTER, INITIALIZATION, INSTANTIATED, _entry, _then, lifecycle_checks
from .variables import _COERCE, Var, _make_setter, base_unit_exponents, prepared_table

# The slave methods pythonfmu3 0.3.4 calls on an instance (PySlaveInstance.cpp), and their FMI call.
ENTRY_POINTS = {
    "enter_initialization_mode": "fmi3EnterInitializationMode",
    "exit_initialization_mode": "fmi3ExitInitializationMode",
    "do_step": "fmi3DoStep",
    "terminate": "fmi3Terminate",
    "get_float64": "fmi3GetFloat64", "get_int32": "fmi3GetInt32", "get_int64": "fmi3GetInt64",
    "get_uint64": "fmi3GetUInt64", "get_boolean": "fmi3GetBoolean", "get_string": "fmi3GetString",
    "set_float64": "fmi3SetFloat64", "set_int32": "fmi3SetInt32", "set_int64": "fmi3SetInt64",
    "set_uint64": "fmi3SetUInt64", "set_boolean": "fmi3SetBoolean", "set_string": "fmi3SetString",
    "_get_fmu_state": "fmi3GetFMUState",
    "_set_fmu_state": "fmi3SetFMUState",
}
# ... and the Model Exchange ones (wrapped where a class defines them)
ME_ENTRY_POINTS = {
    "get_continuous_states": "fmi3GetContinuousStates", "set_continuous_states": "fmi3SetContinuousStates",
    "get_continuous_state_derivatives": "fmi3GetContinuousStateDerivatives", "set_time": "fmi3SetTime",
    "update_discrete_states": "fmi3UpdateDiscreteStates",
}
_CLASSES = {"Real": Float64, "Integer": Int32, "Boolean": Boolean, "String": String}
TIME = "time"  # the independent variable FMI 3.0 requires


# ------------------------------------------------------------------ lifecycle guard

_CHECKS = lifecycle_checks("fmi3", "fmi3InstantiateCoSimulation",
                           "in step mode: after fmi3ExitInitializationMode and before fmi3Terminate")


class Fmi3Guard:
    """fmu_common.errors.FmiGuard for a pythonfmu3 slave (put it first): every entry point of
    ENTRY_POINTS turns an exception into an FmiRefusal (fmi3Fatal for the host, no crash, the
    references pythonfmu3 releases given back), and the co-simulation lifecycle is checked as
    in FMI 2.0 (pythonfmu3's C++ layer checks none of it)."""

    _phase = INSTANTIATED
    _failure = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        me = {k: v for k, v in ME_ENTRY_POINTS.items() if k in vars(cls)}
        for name, call in {**ENTRY_POINTS, **me}.items():
            method = getattr(cls, name, None)
            if method is None or getattr(method, "fmi_call", None) is not None:
                continue
            setattr(cls, name, _entry(method, call, _CHECKS.get(name)))
        for name, after in _AFTER.items():
            setattr(cls, name, _then(getattr(cls, name), after))

    @property
    def fmi_phase(self) -> str:
        return self._phase

    def _set_fmu_state(self, state):
        try:
            super()._set_fmu_state(state)
        except ValueError as e:  # FmuStateMixin names the FMI 2.0 call
            raise ValueError(str(e).replace("fmi2SetFMUstate", "fmi3SetFMUState")) from None


# ------------------------------------------------------------------ shared behaviour

def share_behaviour(fmi2_adapter: type, *, skip: Iterable[str] = ("__init__",)) -> dict:
    """The FMI 2.0 adapter's own methods, computed outputs and class constants, for the namespace
    of its FMI 3.0 class: functions defined in the adapter's body (FmiGuard's wrappers taken
    off), every property, and every plain class attribute. What the FMI 2.0 class inherits from
    its FMI layer (pythonfmu, FastRealAccess, FmuStateMixin) is not taken. __init__ is skipped:
    its zero-argument super() is bound to the FMI 2.0 class."""
    own = fmi2_adapter.__name__ + "."
    out = {}
    for name, value in vars(fmi2_adapter).items():
        if name in skip or name.startswith("__") or name == "_abc_impl":
            continue
        if isinstance(value, property):
            out[name] = value
        elif callable(value):
            fn = inspect.unwrap(value)
            if getattr(fn, "__qualname__", "").startswith(own):
                out[name] = fn
        elif not isinstance(value, (staticmethod, classmethod)):
            out[name] = value
    return out


# ------------------------------------------------------------------ variables

def units_of(table: Iterable[Var]) -> list:
    """pythonfmu3 Unit definitions for every unit a Real Var of the table uses."""
    units = []
    for u in sorted({v.unit for v in table if v.type == "Real" and v.unit}):
        exps, factor = base_unit_exponents(u)
        units.append(Unit(u, factor=factor, **exps))
    return units


def _make_fixed_setter(slave, var: Var, coerce):
    attr, name = var.attr, var.name

    def setter(value):
        phase = getattr(slave, "_phase", INSTANTIATED)
        if phase not in (INSTANTIATED, INITIALIZATION):
            raise ValueError(f"parameter {name} is fixed: it can be set only before "
                             f"fmi3ExitInitializationMode, not in the {phase} phase")
        setattr(slave, attr, coerce(value))
    return setter


def register_variables3(slave, table: Optional[Iterable[Var]] = None, *,
                        on_input_set: Optional[Callable[[str], None]] = None,
                        time: Callable[[], float]) -> None:
    """fmu_common.variables.register_variables for pythonfmu3: every Var of `table` (default
    ``slave.VARIABLES``), in order, then the independent variable `time` (read through `time`).
    Getters and setters are those of the FMI 2.0 registration (fmi3Set* of an output, or of a
    fixed parameter after initialization, is refused the same way)."""
    table = prepared_table(slave, table)
    for var in table:
        kwargs = dict(causality=Fmi3Causality[var.causality], variability=Fmi3Variability[var.variability],
                      description=var.description, getter=_getter(slave, var.attr))
        if var.initial is not None:
            kwargs["initial"] = Fmi3Initial[var.initial]
        if var.type == "Real" and var.unit:
            kwargs["unit"] = var.unit
        settable = var.causality in ("parameter", "input") and var.variability != "constant"
        setter = None
        if settable:
            if var.causality == "parameter" and var.variability == "fixed":
                setter = _make_fixed_setter(slave, var, _COERCE[var.type])
            else:
                notify = on_input_set if (var.causality == "input" or var.variability == "tunable") else None
                setter = _make_setter(slave, var, _COERCE[var.type], notify)
        kwargs["setter"] = setter
        sv = _CLASSES[var.type](var.name, **kwargs)
        slave.register_variable(sv)
        sv.setter = setter  # pythonfmu3 gives every variable with an attribute a setattr
    slave.register_variable(Float64(TIME, causality=Fmi3Causality.independent,
                                    variability=Fmi3Variability.continuous, unit="s",
                                    description="simulation time", getter=time))
    slave.register_units(units_of(table + [Var(TIME, "local", "continuous", "s", "")]))


@dataclass(frozen=True)
class ArrayVar:
    """An FMI 3.0 output array that gathers scalar outputs of the table, in order (so the array and
    the scalar names never disagree). An FMI 3.0 array has one unit and one variability, so the
    elements must share them: the 12-state vector (rad, m, rad/s, m/s) cannot be one array."""
    name: str
    elements: Tuple[str, ...]
    description: str


def register_arrays(slave, arrays: Iterable[ArrayVar], table: Optional[Iterable[Var]] = None) -> None:
    """Register each ArrayVar as one output array (<Dimension start="n"/>) read through the
    getters of its elements; refuses elements that are not outputs of one type, unit and variability."""
    by_name = {v.name: v for v in (slave.VARIABLES if table is None else table)}
    for array in arrays:
        elems = [by_name[e] for e in array.elements]
        kinds = {(v.causality, v.type, v.unit, v.variability) for v in elems}
        if len(kinds) != 1 or elems[0].causality != "output":
            raise ValueError(f"array {array.name!r}: its elements {array.elements} are not outputs of one "
                             f"type, unit and variability ({sorted(map(str, kinds))})")
        first = elems[0]
        getters = [_getter(slave, v.attr) for v in elems]
        kwargs = dict(causality=Fmi3Causality.output, variability=Fmi3Variability[first.variability],
                      initial=Fmi3Initial.calculated, description=array.description,
                      dimensions=[Dimension(start=str(len(elems)))],
                      getter=lambda getters=getters: [g() for g in getters])
        if first.type == "Real" and first.unit:
            kwargs["unit"] = first.unit
        sv = _CLASSES[first.type](array.name, **kwargs)
        slave.register_variable(sv)
        sv.setter = None


def _getter(slave, attr: str):
    prop = getattr(type(slave), attr, None)
    if isinstance(prop, property):
        fget = prop.fget
        return lambda: fget(slave)
    return lambda: getattr(slave, attr)


# ------------------------------------------------------------------ get / set by value reference

def describe_vr(slave, vr, type_name: str, call: str, settable: bool) -> str:
    var = slave.vars.get(vr) if isinstance(vr, int) else None
    if var is None:
        return (f"{call}: valueReference {vr!r} names no variable of this FMU "
                f"(valid: 0 .. {len(slave.vars) - 1})")
    actual = type(var).__name__
    if actual != type_name:
        return f"{call}: valueReference {vr} is {var.name!r}, of type {actual}, not {type_name}"
    return f"{call}: {var.name!r} (valueReference {vr}, causality {var.causality.name}) cannot be set"


class Fmi3Access:
    """fmi3Get/Set<Type> by value reference for a pythonfmu3 slave: a reference that names no
    variable of the type (or, for a set, nothing settable) is refused with a LookupError that says
    what it names; arrays are read element by element in row-major order."""

    def _vars_of(self, vrs, type_name: str, call: str, settable: bool = False):
        out = []
        for vr in vrs:
            var = self.vars.get(vr)
            if var is None or type(var).__name__ != type_name or (settable and var.setter is None):
                raise LookupError(describe_vr(self, vr, type_name, call, settable))
            out.append(var)
        return out

    def _get(self, vrs, type_name, call, coerce):
        values = []
        for var in self._vars_of(vrs, type_name, call):
            if getattr(var, "dimensions", None):
                values.extend(map(coerce, var.getter()))
            else:
                values.append(coerce(var.getter()))
        return values

    def _set(self, vrs, values, type_name, call):
        variables = self._vars_of(vrs, type_name, call, settable=True)
        if len(values) != len(variables):  # every settable variable of ours is a scalar
            raise ValueError(f"{call}: {len(values)} values for {len(variables)} value references")
        for var, value in zip(variables, values):  # values before a refused one stay set
            var.setter(value)

    def get_float64(self, vrs):
        return self._get(vrs, "Float64", "fmi3GetFloat64", float)

    def get_int32(self, vrs):
        return self._get(vrs, "Int32", "fmi3GetInt32", int)

    def get_int64(self, vrs):
        return self._get(vrs, "Int64", "fmi3GetInt64", int)

    def get_uint64(self, vrs):
        return self._get(vrs, "UInt64", "fmi3GetUInt64", int)

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean", "fmi3GetBoolean", bool)

    def get_string(self, vrs):
        return self._get(vrs, "String", "fmi3GetString", str)

    def set_float64(self, vrs, values):
        self._set(vrs, values, "Float64", "fmi3SetFloat64")

    def set_int32(self, vrs, values):
        self._set(vrs, values, "Int32", "fmi3SetInt32")

    def set_int64(self, vrs, values):
        self._set(vrs, values, "Int64", "fmi3SetInt64")

    def set_uint64(self, vrs, values):
        self._set(vrs, values, "UInt64", "fmi3SetUInt64")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean", "fmi3SetBoolean")

    def set_string(self, vrs, values):
        self._set(vrs, values, "String", "fmi3SetString")

