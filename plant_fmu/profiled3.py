"""The FMI 3.0 plants with a profile's vehicle and physical scenario as their start values
(plant_fmu/profiled.py for FMI 2.0): `quadfmu build --profile flight` writes the co-simulation
QuadrotorPlant_flight_fmi3.fmu and the Model Exchange QuadrotorPlantME_flight_fmi3.fmu. The Model
Exchange plant leaves n_sub alone: the host's integrator steps it, not RK4 substeps."""
from __future__ import annotations

from .adapter3 import QuadrotorPlantAdapter3
from .adapter_me3 import QuadrotorPlantME3
from .profiled import profiled

FlightPlant3 = profiled(QuadrotorPlantAdapter3, "flight", "FlightPlant3", __name__)
X500Plant3 = profiled(QuadrotorPlantAdapter3, "x500", "X500Plant3", __name__)
X500ExactPlant3 = profiled(QuadrotorPlantAdapter3, "x500_exact", "X500ExactPlant3", __name__)
CLASSES = {cls.PROFILE: cls for cls in (FlightPlant3, X500Plant3, X500ExactPlant3)}

FlightPlantME3 = profiled(QuadrotorPlantME3, "flight", "FlightPlantME3", __name__, model_exchange=True)
X500PlantME3 = profiled(QuadrotorPlantME3, "x500", "X500PlantME3", __name__, model_exchange=True)
X500ExactPlantME3 = profiled(QuadrotorPlantME3, "x500_exact", "X500ExactPlantME3", __name__, model_exchange=True)
CLASSES_ME = {cls.PROFILE: cls for cls in (FlightPlantME3, X500PlantME3, X500ExactPlantME3)}
