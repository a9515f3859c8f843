"""Write the vehicle sets of plant_fmu/vehicles/ (python -m plant_fmu.vehicles.make).

Every value carries its source. The .ssv files are what ships; this script is how they were
made, and tests/test_core_plant_rotors.py checks that the files still say what it writes.
"""
from __future__ import annotations

import math

from fmu_common import ssv

from . import FOLDER

TABLE1 = "the paper, Table 1"
PHYSICAL = "issue 8, the shared spec of the physical vehicle 'paper_x'"
PX4_BASE = ("PX4/PX4-gazebo-models models/x500_base/model.sdf "
            "(commit 008216ec29bd87a0226576f72d5c96c0bdf53ca8)")
PX4_MOTOR = ("PX4/PX4-gazebo-models models/x500/model.sdf "
             "(commit 0f0e45da735515fdecc36442a7b57e7a68a1e686), MulticopterMotorModel of rotor_0..3")
ROTOR_FORM = ("actuation 'rotors' (mixer, rotor limits, motor lag) needs form 'rigid_body' "
              "(plant_fmu/README.md)")

# --- PX4 x500 (Gazebo): base_link and four rotor links ---
X500_BASE_MASS = 2.0  # kg, base_link <mass>
X500_BASE_I = (0.02166666666666667, 0.02166666666666667, 0.04000000000000001)  # kg m^2, base_link ixx iyy izz
X500_ROTOR_MASS = 0.016076923076923075  # kg, rotor_j <mass>
X500_ROTOR_I = (3.8464910483993325e-07, 2.6115851691700804e-05, 2.649858234714004e-05)  # kg m^2, rotor ixx iyy izz
X500_ROTOR_POS = (0.174, 0.174, 0.06)  # m, |x|, |y|, z of the rotor_j <pose> (all four at +-0.174)
X500_MOTOR_CONSTANT = 8.54858e-06  # N s^2 (per (rad/s)^2), motorConstant
X500_MAX_ROT_VELOCITY = 1000.0  # rad/s, maxRotVelocity
X500_MOMENT_CONSTANT = 0.016  # m, momentConstant
X500_TIME_CONSTANTS = (0.0125, 0.025)  # s, timeConstantUp, timeConstantDown


def x500_rigid_body() -> tuple[float, tuple[float, float, float]]:
    """Mass and inertia of the whole x500 (base_link + 4 rotors) about its centre of mass.
    Rotor inertias about x and y are averaged over a revolution (a spinning blade)."""
    m_r = X500_ROTOR_MASS
    M = X500_BASE_MASS + 4 * m_r
    px, py, pz = X500_ROTOR_POS
    zc = 4 * m_r * pz / M  # the rotors sit 0.06 m above the base_link origin
    i_spin = 0.5 * (X500_ROTOR_I[0] + X500_ROTOR_I[1])
    Ix = X500_BASE_I[0] + 4 * (i_spin + m_r * (py ** 2 + pz ** 2)) - M * zc ** 2
    Iy = X500_BASE_I[1] + 4 * (i_spin + m_r * (px ** 2 + pz ** 2)) - M * zc ** 2
    Iz = X500_BASE_I[2] + 4 * (X500_ROTOR_I[2] + m_r * (px ** 2 + py ** 2))
    return M, (Ix, Iy, Iz)


