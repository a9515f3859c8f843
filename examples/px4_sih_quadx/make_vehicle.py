"""Write vehicle.ssv: PX4's SIH quadrotor X (its simulator-in-hardware defaults) as a rotor vehicle
of QuadrotorPlant.fmu, the "own vehicle" of README's walk-through (python
examples/px4_sih_quadx/make_vehicle.py). Every number from PX4-Autopilot
src/modules/simulation/simulator_sih/sih_params.c."""
from __future__ import annotations

import math
from pathlib import Path

from fmu_common import ssv

SIH = ("PX4/PX4-Autopilot src/modules/simulation/simulator_sih/sih_params.c "
       "(commit 5b352f5c5a072e13a13af6577978a530abae2350)")
L_ARM = 0.2  # m, SIH_L_ROLL = SIH_L_PITCH: half the distance between the left and right (front and rear) motors
T_MAX, Q_MAX = 5.0, 0.1  # N, N m: SIH_T_MAX, SIH_Q_MAX (one propeller at full speed)

VALUES = {"m": 1.0, "g": 9.8, "a": math.sqrt(2) * L_ARM, "Ix": 0.025, "Iy": 0.025, "Iz": 0.030, "Jr": 0.0,
          "varpi_r": 0.0, "form": "rigid_body", "actuation": "rotors", "layout": "x", "f_max": T_MAX,
          "k_m": Q_MAX / T_MAX, "tau_motor": 0.05}
SOURCES = {
    "m": f"{SIH}: SIH_MASS", "g": "standard gravity rounded as in the paper's Table 1",
    "a": f"{SIH}: SIH_L_ROLL = SIH_L_PITCH = {L_ARM} m (the lever of an X layout), so sqrt(2) x {L_ARM} m "
         "from the centre to each rotor",
    "Ix": f"{SIH}: SIH_IXX", "Iy": f"{SIH}: SIH_IYY", "Iz": f"{SIH}: SIH_IZZ (SIH_IXY, SIH_IXZ, SIH_IYZ are 0)",
    "Jr": "0: SIH has no rotor inertia", "varpi_r": "0: SIH has no gyroscopic rotor term",
    "form": "the rigid body of eq. (1), which the rotor actuation needs",
    "actuation": "four rotors (SIH: quadrotor X)", "layout": f"{SIH}: quadrotor X",
    "f_max": f"{SIH}: SIH_T_MAX, the thrust of one propeller at full speed",
    "k_m": f"{SIH}: SIH_Q_MAX / SIH_T_MAX = {Q_MAX} N m / {T_MAX} N",
    "tau_motor": f"{SIH}: SIH_T_TAU, the thruster time constant (2.5 times the x500's 0.02 s). SIH's linear "
                 "drag (SIH_KDV 1 N/(m/s), SIH_KDW 0.025 N m/(rad/s)) is not modelled: the plant has none",
}

if __name__ == "__main__":
    ssv.write(Path(__file__).resolve().parent / "vehicle.ssv", VALUES, name="px4_sih_quadx", sources=SOURCES,
              description="PX4 SIH quadrotor X (simulator-in-hardware defaults), an example of one's own vehicle")
