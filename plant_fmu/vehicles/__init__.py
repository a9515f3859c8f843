"""Vehicle parameter sets of the quadrotor plant, as SSP parameter-value files (.ssv).

Each <name>.ssv in this folder holds FMU start values of QuadrotorPlant.fmu (its variable names:
m, Ix, f_max, actuation, ...), with the source of every number as an annotation
(fmu_common/ssv.py). plant_fmu/vehicles/make.py writes them; read them here:

    >>> from plant_fmu import vehicles
    >>> vehicles.names()
    ('paper_x', 'x500')
    >>> vehicles.load("paper_x")["f_max"]
    8.55
"""
from __future__ import annotations

from pathlib import Path

from fmu_common import ssv

FOLDER = Path(__file__).resolve().parent


_SETS = ssv.Folder(FOLDER, "vehicle")
names, path, load, sources = _SETS.names, _SETS.path, _SETS.load, _SETS.sources
