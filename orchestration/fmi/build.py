"""Build the project's two FMUs (plant, controller) into a folder, rebuilding only when stale."""
from __future__ import annotations

import importlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

from .. import __version__, sigint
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
# the pair with a profile's values as their start values (plant_fmu/profiled.py, controller_fmu/profiled.py)
PROFILED = ("flight", "x500", "x500_exact")


def profiled_specs(profile: str, *, fmi3: bool = False) -> tuple[FmuSpec, FmuSpec]:
    """(QuadrotorPlant_<profile>, EventTriggeredController_<profile>): the plant with the profile's
    vehicle and physical scenario, the controller with controller_fmu/profiles/<profile>.ssv, as
    their start values, and the profile's 5 ms step in their DefaultExperiment; with fmi3, their
    FMI 3.0 adapters (profiled3.py)."""
    if profile not in PROFILED:
        raise ValueError(f"profile = {profile!r} is not one of {', '.join(PROFILED)} (the paper profile is "
                         f"{PLANT.model_name}.fmu and {CONTROLLER.model_name}.fmu themselves)")
    from controller_fmu.adapter import DEFAULT_EXPERIMENT
    from controller_fmu.profiled import STEP

    experiment = (DEFAULT_EXPERIMENT[0], DEFAULT_EXPERIMENT[1], STEP)
    specs = []
    for base, package in ((PLANT, "plant_fmu"), (CONTROLLER, "controller_fmu")):
        module = importlib.import_module(f"{package}.profiled{'3' if fmi3 else ''}")
        specs.append(FmuSpec(f"{base.model_name}_{profile}", f"{module.__name__}:{module.CLASSES[profile].__name__}",
                             base.packages, f"{base.description}; started from the {profile} profile", experiment))
    return specs[0], specs[1]


def fmu_path(spec: FmuSpec, folder: Path | str = DEFAULT_FMU_DIR) -> Path:
    return Path(folder) / f"{spec.model_name}.fmu"


def build(folder: Path | str = DEFAULT_FMU_DIR, *, force: bool = False, log=None,
          profiles: Sequence[str] = ()) -> dict[str, Path]:
    """Build both FMUs into folder (when missing, stale or force), and the profiled pair of
    each of `profiles` (PROFILED); returns {model_name: path}.

    Each build is announced through `log` (a callable taking one string) when given, else at
    INFO on this module's logger."""
    from plant_fmu.adapter import DEFAULT_EXPERIMENT  # the paper's, for both

    paths = {}
    for spec in SPECS + tuple(s for p in dict.fromkeys(profiles) for s in profiled_specs(p)):
        path = fmu_path(spec, folder)
        if force or not path.exists() or is_stale(path, spec.packages):
            sigint.raise_if_pending()  # a Ctrl-C during the last build's imports: stop before the next
            (log or logger.info)(f"building {path}")
            build_fmu(model_name=spec.model_name, adapter=spec.adapter, packages=spec.packages,
                      dest_dir=folder, description=spec.description,
                      default_experiment=spec.default_experiment or DEFAULT_EXPERIMENT,
                      author="quadfmu", version=__version__)
        paths[spec.model_name] = path
    return paths
