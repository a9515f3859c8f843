"""Write plant_fmu/scenarios/<vehicle>.ssv for every vehicle (python -m plant_fmu.scenarios.make).

The values are orchestration.study.profiles.physical_faults(vehicle), the scenario that
`quadfmu simulate --profile flight|x500` runs; the .ssv files ship them to hosts that load the
plant with a parameter file, and the profiled plant FMUs (plant_fmu/profiled.py) start from them.
"""
from __future__ import annotations

from fmu_common import ssv

from .. import vehicles
from . import FOLDER

SOURCE = "orchestration/study/profiles.py physical_faults (docs/FLIGHT.md, \"The physical scenario\")"


def why(name: str) -> str:
    if name.startswith("rho_r_"):
        return f"every rotor at ROTOR_EFFECTIVENESS from t = 0 (Sect. 5's rho_i = 0.8, moved to the rotors); {SOURCE}"
    if name.startswith("t_rho_r_"):
        return f"the rotor loss from t = 0; {SOURCE}"
    if name.startswith("rho_"):
        return f"no loss of effectiveness on the channels: it is on the rotors; {SOURCE}"
    if name.startswith("b_amp_"):
        return f"the paper's bias waveform at BIAS_FRACTION (20 %) of the channel's authority; {SOURCE}"
    if name.startswith("d_amp_"):
        return f"Table 1's disturbance waveform at DISTURBANCE_FRACTION (10 %) of the channel's authority; {SOURCE}"
    return SOURCE


def main() -> None:
    from orchestration.study.profiles import physical_faults

    for vehicle in vehicles.names():
        values = physical_faults(vehicle)
        ssv.write(FOLDER / f"{vehicle}.ssv", values, name=f"{vehicle}_scenario",
                  sources={k: why(k) for k in values},
                  description=f"the physical scenario of {vehicle}: faults and disturbances scaled to its authority")


if __name__ == "__main__":
    main()
