"""The FMI 3.0 co-simulation plant with a profile's vehicle and physical scenario as its start
values (plant_fmu/profiled.py for FMI 2.0): `quadfmu build --profile flight` writes
QuadrotorPlant_flight_fmi3.fmu."""
from __future__ import annotations

from .adapter3 import QuadrotorPlantAdapter3
from .profiled import profiled

FlightPlant3 = profiled(QuadrotorPlantAdapter3, "flight", "FlightPlant3", __name__)
X500Plant3 = profiled(QuadrotorPlantAdapter3, "x500", "X500Plant3", __name__)
X500ExactPlant3 = profiled(QuadrotorPlantAdapter3, "x500_exact", "X500ExactPlant3", __name__)
CLASSES = {cls.PROFILE: cls for cls in (FlightPlant3, X500Plant3, X500ExactPlant3)}