def vehicles() -> dict[str, tuple[str, dict, dict]]:
    """name -> (description, values, sources)."""
    lag = 0.02
    lag_src = (f"{PX4_MOTOR}: timeConstantUp {X500_TIME_CONSTANTS[0]} s, timeConstantDown "
               f"{X500_TIME_CONSTANTS[1]} s; one constant for both directions, as for 'paper_x'")
    f_max = X500_MOTOR_CONSTANT * X500_MAX_ROT_VELOCITY ** 2
    f_src = (f"{PX4_MOTOR}: motorConstant {X500_MOTOR_CONSTANT} N s^2 x maxRotVelocity "
             f"{X500_MAX_ROT_VELOCITY:g} rad/s squared = {f_max:.5f} N")
    paper_x = (
        {"m": 2.0, "g": 9.8, "a": 0.2, "Ix": 0.55, "Iy": 0.51, "Iz": 0.96, "Jr": 0.01, "varpi_r": 0.0,
         "form": "rigid_body", "actuation": "rotors", "layout": "x", "f_max": 8.55,
         "k_m": X500_MOMENT_CONSTANT, "tau_motor": lag},
        {"m": TABLE1, "g": TABLE1, "a": f"{TABLE1} (centre to rotor shaft)", "Ix": TABLE1, "Iy": TABLE1,
         "Iz": TABLE1, "Jr": TABLE1,
         "varpi_r": "not in the paper; a symmetric quadrotor in hover has zero net rotor speed",
         "form": ROTOR_FORM, "actuation": PHYSICAL, "layout": f"{PHYSICAL}: X layout, rotors at +-45 and +-135 deg",
         "f_max": f"{PHYSICAL}, from {f_src}",
         "k_m": f"{PHYSICAL}, from {PX4_MOTOR}: momentConstant", "tau_motor": f"{PHYSICAL}, from {lag_src}"},
    )
    M, (Ix, Iy, Iz) = x500_rigid_body()
    arm = math.hypot(X500_ROTOR_POS[0], X500_ROTOR_POS[1])
    body = (f"{PX4_BASE}: base_link mass {X500_BASE_MASS} kg and inertia {X500_BASE_I} kg m^2, plus four "
            f"rotor links ({X500_ROTOR_MASS:.6f} kg, inertia {X500_ROTOR_I}, at (+-{X500_ROTOR_POS[0]}, "
            f"+-{X500_ROTOR_POS[1]}, {X500_ROTOR_POS[2]}) m), about the common centre of mass; rotor "
            "ixx/iyy averaged over a revolution (plant_fmu/vehicles/make.py, x500_rigid_body)")
    x500 = (
        {"m": M, "g": 9.8, "a": arm, "Ix": Ix, "Iy": Iy, "Iz": Iz, "Jr": X500_ROTOR_I[2], "varpi_r": 0.0,
         "form": "rigid_body", "actuation": "rotors", "layout": "x", "f_max": f_max,
         "k_m": X500_MOMENT_CONSTANT, "tau_motor": lag},
        {"m": body, "g": "standard gravity rounded as in the paper's Table 1 (Gazebo's default world: 9.8 m/s^2)",
         "a": f"{PX4_BASE}: rotor_j at (+-0.174, +-0.174) m, so sqrt(2) x 0.174 m from the centre",
         "Ix": body, "Iy": body, "Iz": body, "Jr": f"{PX4_BASE}: rotor_j izz",
         "varpi_r": "0: the gyroscopic term of eq. (1) is left out, as for the paper's vehicle",
         "form": ROTOR_FORM, "actuation": "four rotors (PX4 x500 quadrotor)",
         "layout": f"{PX4_BASE}: rotors at (+-0.174, +-0.174) m, an X layout",
         "f_max": f_src,
         "k_m": f"{PX4_MOTOR}: momentConstant; turningDirection: diagonal pairs spin alike (cw front-left "
                "and rear-right, ccw front-right and rear-left), the plant's alternating signs",
         "tau_motor": lag_src},
    )
    return {
        "paper_x": ("The paper's vehicle (Table 1) with x500-class rotors: the physical vehicle of issue 8",
                    *paper_x),
        "x500": ("PX4 x500 quadrotor from PX4's Gazebo model (PX4/PX4-gazebo-models)", *x500),
    }


def main() -> None:
    for name, (description, values, srcs) in vehicles().items():
        assert set(srcs) == set(values), name
        ssv.write(FOLDER / f"{name}.ssv", values, name=name, sources=srcs, description=description)


if __name__ == "__main__":
    main()
