"""Start values checked against the cores before a run or an archive uses them.

The FMUs validate their parameters at fmi2ExitInitializationMode, through the cores' parameter
dataclasses. Whatever is written for another host to run later (a campaign's cases, an SSP
archive, a container FMU) is checked here the same way first, so a bad value is refused with
the core's message (value, parameter, valid range) before anything is written.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Mapping


def core_parameters_class(comp: str):
    """The parameter dataclass of component `comp` ("plant" or "controller")."""
    from controller_fmu.parameters import ControllerParameters
    from plant_fmu.parameters import PlantParameters

    return PlantParameters if comp == "plant" else ControllerParameters


def check_core_values(comp: str, overrides: Mapping[str, object]) -> None:
    """Build the core's parameter dataclass with the overrides it knows (its __post_init__
    validates them, as the FMU does at initialization); FMU-only parameters (e.g. the
    controller's internal_reference) are left to the FMU's type check."""
    from fmu_common.tables import replace_flat

    cls = core_parameters_class(comp)
    names = {f.name for f in dataclasses.fields(cls)}
    known = {k: v for k, v in overrides.items() if k in names or k.rpartition("_")[0] in names}
    replace_flat(cls(), known)


@functools.lru_cache(maxsize=None)  # the adapters' tables do not change in a process
def parameter_names(comp: str) -> frozenset[str]:
    """The names of component `comp`'s FMU parameters, from its adapter's variable table."""
    if comp == "plant":
        from plant_fmu.adapter import QuadrotorPlantAdapter as adapter
    else:
        from controller_fmu.adapter import EventTriggeredControllerAdapter as adapter
    return frozenset(v.name for v in adapter.VARIABLES if v.causality == "parameter")


def check_parameter_file(kind: str, ref: str, comp: str, values: Mapping[str, object]) -> None:
    """A parameter file of one's own for `comp` (a vehicle, a controller profile): every name is a
    parameter of the FMU and every value passes the core's checks; ValueError naming the file."""
    unknown = sorted(set(values) - parameter_names(comp))
    if unknown:
        raise ValueError(f"{kind} {ref!r}: {', '.join(unknown)} {'is' if len(unknown) == 1 else 'are'} not "
                         f"a parameter of the {comp} FMU")
    try:
        check_core_values(comp, values)
    except ValueError as e:
        raise ValueError(f"{kind} {ref!r}: {e}") from None
