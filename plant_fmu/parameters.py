"""Parameters of the quadrotor plant with actuator faults and disturbances.

Paper: "Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV
with Actuator Faults", Int. J. Fuzzy Systems (2022), Sect. 2.1 (eqs. 1-3), Sect. 5, Table 1.

Channels i = 1..6 are (phi, theta, psi, z, x, y) as in the paper. Every per-channel value is a
6-tuple in that order. All values are SI.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
N_CHANNELS = 6
PLANT_FORMS = ("rigid_body", "channel")


def _six(*values: float) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


@dataclass(frozen=True)
class PlantParameters:
    """Physical parameters, faults, disturbances and limits of the plant (eqs. 1-3)."""

    # --- rigid body, Table 1 ---
    m: float = 2.0  # kg, mass
    g: float = 9.8  # m/s^2, gravitational acceleration
    a: float = 0.2  # m, arm length (centre to propeller shaft)
    Ix: float = 0.55  # kg m^2
    Iy: float = 0.51  # kg m^2
    Iz: float = 0.96  # kg m^2
    Jr: float = 0.01  # kg m^2, rotor inertia
    # rad/s, net rotor speed w1 - w2 + w3 - w4 in the gyroscopic term of eq. (1). The paper
    # gives no value; a symmetric quadrotor in hover has zero net rotor speed.
    varpi_r: float = 0.0

    # --- actuator faults, eqs. (2)-(3), Sect. 5: u_f = rho*u + b(t) ---
    rho: tuple[float, ...] = field(default=_six(0.8, 0.8, 0.8, 0.8, 0.8, 0.8))  # 1, effectiveness
    t_rho: tuple[float, ...] = field(default=_six(0, 0, 0, 0, 0, 0))  # s, loss-of-effectiveness onset
    # b_i(t) = b_amp*sin(b_freq*t + b_phase) for t >= b_onset, else 0
    b_amp: tuple[float, ...] = field(default=_six(5, 3, 4, 5, 4, 3))  # N (N m for psi)
    b_freq: tuple[float, ...] = field(default=_six(1, 1, 2, 0.5, 1, 2))  # rad/s
    b_phase: tuple[float, ...] = field(  # rad; cos(w t) = sin(w t + pi/2)
        default=_six(0, math.pi / 2, math.pi / 2, math.pi / 2, 0, 0)
    )
    b_onset: tuple[float, ...] = field(default=_six(8, 8, 8, 10, 10, 10))  # s

    # --- disturbances, Table 1: d_i = d_scale * sin(pi*t/d_period_i + d_phase_i) [rad/s^2, m/s^2]
    d_scale: float = 1.0  # 1, 0 switches disturbances off
    d_div: tuple[float, ...] = field(default=_six(5, 6, 7, 7, 8, 9))  # 1, d_i = sin(pi t / d_div_i + ...)
    d_phase: tuple[float, ...] = field(  # rad; d2 and d4 are cosines
        default=_six(0, math.pi / 2, 0, math.pi / 2, 0, 0)
    )

    # --- physical limits (not in the paper; a real vehicle has them) ---
    tau_T_min: float = 0.0  # N, rotors cannot pull: thrust is never negative
    tau_T_max: float = math.inf  # N, thrust ceiling (inf: none)
    torque_max: float = math.inf  # N or N m, symmetric bound on each torque input (inf: none)

    # --- model form and integration ---
    form: str = "rigid_body"  # "rigid_body": eq. (1) translation through the attitude; "channel": eq. (3) driven by u4..u6
    n_sub: int = 1  # 1, RK4 sub-steps per communication step

    # --- initial state, Sect. 5: [phi, theta, psi, z, x, y] = [0, 0, pi/4, 1, 1, 0] ---
    eta0: tuple[float, ...] = field(default=_six(0, 0, math.pi / 4, 1, 1, 0))  # rad, m
    eta_dot0: tuple[float, ...] = field(default=_six(0, 0, 0, 0, 0, 0))  # rad/s, m/s

    def __post_init__(self) -> None:
        validate(self)

    @property
    def g_i(self) -> tuple[float, ...]:
        """Input gains of eqs. (2)-(3): (a/Ix, a/Iy, 1/Iz, 1/m, 1/m, 1/m)."""
        return (self.a / self.Ix, self.a / self.Iy, 1.0 / self.Iz, 1.0 / self.m, 1.0 / self.m, 1.0 / self.m)

    @property
    def hover_thrust(self) -> float:
        """N, level trim thrust m*g. Eq. (3) applies rho_4 to the gravity-compensated force
        tau_T*cos(phi)*cos(theta) - m*g, so the trim is m*g whatever rho_4 is."""
        return self.m * self.g


def _check(name: str, value: float, ok: bool, valid: str) -> None:
    if not ok:
        raise ValueError(f"plant parameter {name} = {value!r} is outside the valid range {valid}")


def validate(p: PlantParameters) -> None:
    """Raise ValueError naming the parameter, its value and the valid range."""
    for name in ("m", "a", "Ix", "Iy", "Iz"):
        v = getattr(p, name)
        _check(name, v, math.isfinite(v) and v > 0, "(0, inf)")
    for name in ("g", "Jr"):
        v = getattr(p, name)
        _check(name, v, math.isfinite(v) and v >= 0, "[0, inf)")
    _check("varpi_r", p.varpi_r, math.isfinite(p.varpi_r), "finite")
    _check("d_scale", p.d_scale, math.isfinite(p.d_scale) and p.d_scale >= 0, "[0, inf)")
    for f in fields(p):
        v = getattr(p, f.name)
        if isinstance(v, tuple):
            if len(v) != N_CHANNELS:
                raise ValueError(f"plant parameter {f.name} has {len(v)} entries; it needs {N_CHANNELS}")
            for i, x in enumerate(v, start=1):
                _check(f"{f.name}_{i}", x, math.isfinite(x), "finite")
    for i, r in enumerate(p.rho, start=1):
        _check(f"rho_{i}", r, 0.0 < r <= 1.0, "(0, 1]")
    for i, w in enumerate(p.d_div, start=1):
        _check(f"d_div_{i}", w, w != 0.0, "nonzero")
    _check("tau_T_min", p.tau_T_min, math.isfinite(p.tau_T_min) and p.tau_T_min >= 0, "[0, tau_T_max)")
    _check("tau_T_max", p.tau_T_max, p.tau_T_max > p.tau_T_min, f"({p.tau_T_min}, inf]")
    _check("torque_max", p.torque_max, p.torque_max > 0, "(0, inf]")
    _check("form", p.form, p.form in PLANT_FORMS, str(PLANT_FORMS))
    _check("n_sub", p.n_sub, isinstance(p.n_sub, int) and p.n_sub >= 1, "integers >= 1")
