"""Build the project's FMUs as FMI 3.0 FMUs (pythonfmu3), next to the FMI 2.0 ones (docs/FMI3.md):
the co-simulation fmus/QuadrotorPlant_fmi3.fmu and fmus/EventTriggeredController_fmi3.fmu, and the
plant as Model Exchange, fmus/QuadrotorPlantME_fmi3.fmu."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Sequence

from .. import __version__, sigint
from .build import CONTROLLER, DEFAULT_FMU_DIR, PLANT, FmuSpec, profiled_specs
from .fmubuild3 import build_fmu3, fmu3_path, is_stale3

logger = logging.getLogger(__name__)

# the FMI 2.0 specs with the FMI 3.0 adapter of each: same model name, packages and description
PLANT3 = FmuSpec(PLANT.model_name, "plant_fmu.adapter3:QuadrotorPlantAdapter3", PLANT.packages, PLANT.description)
CONTROLLER3 = FmuSpec(CONTROLLER.model_name, "controller_fmu.adapter3:EventTriggeredControllerAdapter3",
                      CONTROLLER.packages, CONTROLLER.description)
# the plant for the host's integrator (plant_fmu/adapter_me3.py)
PLANT_ME3 = FmuSpec("QuadrotorPlantME", "plant_fmu.adapter_me3:QuadrotorPlantME3", PLANT.packages,
                    "Quadrotor UAV with actuator faults and disturbances, eqs. (1)-(3), as Model Exchange: "
                    "the host integrates the 12 states and 4 motor thrusts (actuation 'rotors'; held at 0 for "
                    "'channel'); fault onsets are time events")
SPECS3 = (PLANT3, CONTROLLER3, PLANT_ME3)


def profiled_me_spec(profile: str) -> FmuSpec:
    """QuadrotorPlantME_<profile>: the Model Exchange plant with the profile's vehicle and physical
    scenario as its start values (plant_fmu/profiled3.py), next to the profiled co-simulation pair."""
    plant, _ = profiled_specs(profile, fmi3=True)  # refuses an unknown profile
    from plant_fmu.profiled3 import CLASSES_ME
    return FmuSpec(f"{PLANT_ME3.model_name}_{profile}", f"plant_fmu.profiled3:{CLASSES_ME[profile].__name__}",
                   PLANT_ME3.packages, f"{PLANT_ME3.description}; started from the {profile} profile",
                   plant.default_experiment)


def interface(spec: FmuSpec) -> str:
    """The FMI 3.0 interface a spec is built as: the Model Exchange plants, else co-simulation."""
    return "ModelExchange" if spec.model_name.startswith(PLANT_ME3.model_name) else "CoSimulation"


def fmu_path3(spec: FmuSpec, folder: Path | str = DEFAULT_FMU_DIR) -> Path:
    return fmu3_path(spec.model_name, folder)


def build3(folder: Path | str = DEFAULT_FMU_DIR, *, force: bool = False, log=None,
           profiles: Sequence[str] = ()) -> dict[str, Path]:
    """Build the FMI 3.0 FMUs into folder (when missing, stale or force), and the profiled
    co-simulation pair and Model Exchange plant of each of `profiles`; returns {model_name: path}.
    Each build is announced through `log` when given, else at INFO."""
    from plant_fmu.adapter import DEFAULT_EXPERIMENT

    paths = {}
    for spec in SPECS3 + tuple(s for p in dict.fromkeys(profiles)
                               for s in (*profiled_specs(p, fmi3=True), profiled_me_spec(p))):
        path = fmu_path3(spec, folder)
        if force or not path.exists() or is_stale3(path, spec.packages):
            sigint.raise_if_pending()  # a Ctrl-C during the last build's imports: stop before the next
            (log or logger.info)(f"building {path}")
            build_fmu3(model_name=spec.model_name, adapter=spec.adapter, packages=spec.packages,
                       dest_dir=folder, description=spec.description,
                       default_experiment=spec.default_experiment or DEFAULT_EXPERIMENT,
                       author="quadfmu", version=__version__,
                       interface=interface(spec))
        paths[spec.model_name] = path
    return paths


def pair_paths(folder: Path | str = DEFAULT_FMU_DIR, fmi: int = 2, *, build_missing: bool = True) -> dict[str, Path]:
    """{"plant": path, "controller": path} of the co-simulation pair of FMI version fmi (2:
    NAME.fmu, 3: NAME_fmi3.fmu), built into folder first when missing or stale (build_missing)."""
    from .build import build, fmu_path

    if fmi not in (2, 3):
        raise ValueError(f"fmi = {fmi!r} is not an FMI version of these FMUs: 2 or 3")
    if build_missing:
        (build3 if fmi == 3 else build)(folder)
    path_of = fmu_path3 if fmi == 3 else fmu_path
    return {"plant": path_of(PLANT, folder), "controller": path_of(CONTROLLER, folder)}
