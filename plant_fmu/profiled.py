"""The plant FMU with a profile's vehicle and physical scenario as its start values.

For hosts that load an FMU but not an SSP parameter-value file: `quadfmu build --profile flight`
writes QuadrotorPlant_flight.fmu next to EventTriggeredController_flight.fmu
(controller_fmu/profiled.py). It is QuadrotorPlant.fmu with every value of the profile's vehicle
(plant_fmu/vehicles/<vehicle>.ssv) and of its physical scenario (plant_fmu/scenarios/<vehicle>.ssv)
as its start values, integrating at 1 ms within the profiles' 5 ms step: the plant that
`quadfmu simulate --profile flight` runs, with nothing set. profiled3.py does the same for the
FMI 3.0 co-simulation plant.
"""
from __future__ import annotations

from fmu_common.tables import profiled_class

from . import scenarios, vehicles
from .adapter import QuadrotorPlantAdapter

VEHICLE = {"flight": "paper_x", "x500": "x500", "x500_exact": "x500"}  # profile -> its vehicle
N_SUB = 5  # RK4 substeps per 5 ms communication step: the plant integrates at 1 ms


def start_values(profile: str) -> dict:
    """The plant start values of `profile`: its vehicle, its physical scenario and N_SUB."""
    vehicle = VEHICLE[profile]
    return {**vehicles.load(vehicle), **scenarios.load(vehicle), "n_sub": N_SUB}


def profiled(base: type, profile: str, name: str, module: str, *, model_exchange: bool = False) -> type:
    """`base` (a plant adapter) with start_values(profile) as its start values (but n_sub for a
    Model Exchange plant, which the host's integrator steps)."""
    vehicle = VEHICLE[profile]
    values = start_values(profile)
    if model_exchange:
        del values["n_sub"]
    return profiled_class(base, name, module, profile, values,
                          f"the {profile} profile's vehicle and scenario (plant_fmu/vehicles/{vehicle}.ssv, "
                          f"plant_fmu/scenarios/{vehicle}.ssv)")


FlightPlant = profiled(QuadrotorPlantAdapter, "flight", "FlightPlant", __name__)
X500Plant = profiled(QuadrotorPlantAdapter, "x500", "X500Plant", __name__)
X500ExactPlant = profiled(QuadrotorPlantAdapter, "x500_exact", "X500ExactPlant", __name__)
CLASSES = {cls.PROFILE: cls for cls in (FlightPlant, X500Plant, X500ExactPlant)}
