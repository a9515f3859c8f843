"""Vehicle parameter sets of the quadrotor plant, as SSP parameter-value files (.ssv).

Each <name>.ssv in this folder holds FMU start values of QuadrotorPlant.fmu (its variable names:
m, Ix, f_max, actuation, ...), with the source of every number as an annotation
(fmu_common/ssv.py). plant_fmu/vehicles/make.py writes them; read them here:

    >>> from plant_fmu import vehicles
    >>> vehicles.names()
    ['paper_x', 'x500']
    >>> vehicles.load("paper_x")["f_max"]
    8.55
"""
from __future__ import annotations

from pathlib import Path

from fmu_common import ssv

FOLDER = Path(__file__).resolve().parent


def names() -> list[str]:
    """The vehicles shipped here, sorted."""
    return sorted(p.stem for p in FOLDER.glob("*.ssv"))


def path(name: str) -> Path:
    """The .ssv file of a vehicle; ValueError naming the valid names for an unknown one."""
    valid = names()
    if name not in valid:
        raise ValueError(f"vehicle {name!r} is unknown; valid vehicles: {', '.join(valid)}")
    return FOLDER / f"{name}.ssv"


def load(name: str) -> dict:
    """FMU start values of a vehicle: {variable name: value} (floats and strings)."""
    return ssv.read(path(name))


def sources(name: str) -> dict[str, str]:
    """Where each value of a vehicle comes from."""
    return ssv.sources(path(name))
