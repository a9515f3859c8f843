"""Controller profiles as SSP 1.0 parameter-value files (fmu_common/ssv.py), by name.

- paper.ssv: every controller FMU parameter at its default, the paper's Sect. 5 gains (the
  flight-profile mechanisms off);
- flight.ssv: the flight profile for the physical vehicle paper_x (docs/FLIGHT.md, issue 8);
  only the values that differ from the defaults, each with its reason (docs/evidence/flight/);
- x500.ssv: the x500 profile for plant_fmu/vehicles/x500.ssv (docs/FLIGHT.md, "The x500"):
  flight.ssv's mechanisms, the x500's model values and the gains that differ for it.
- x500_exact.ssv: x500.ssv with lower trigger thresholds, for exact measurements: every channel's
  event-triggered error within 20 % of the time-triggered run's, less tolerance of measurement
  noise (docs/FLIGHT.md, "x500_exact").

load(name) gives the FMU start values of a profile: {variable name: value}. Infinite limits are
written as the modelDescription writes them, +-1e300 (the FMU reads those as inf).
"""
from __future__ import annotations

from pathlib import Path

from fmu_common import ssv

HERE = Path(__file__).resolve().parent


_SETS = ssv.Folder(HERE, "controller profile")
names, path, load, sources = _SETS.names, _SETS.path, _SETS.load, _SETS.sources
