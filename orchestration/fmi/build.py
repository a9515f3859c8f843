"""Build the project's two FMUs (plant, controller) into a folder, rebuilding only when stale."""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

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


PLANT = FmuSpec("QuadrotorPlant", "plant_fmu.adapter:QuadrotorPlantAdapter",
                (ROOT / "plant_fmu", ROOT / "fmu_common"),
                "Quadrotor UAV with actuator faults (loss of effectiveness, bias) and disturbances, eqs. (1)-(3)")
CONTROLLER = FmuSpec("EventTriggeredController", "controller_fmu.adapter:EventTriggeredControllerAdapter",
                     (ROOT / "controller_fmu", ROOT / "fmu_common"),
                     "Event-triggered adaptive finite-time command-filtered backstepping controller, eqs. (4)-(28)")
SPECS = (PLANT, CONTROLLER)


def fmu_path(spec: FmuSpec, folder: Path | str = DEFAULT_FMU_DIR) -> Path:
    return Path(folder) / f"{spec.model_name}.fmu"


def build(folder: Path | str = DEFAULT_FMU_DIR, *, force: bool = False, log=None) -> dict[str, Path]:
    """Build both FMUs into folder (when missing, stale or force); returns {model_name: path}.

    Each build is announced through `log` (a callable taking one string) when given, else at
    INFO on this module's logger."""
    from plant_fmu.adapter import DEFAULT_EXPERIMENT  # same default experiment for both

    paths = {}
    for spec in SPECS:
        path = fmu_path(spec, folder)
        if force or not path.exists() or is_stale(path, spec.packages):
            (log or logger.info)(f"building {path}")
            build_fmu(model_name=spec.model_name, adapter=spec.adapter, packages=spec.packages,
                      dest_dir=folder, description=spec.description, default_experiment=DEFAULT_EXPERIMENT,
                      author="quadfmu", version=__version__)
        paths[spec.model_name] = path
    return paths
