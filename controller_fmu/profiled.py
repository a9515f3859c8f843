"""The controller FMU with a profile's values as its start values.

For hosts that load an FMU but not an SSP parameter-value file (a Simulink-style FMU block, a
Modelica import): `quadfmu build --profile flight` writes EventTriggeredController_flight.fmu,
which is EventTriggeredController.fmu with every parameter of controller_fmu/profiles/flight.ssv
as its start value (in the modelDescription and in the instance, after fmi2Instantiate and after
fmi2Reset alike). Set nothing and it runs the flight profile; set a parameter and it overrides
the profile's value, as on the plain FMU. The paper profile is the plain FMU itself (paper.ssv
is every default written out). profiled3.py does the same for the FMI 3.0 controller.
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


def profiled_class(base: type, profile: str, name: str, module: str) -> type:
    """`base` (an adapter class) with the start values of `profile`, as class `name` of `module`
    (the build imports it as "module:name")."""
    return type(name, (base,), {"PROFILE": profile, "VARIABLES": with_profile(base.VARIABLES, profile),
                                "__module__": module,
                                "__doc__": f"{base.__name__} with controller_fmu/profiles/{profile}.ssv as its "
                                           "start values."})


FlightController = profiled_class(EventTriggeredControllerAdapter, "flight", "FlightController", __name__)
X500Controller = profiled_class(EventTriggeredControllerAdapter, "x500", "X500Controller", __name__)
X500ExactController = profiled_class(EventTriggeredControllerAdapter, "x500_exact", "X500ExactController", __name__)
CLASSES = {cls.PROFILE: cls for cls in (FlightController, X500Controller, X500ExactController)}
