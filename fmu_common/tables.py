"""Variable tables generated from a frozen parameter dataclass.

A core's parameters live in one frozen dataclass; its FMU exposes each field as a parameter
(a 6-tuple field `rho` becomes `rho_1` .. `rho_6`). Both adapters build their tables and read
their values back with these two functions, so the dataclass stays the single source of truth.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping

from .variables import Var

_NO_LIMIT = 1e300  # stands for an infinite limit in the modelDescription
_FMI_TYPE = {float: "Real", int: "Integer", str: "String", bool: "Boolean"}


def parameter_vars(defaults, docs: Mapping[str, tuple], variability: str = "fixed") -> list[Var]:
    """One Var per scalar (per entry of a tuple field).

    docs maps a field name to (unit, description[, channel labels]); the unit may be a tuple with
    one unit per entry. Fields missing from docs are not exposed."""
    out = []
    for f in dataclasses.fields(defaults):
        if f.name not in docs:
            continue
        unit, text, *labels = docs[f.name]
        value = getattr(defaults, f.name)
        if isinstance(value, tuple):
            names = labels[0] if labels else None
            for i, v in enumerate(value, start=1):
                u = unit[i - 1] if isinstance(unit, tuple) else unit
                where = f", channel {i} ({names[i - 1]})" if names else f", entry {i}"
                start = float(v) if math.isfinite(v) else math.copysign(_NO_LIMIT, v)  # as below
                out.append(Var(f"{f.name}_{i}", "parameter", variability, u, f"{text}{where}",
                               start=start))
        else:
            typ = _FMI_TYPE[type(value)]
            start = float(value) if typ == "Real" else value
            if typ == "Real" and not math.isfinite(start):
                start = math.copysign(_NO_LIMIT, start)  # FMI XML has no inf; documented as "none"
            out.append(Var(f.name, "parameter", variability, unit if typ == "Real" else None, text,
                           start=start, type=typ))
    return out


def collect(cls, slave, docs: Mapping[str, tuple]):
    """Rebuild the dataclass from the slave's parameter attributes (validation runs in it)."""
    values = {}
    for var in parameter_vars(cls(), docs):
        v = getattr(slave, var.attr)
        if var.type == "Real" and abs(v) >= _NO_LIMIT:  # the XML stand-in for inf, see above
            v = math.copysign(math.inf, v)
        values[var.name] = v
    return replace_flat(cls(), values)


def replace_flat(instance, overrides: Mapping[str, object]):
    """dataclasses.replace with FMI-style flat names: {'rho_1': 0.5, 'mu_4': 0.3, 'form': 'channel'}."""
    changes: dict[str, object] = {}
    names = {f.name for f in dataclasses.fields(instance)}
    for key, value in overrides.items():
        if key in names:
            changes[key] = value
            continue
        base, _, idx = key.rpartition("_")
        if base in names and idx.isdigit() and isinstance(getattr(instance, base), tuple):
            current = list(changes.get(base, getattr(instance, base)))
            i = int(idx)
            if not 1 <= i <= len(current):
                raise ValueError(f"parameter {key}: index {i} is outside 1..{len(current)}")
            current[i - 1] = float(value)
            changes[base] = tuple(current)
            continue
        raise KeyError(f"{type(instance).__name__} has no parameter {key!r}")
    return dataclasses.replace(instance, **changes)


def with_starts(table, values: Mapping[str, object], what: str) -> list:
    """`table` (a list of Var) with `values` as the start values of its parameters; `what` names
    the set in the error for a name the table lacks or that is no parameter."""
    by_name = {v.name: v for v in table}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ValueError(f"{what} sets {', '.join(unknown)}, which the FMU does not have")
    for key in values:
        if by_name[key].causality != "parameter":
            raise ValueError(f"{what} sets {key}, a {by_name[key].causality}, not a parameter")
    return [dataclasses.replace(v, start=values[v.name]) if v.name in values else v for v in table]


def profiled_class(base: type, name: str, module: str, profile: str, values: Mapping[str, object],
                   what: str) -> type:
    """Adapter class `name` of `module` (a build imports it as "module:name"): `base` with
    `values` (the set `what` of profile `profile`) as its start values, in its modelDescription
    and in every instance, since the attributes start from the table."""
    return type(name, (base,), {"PROFILE": profile, "VARIABLES": with_starts(base.VARIABLES, values, what),
                                "__module__": module,
                                "__doc__": f"{base.__name__} with {what} as its start values."})
