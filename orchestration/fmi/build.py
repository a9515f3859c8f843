"""Build the project's two FMUs (plant, controller) into a folder, rebuilding only when stale."""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

from .. import __version__
from .fmubuild import build_fmu, is_stale

ROOT = Path(__file__).resolve().parents[2]  # the repository (or site-packages) holding plant_fmu/
DEFAULT_FMU_DIR = Path("fmus")
logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class FmuSpec:
    model_name: str
    adapter: str
    packages: tuple[Path, ...]
    description: str
    default_experiment: Optional[tuple[float, float, float]] = None  # None: the plant adapter's


PLANT = FmuSpec("QuadrotorPlant", "plant_fmu.adapter:QuadrotorPlantAdapter",
                (ROOT / "plant_fmu", ROOT / "fmu_common"),
                "Quadrotor UAV with actuator faults (loss of effectiveness, bias) and disturbances, eqs. (1)-(3)")
CONTROLLER = FmuSpec("EventTriggeredController", "controller_fmu.adapter:EventTriggeredControllerAdapter",
                     (ROOT / "controller_fmu", ROOT / "fmu_common"),
                     "Event-triggered adaptive finite-time command-filtered backstepping controller, eqs. (4)-(28)")
SPECS = (PLANT, CONTROLLER)
# controller FMUs with a profile's values as their start values (controller_fmu/profiled.py)
PROFILED = ("flight", "x500", "x500_exact")


def profiled_spec(profile: str) -> FmuSpec:
    """EventTriggeredController_<profile>: the controller with controller_fmu/profiles/<profile>.ssv
    as its start values and the profile's 5 ms step in its DefaultExperiment."""
    if profile not in PROFILED:
        raise ValueError(f"profile = {profile!r} is not one of {', '.join(PROFILED)} (the paper profile is "
                         f"{CONTROLLER.model_name}.fmu itself)")
    from controller_fmu.adapter import DEFAULT_EXPERIMENT
    from controller_fmu.profiled import CLASSES, STEP

    return FmuSpec(f"{CONTROLLER.model_name}_{profile}", f"controller_fmu.profiled:{CLASSES[profile].__name__}",
                   CONTROLLER.packages,
                   f"{CONTROLLER.description}; every parameter starts at controller_fmu/profiles/{profile}.ssv",
                   (DEFAULT_EXPERIMENT[0], DEFAULT_EXPERIMENT[1], STEP))


def fmu_path(spec: FmuSpec, folder: Path | str = DEFAULT_FMU_DIR) -> Path:
    return Path(folder) / f"{spec.model_name}.fmu"


def build(folder: Path | str = DEFAULT_FMU_DIR, *, force: bool = False, log=None,
          profiles: Sequence[str] = ()) -> dict[str, Path]:
    """Build both FMUs into folder (when missing, stale or force), and the profiled controller
    of each of `profiles` (PROFILED); returns {model_name: path}.

    Each build is announced through `log` (a callable taking one string) when given, else at
    INFO on this module's logger."""
    from plant_fmu.adapter import DEFAULT_EXPERIMENT  # the paper's, for both

    paths = {}
    for spec in SPECS + tuple(profiled_spec(p) for p in dict.fromkeys(profiles)):
        path = fmu_path(spec, folder)
        if force or not path.exists() or is_stale(path, spec.packages):
            (log or logger.info)(f"building {path}")
            build_fmu(model_name=spec.model_name, adapter=spec.adapter, packages=spec.packages,
                      dest_dir=folder, description=spec.description,
                      default_experiment=spec.default_experiment or DEFAULT_EXPERIMENT,
                      author="quadfmu", version=__version__)
        paths[spec.model_name] = path
    return paths
