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

from fmu_common.tables import profiled_class

from . import profiles
from .adapter import EventTriggeredControllerAdapter

# s: the communication step the rotor profiles were designed for (the paper's 5 ms; docs/FLIGHT.md),
# written to the profiled FMU's DefaultExperiment
STEP = 0.005


def profiled(base: type, profile: str, name: str, module: str) -> type:
    """`base` (a controller adapter) with controller_fmu/profiles/<profile>.ssv as its start values."""
    return profiled_class(base, name, module, profile, profiles.load(profile),
                          f"controller profile {profile!r} (controller_fmu/profiles/{profile}.ssv)")


FlightController = profiled(EventTriggeredControllerAdapter, "flight", "FlightController", __name__)
X500Controller = profiled(EventTriggeredControllerAdapter, "x500", "X500Controller", __name__)
X500ExactController = profiled(EventTriggeredControllerAdapter, "x500_exact", "X500ExactController", __name__)
CLASSES = {cls.PROFILE: cls for cls in (FlightController, X500Controller, X500ExactController)}
