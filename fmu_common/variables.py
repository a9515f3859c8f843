"""Declarative FMI 2 variable tables and their registration on a pythonfmu slave.

An adapter declares its interface once, as a class attribute::

    class PlantAdapter(Fmi2Slave):
        VARIABLES = [
            Var("mass", "parameter", "fixed", "kg", "vehicle mass", start=1.2),
            Var("thrust", "input", "continuous", "N", "total thrust", start=0.0),
            Var("pos.z", "output", "continuous", "m", "altitude"),
        ]
        def __init__(self, **kw):
            super().__init__(**kw)
            register_variables(self, self.VARIABLES)

The same table is read by orchestration/fmi/fmubuild.py to post-process the
modelDescription (units, dependencies, InitialUnknowns), so this module is the
single source of truth for the interface.

Stdlib + pythonfmu only: this file is bundled inside the FMUs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from operator import attrgetter, itemgetter
from typing import Any, Callable, Iterable, Mapping, Optional, Tuple

from .errors import INITIALIZATION, INSTANTIATED, refuse

CAUSALITIES = ("parameter", "input", "output", "local")
VARIABILITIES = ("fixed", "tunable", "continuous", "discrete", "constant")
TYPES = ("Real", "Integer", "Boolean", "String")

# Order of the exponent attributes of FMI 2 <BaseUnit>.
BASE_UNIT_NAMES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# unit name -> (BaseUnit exponents, factor). Only units listed here may be used
# in a Var: the build step needs the exponents to write <UnitDefinitions>, and
# an unknown string is more likely a typo than a new unit.
SI_UNITS: dict[str, Tuple[dict[str, int], float]] = {
    "1": ({}, 1.0),
    "m": ({"m": 1}, 1.0),
    "m2": ({"m": 2}, 1.0),
    "m3": ({"m": 3}, 1.0),
    "m/s": ({"m": 1, "s": -1}, 1.0),
    "m/s2": ({"m": 1, "s": -2}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "deg": ({"rad": 1}, math.pi / 180.0),
    "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "rad/s2": ({"rad": 1, "s": -2}, 1.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "N/m": ({"kg": 1, "s": -2}, 1.0),
    "N.s/m": ({"kg": 1, "s": -1}, 1.0),
    "N.s2": ({"kg": 1, "m": 1}, 1.0),          # thrust coeff. per (rad/s)^2 (rad dropped)
    "N.m.s2": ({"kg": 1, "m": 2}, 1.0),        # torque coeff. per (rad/s)^2
    "kg": ({"kg": 1}, 1.0),
    "kg.m2": ({"kg": 1, "m": 2}, 1.0),
    "kg/m3": ({"kg": 1, "m": -3}, 1.0),
    "s": ({"s": 1}, 1.0),
    "1/s": ({"s": -1}, 1.0),
    "Hz": ({"s": -1}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0),
    "A": ({"A": 1}, 1.0),
    "K": ({"K": 1}, 1.0),
}


def base_unit_exponents(unit: str) -> Tuple[dict[str, int], float]:
    """(exponents, factor) for a unit of SI_UNITS; KeyError names the known units."""
    try:
        return SI_UNITS[unit]
    except KeyError:
        raise KeyError(f"unit {unit!r} is not in fmu_common.variables.SI_UNITS "
                       f"(known: {', '.join(sorted(SI_UNITS))})") from None


@dataclass(frozen=True)
class Var:
    """One FMI scalar variable. See module docstring."""
    name: str
    causality: str
    variability: str
    unit: Optional[str]
    description: str
    start: Any = None
    attr: Optional[str] = None
    type: str = "Real"
    # Outputs only: names of inputs this output depends on *directly* within a
    # communication point (direct feedthrough). None = depends on state only.
    depends_on: Optional[Tuple[str, ...]] = None

    def __post_init__(self):
        if self.causality not in CAUSALITIES:
            raise ValueError(f"{self.name}: causality {self.causality!r} not in {CAUSALITIES}")
        if self.variability not in VARIABILITIES:
            raise ValueError(f"{self.name}: variability {self.variability!r} not in {VARIABILITIES}")
        if self.type not in TYPES:
            raise ValueError(f"{self.name}: type {self.type!r} not in {TYPES}")
        if self.type != "Real" and self.variability == "continuous":
            raise ValueError(f"{self.name}: only Real variables may be continuous (FMI 2)")
        if self.causality == "parameter" and self.variability not in ("fixed", "tunable"):
            raise ValueError(f"{self.name}: a parameter must be fixed or tunable")
        if self.causality == "input" and self.variability not in ("continuous", "discrete"):
            raise ValueError(f"{self.name}: an input must be continuous or discrete")
        if self.causality in ("parameter", "input") and self.start is None:
            raise ValueError(f"{self.name}: {self.causality}s need a start value (FMI 2)")
        if self.type == "Real" and self.unit is not None:
            base_unit_exponents(self.unit)  # raises on unknown unit
        elif self.type != "Real" and self.unit is not None:
            raise ValueError(f"{self.name}: only Real variables carry a unit")
        if self.depends_on is not None:
            if self.causality != "output":
                raise ValueError(f"{self.name}: depends_on is only meaningful for outputs")
            # accept a list for convenience but keep the dataclass hashable
            object.__setattr__(self, "depends_on", tuple(self.depends_on))
        if self.attr is None:
            object.__setattr__(self, "attr", self.name.replace(".", "_"))

    @property
    def initial(self) -> Optional[str]:
        """The FMI 2 `initial` attribute we declare (None = leave it out).

        Table from FMI 2.0.x section 2.2.7: parameters are "exact"; inputs and
        constants must not carry `initial`; outputs/locals are "calculated"
        (the FMI default, written out explicitly so the tables are
        unambiguous) unless a start value is given for a continuous/discrete
        one, which makes it "exact". Fixed/tunable locals may not be "exact".
        """
        if self.variability == "constant" or self.causality == "input":
            return None
        if self.causality == "parameter":
            return "exact"
        if self.start is not None and self.variability in ("continuous", "discrete"):
            return "exact"
        return "calculated"


_DEFAULTS = {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}
_COERCE = {"Real": float, "Integer": int, "Boolean": bool, "String": str}


def prepared_table(slave, table: Optional[Iterable[Var]]) -> list[Var]:
    """`table` (default ``slave.VARIABLES``) as a list, its names checked unique, with every
    attribute the slave lacks created from ``var.start`` (or the type's zero), so the FMU can
    always be described (FMI 2.0 and 3.0 registration alike)."""
    table = list(slave.VARIABLES if table is None else table)
    seen = set()
    for var in table:
        if var.name in seen:
            raise ValueError(f"duplicate variable name {var.name!r}")
        seen.add(var.name)
        if not hasattr(slave, var.attr):
            setattr(slave, var.attr,
                    _DEFAULTS[var.type] if var.start is None else _COERCE[var.type](var.start))
    return table


def register_variables(slave, table: Optional[Iterable[Var]] = None, *,
                       on_input_set: Optional[Callable[[str], None]] = None) -> None:
    """Register every Var of `table` (default: ``slave.VARIABLES``) on a pythonfmu slave.

    The getter/setter are bound to ``slave.<var.attr>`` (only parameters and inputs get a
    setter: fmi2Set<Type> of anything else is refused); a missing attribute is
    created from ``var.start`` (or the type's zero) so the FMU can always be
    described. `on_input_set(name)` is called after an input or a tunable
    parameter has been written -- an adapter with direct feedthrough uses it
    to mark its outputs dirty and recompute them lazily on the next get.
    """
    # Imported here so that `Var` tables can be read (e.g. by the build step)
    # even where pythonfmu's enum import would be unwanted; pythonfmu is always
    # present inside an FMU.
    from pythonfmu import Boolean, Integer, Real, String
    from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability

    classes = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
    for var in prepared_table(slave, table):
        kwargs = dict(
            causality=Fmi2Causality[var.causality],
            variability=Fmi2Variability[var.variability],
            description=var.description,
            getter=_make_getter(slave, var.attr),
        )
        if var.initial is not None:
            kwargs["initial"] = Fmi2Initial[var.initial]
        settable = var.causality in ("parameter", "input") and var.variability != "constant"
        if settable:
            notify = on_input_set if (var.causality == "input" or (
                var.causality == "parameter" and var.variability == "tunable")) else None
            kwargs["setter"] = _make_setter(slave, var, _COERCE[var.type], notify)
        # pythonfmu fills `start` itself from the getter where FMI requires it.
        sv = classes[var.type](var.name, **kwargs)
        slave.register_variable(sv)
        if not settable:  # FMI 2 sets only parameters and inputs; pythonfmu gave it a setattr
            sv.setter = None
        if var.type == "Real":  # for FastRealAccess
            d = slave.__dict__
            d.setdefault("_real_getters", {})[sv.value_reference] = sv.getter
            if sv.setter is not None:
                d.setdefault("_real_setters", {})[sv.value_reference] = sv.setter
            if not isinstance(getattr(type(slave), var.attr, None), property):
                d.setdefault("_real_attrs", {})[sv.value_reference] = var.attr  # read in bulk
            if var.causality == "input" and not hasattr(type(slave), var.attr):
                # a plain instance attribute: set_real may store it in bulk (FastRealAccess)
                d.setdefault("_real_inputs", {})[sv.value_reference] = (var.attr, var.name)
    # plans of FastRealAccess, by tuple of value references; built from the tables above
    slave.__dict__["_get_plans"] = {}
    slave.__dict__["_set_plans"] = {}
    slave.__dict__["_typed_plans"] = {}  # fmi2GetInteger/Boolean: checked getters by (type, references)
    slave.__dict__["_input_notify"] = on_input_set


class FastRealAccess:
    """Fmi2Slave mixin for fmi2Get/Set<Type> by value reference.

    Reals go through the getters and setters that register_variables filed by value reference,
    without pythonfmu's per-variable dict walk and isinstance check (its loops were the largest
    part of the FMI layer's cost in a profile). Every type refuses a value reference that names
    no variable of that type with a LookupError that says what the reference is; under
    fmu_common.errors.FmiGuard that is fmi2Fatal for the host, not a crash.

    A host asks for the same lists of value references at every step, so fmi2GetReal and
    fmi2SetReal keep a plan per tuple of references:
    - get: when the adapter publishes its outputs as one flat list (``REAL_BLOCK``, name ->
      index into what ``_real_block()`` returns), the values are picked from that list in one
      C-level itemgetter call instead of one getter call per variable; a list of plain
      attributes is read with one attrgetter call;
    - set: inputs only (plain attributes) are checked finite all at once (a finite sum means
      every value is finite) and stored with one dict update and one on_input_set call; any
      other list, or a value that is not finite, takes the per-variable setters, which refuse
      the first bad value naming it (the values before it stay set, as before)."""

    REAL_BLOCK: Optional[Mapping[str, int]] = None
    _MAX_PLANS = 64  # a host that asks for ever new lists does not grow the cache without end

    def _real_block(self):  # pragma: no cover - defined by adapters that set REAL_BLOCK
        raise NotImplementedError

    # The two hot calls are guarded inline (the fmi_call mark tells FmiGuard not to wrap them
    # again): a wrapper's extra frame cost about 1 us per call, 8 calls per step.
    def get_real(self, vrs):
        try:
            try:
                plan = self._get_plans[tuple(vrs)]
            except KeyError:
                plan = self._plan_get(vrs)
            return plan(self)
        except BaseException as e:  # noqa: BLE001 - it would reach pythonfmu (fmu_common/errors.py)
            raise refuse(self, "fmi2GetReal", e) from None

    def set_real(self, vrs, values):
        try:
            try:
                plan = self._set_plans[tuple(vrs)]
            except KeyError:
                plan = self._plan_set(vrs)
            plan(self, vrs, values)
        except BaseException as e:  # noqa: BLE001
            raise refuse(self, "fmi2SetReal", e) from None

    get_real.fmi_call, set_real.fmi_call = "fmi2GetReal", "fmi2SetReal"

    def _plan_get(self, vrs):
        g = self._real_getters
        for vr in vrs:
            if vr not in g:
                raise LookupError(describe_vr(self, vr, "Real", "fmi2GetReal"))
        vrs = tuple(vrs)
        attrs = self.__dict__.get("_real_attrs", {})
        block = type(self).REAL_BLOCK
        index = None
        if block:
            by_vr = self.__dict__.get("_block_index")
            if by_vr is None:
                names = {v.name: vr for vr, v in self.vars.items()}
                by_vr = self.__dict__["_block_index"] = {names[n]: i for n, i in block.items()}
            if all(vr in by_vr for vr in vrs):
                index = [by_vr[vr] for vr in vrs]
        if index is not None and len(index) > 1:
            pick = itemgetter(*index)

            def plan(slave):
                return list(pick(slave._real_block()))
        elif index is not None:
            i = index[0]

            def plan(slave):
                return [slave._real_block()[i]]
        elif len(vrs) > 1 and all(vr in attrs for vr in vrs):  # plain attributes: one C-level call
            pick = attrgetter(*(attrs[vr] for vr in vrs))

            def plan(slave):
                return list(map(float, pick(slave)))
        else:
            getters = [g[vr] for vr in vrs]

            def plan(slave):
                return [float(f()) for f in getters]
        if len(self._get_plans) < self._MAX_PLANS:
            self._get_plans[vrs] = plan
        return plan

    def _plan_set(self, vrs):
        vrs = tuple(vrs)
        inputs = self.__dict__.get("_real_inputs", {})
        if vrs and all(vr in inputs for vr in vrs):
            attrs = [inputs[vr][0] for vr in vrs]
            first = inputs[vrs[0]][1]
            notify = self._input_notify
            n = len(vrs)
            isfinite = math.isfinite
            slow = FastRealAccess._set_each

            def plan(slave, vrs, values):
                try:
                    ok = len(values) == n and isfinite(sum(values))
                except (TypeError, OverflowError):  # not all floats: the setters convert or refuse each
                    ok = False
                if not ok:
                    return slow(slave, vrs, values)
                slave.__dict__.update(zip(attrs, map(float, values)))
                if notify is not None:
                    notify(first)
        else:
            plan = FastRealAccess._set_each
        if len(self._set_plans) < self._MAX_PLANS:
            self._set_plans[vrs] = plan
        return plan

    def _set_each(self, vrs, values):
        s = self._real_setters
        for vr, value in zip(vrs, values):  # values before a refused one stay set
            try:
                setter = s[vr]
            except KeyError:
                raise LookupError(describe_vr(self, vr, "Real", "fmi2SetReal")) from None
            setter(value)

    def _vars_of(self, vrs, type_name: str, call: str, settable: bool = False):
        out = []
        for vr in vrs:
            var = self.vars.get(vr)
            if var is None or type(var).__name__ != type_name or (settable and var.setter is None):
                raise LookupError(describe_vr(self, vr, type_name, call))
            out.append(var)
        return out

    def _typed_getters(self, vrs, type_name: str, call: str):
        # a host asks for the same list at every step: its getters are checked once, then kept
        key = (type_name, tuple(vrs))
        plans = self._typed_plans
        getters = plans.get(key)
        if getters is None:
            getters = [v.getter for v in self._vars_of(vrs, type_name, call)]
            if len(plans) < self._MAX_PLANS:
                plans[key] = getters
        return getters

    def get_integer(self, vrs):
        return [int(f()) for f in self._typed_getters(vrs, "Integer", "fmi2GetInteger")]

    def get_boolean(self, vrs):
        return [bool(f()) for f in self._typed_getters(vrs, "Boolean", "fmi2GetBoolean")]

    def get_string(self, vrs):
        return [str(v.getter()) for v in self._vars_of(vrs, "String", "fmi2GetString")]

    def set_integer(self, vrs, values):
        for v, value in zip(self._vars_of(vrs, "Integer", "fmi2SetInteger", True), values):
            v.setter(value)

    def set_boolean(self, vrs, values):
        for v, value in zip(self._vars_of(vrs, "Boolean", "fmi2SetBoolean", True), values):
            v.setter(value)

    def set_string(self, vrs, values):
        for v, value in zip(self._vars_of(vrs, "String", "fmi2SetString", True), values):
            v.setter(value)


def describe_vr(slave, vr, type_name: str, call: str) -> str:
    """Why `call` cannot use value reference `vr`: no such variable, another type, or not settable."""
    var = slave.vars.get(vr) if isinstance(vr, int) else None
    if var is None:
        return (f"{call}: valueReference {vr!r} names no variable of this FMU "
                f"(valid: 0 .. {len(slave.vars) - 1})")
    actual = type(var).__name__
    if actual != type_name:
        return f"{call}: valueReference {vr} is {var.name!r}, of type {actual}, not {type_name}"
    return f"{call}: {var.name!r} (valueReference {vr}, causality {var.causality.name}) cannot be set"


# Factories instead of lambdas in the loop: each closure must capture its own var.
def _make_getter(slave, attr: str):
    prop = getattr(type(slave), attr, None)
    if isinstance(prop, property):  # computed outputs: call the function itself, one level less
        fget = prop.fget
        return lambda: fget(slave)
    return lambda: getattr(slave, attr)


def _make_setter(slave, var: Var, coerce, notify):
    attr, name = var.attr, var.name
    if var.causality == "parameter" and var.variability == "fixed":
        # FMI 2.0 (sect. 2.2.7, variability "fixed"): set only before fmi2ExitInitializationMode.
        # The core was built from these values then, so a later write would change nothing.
        def setter(value):
            phase = getattr(slave, "_phase", INSTANTIATED)
            if phase not in (INSTANTIATED, INITIALIZATION):
                raise ValueError(f"parameter {name} is fixed: it can be set only before "
                                 f"fmi2ExitInitializationMode, not in the {phase} phase")
            setattr(slave, attr, coerce(value))
    elif var.causality == "input" and var.type == "Real":
        # refused here, at fmi2SetReal, before it reaches the state (fmu_common/errors.py)
        isfinite = math.isfinite

        def setter(value):
            value = float(value)
            if not isfinite(value):
                raise ValueError(f"input {name} = {value!r} is not finite (valid: a finite number)")
            setattr(slave, attr, value)
            if notify is not None:
                notify(name)
    elif notify is None:
        def setter(value):
            setattr(slave, attr, coerce(value))
    else:
        def setter(value):
            setattr(slave, attr, coerce(value))
            notify(name)
    return setter


def table_by_name(table: Iterable[Var]) -> Mapping[str, Var]:
    """Name -> Var, for adapters that need to look a declaration up."""
    return {v.name: v for v in table}
