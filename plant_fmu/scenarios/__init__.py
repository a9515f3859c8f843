"""The physical scenario of each rotor vehicle, as SSP parameter-value files (.ssv).

<vehicle>.ssv holds the plant FMU start values of the faults and disturbances that
`quadfmu simulate --profile flight|x500` puts on top of plant_fmu/vehicles/<vehicle>.ssv: every
rotor at 0.8 effectiveness from t = 0, the paper's bias waveforms at 20 % and Table 1's
disturbance waveforms at 10 % of each channel's authority (docs/FLIGHT.md, "The physical
scenario"). make.py writes them from orchestration/study/profiles.py, and
tests/test_profiled_controller.py checks that they still say what it computes. Read them here:

    >>> from plant_fmu import scenarios
    >>> scenarios.load("paper_x")["rho_r_1"]
    0.8
"""
from __future__ import annotations

from pathlib import Path

from fmu_common import ssv

FOLDER = Path(__file__).resolve().parent


_SETS = ssv.Folder(FOLDER, "physical scenario")
names, path, load, sources = _SETS.names, _SETS.path, _SETS.load, _SETS.sources
