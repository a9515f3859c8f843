"""The FMI 3.0 controller with a profile's values as its start values (controller_fmu/profiled.py
for FMI 2.0): `quadfmu build --profile flight` writes EventTriggeredController_flight_fmi3.fmu."""
from __future__ import annotations

from .adapter3 import EventTriggeredControllerAdapter3
from .profiled import profiled

FlightController3 = profiled(EventTriggeredControllerAdapter3, "flight", "FlightController3", __name__)
X500Controller3 = profiled(EventTriggeredControllerAdapter3, "x500", "X500Controller3", __name__)
X500ExactController3 = profiled(EventTriggeredControllerAdapter3, "x500_exact", "X500ExactController3", __name__)
CLASSES = {cls.PROFILE: cls for cls in (FlightController3, X500Controller3, X500ExactController3)}
