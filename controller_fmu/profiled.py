"""The controller FMU with a profile's values as its start values.

For hosts that load an FMU but not an SSP parameter-value file (a Simulink-style FMU block, a
Modelica import): `quadfmu build --profile flight` writes EventTriggeredController_flight.fmu,
which is EventTriggeredController.fmu with every parameter of controller_fmu/profiles/flight.ssv
as its start value (in the modelDescription and in the instance, after fmi2Instantiate and after
fmi2Reset alike). Set nothing and it runs the flight profile; set a parameter and it overrides
the profile's value, as on the plain FMU. The paper profile is the plain FMU itself (paper.ssv
is every default written out).
"""
from __future__ import annotations

import dataclasses

from . import profiles
from .adapter import EventTriggeredControllerAdapter

# s: the communication step the rotor profiles were designed for (the paper's 5 ms; docs/FLIGHT.md),
# written to the profiled FMU's DefaultExperiment
STEP = 0.005


def with_profile(table, name: str) -> list:
    """`table` (a list of fmu_common.variables.Var) with the start values of profile `name`."""
    values = profiles.load(name)
    by_name = {v.name: v for v in table}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ValueError(f"controller profile {name!r} sets {', '.join(unknown)}, which the FMU does not have")
    for key, value in values.items():
        if by_name[key].causality != "parameter":
            raise ValueError(f"controller profile {name!r} sets {key}, a {by_name[key].causality}, not a parameter")
    return [dataclasses.replace(v, start=values[v.name]) if v.name in values else v for v in table]


class FlightController(EventTriggeredControllerAdapter):
    """EventTriggeredController with the flight profile (flight.ssv) as its start values."""
    PROFILE = "flight"
    VARIABLES = with_profile(EventTriggeredControllerAdapter.VARIABLES, PROFILE)


class X500Controller(EventTriggeredControllerAdapter):
    """EventTriggeredController with the x500 profile (x500.ssv) as its start values."""
    PROFILE = "x500"
    VARIABLES = with_profile(EventTriggeredControllerAdapter.VARIABLES, PROFILE)


class X500ExactController(EventTriggeredControllerAdapter):
    """EventTriggeredController with the x500_exact profile (x500_exact.ssv) as its start values."""
    PROFILE = "x500_exact"
    VARIABLES = with_profile(EventTriggeredControllerAdapter.VARIABLES, PROFILE)


CLASSES = {cls.PROFILE: cls for cls in (FlightController, X500Controller, X500ExactController)}
