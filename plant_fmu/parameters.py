"""Parameters of the quadrotor plant with actuator faults and disturbances.

Paper: "Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV
with Actuator Faults", Int. J. Fuzzy Systems (2022), Sect. 2.1 (eqs. 1-3), Sect. 5, Table 1.

Channels i = 1..6 are (phi, theta, psi, z, x, y) as in the paper. Every per-channel value is a
6-tuple in that order; every per-rotor value (actuation = "rotors") is a 4-tuple in rotor order
j = 1..4 (plant_fmu/README.md, "Rotors"). All values are SI.
"""
from __future__ import annotations

import math
import logging
from dataclasses import dataclass, field, fields

log = logging.getLogger(__name__)

CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
N_CHANNELS = 6
N_ROTORS = 4
PLANT_FORMS = ("rigid_body", "channel")
ACTUATIONS = ("channel", "rotors")  # "channel": the commands act as they are; "rotors": through a mixer
LAYOUTS = ("x", "plus")  # rotor 1 at +45 deg ("x") or 0 deg ("plus") from body x, then 90 deg apart, CCW
# fields with one entry per rotor (all other tuple fields have one per channel)
ROTOR_FIELDS = ("rho_r", "t_rho_r", "t_stuck", "b_r", "t_b_r")


def _six(*values: float) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _four(value: float) -> tuple[float, ...]:
    return (float(value),) * N_ROTORS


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

    # --- disturbances, Table 1: d_i = d_scale*d_amp_i*sin(pi*t/d_div_i + d_phase_i) [rad/s^2, m/s^2]
    d_scale: float = 1.0  # 1, 0 switches disturbances off
    d_amp: tuple[float, ...] = field(default=_six(1, 1, 1, 1, 1, 1))  # rad/s^2, m/s^2: Table 1 has 1
    d_div: tuple[float, ...] = field(default=_six(5, 6, 7, 7, 8, 9))  # 1, d_i = sin(pi t / d_div_i + ...)
    d_phase: tuple[float, ...] = field(  # rad; d2 and d4 are cosines
        default=_six(0, math.pi / 2, 0, math.pi / 2, 0, 0)
    )

    # --- physical limits (not in the paper; a real vehicle has them) ---
    tau_T_min: float = 0.0  # N, rotors cannot pull: thrust is never negative
    tau_T_max: float = math.inf  # N, thrust ceiling (inf: none)
    tau_rp_max: float = math.inf  # N, symmetric bound on tau_phi and tau_theta (inf: none)
    tau_psi_max: float = math.inf  # N m, symmetric bound on tau_psi (inf: none)
    # deprecated alias (one bound for N and N m): when finite it also bounds all three torques
    torque_max: float = math.inf  # N or N m (inf: none)

    # --- rotor-level actuation (not in the paper; plant_fmu/README.md, "Rotors") ---
    actuation: str = "channel"  # "channel": commands act directly; "rotors": mixer -> 4 rotor thrusts
    layout: str = "x"  # "x" or "plus", rotor j at angle (45 or 0) + 90*(j-1) deg from body x, CCW
    f_max: float = 8.55  # N, thrust of one rotor at most (PX4 x500: 8.54858e-06 N s^2 x (1000 rad/s)^2)
    k_m: float = 0.016  # m, yaw moment per rotor = k_m * thrust (PX4 x500 momentConstant)
    tau_motor: float = 0.0  # s, first-order motor time constant (0: none, thrust follows the mixer)
    # per-rotor faults: thrust_j = clip(rho_r_j*s_j + b_r_j, 0, f_max), s_j the motor's thrust
    rho_r: tuple[float, ...] = field(default=_four(1.0))  # 1, rotor effectiveness in [0, 1]
    t_rho_r: tuple[float, ...] = field(default=_four(0.0))  # s, its onset
    t_stuck: tuple[float, ...] = field(default=_four(math.inf))  # s, motor thrust frozen from here (inf: never)
    b_r: tuple[float, ...] = field(default=_four(0.0))  # N, rotor thrust bias
    t_b_r: tuple[float, ...] = field(default=_four(0.0))  # s, its onset

    # --- model form and integration ---
    form: str = "rigid_body"  # "rigid_body": eq. (1) translation through the attitude; "channel": eq. (3) driven by u4..u6
    n_sub: int = 1  # 1, RK4 sub-steps per communication step

    # --- initial state, Sect. 5: [phi, theta, psi, z, x, y] = [0, 0, pi/4, 1, 1, 0] ---
    eta0: tuple[float, ...] = field(default=_six(0, 0, math.pi / 4, 1, 1, 0))  # rad, m
    eta_dot0: tuple[float, ...] = field(default=_six(0, 0, 0, 0, 0, 0))  # rad/s, m/s

    # --- measurement noise (not in the paper; plant_fmu/sensors.py): the measured outputs
    # phi_m .. y_dot_m are the state plus zero-mean Gaussian noise of these standard deviations,
    # white (noise_tc = 0) or first-order Gauss-Markov with correlation time noise_tc ---
    sd_eta: tuple[float, ...] = field(default=_six(0, 0, 0, 0, 0, 0))  # rad, m
    sd_eta_dot: tuple[float, ...] = field(default=_six(0, 0, 0, 0, 0, 0))  # rad/s, m/s
    noise_tc: float = 0.0  # s
    noise_seed: int = 0  # 1

    @property
    def noisy(self) -> bool:
        return any(self.sd_eta) or any(self.sd_eta_dot)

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

    @property
    def rotor_geometry(self) -> tuple[tuple[float, float, float], ...]:
        """(x_j [m], y_j [m], spin sign s_j) of rotors j = 1..4: at distance a from the centre,
        rotor 1 at 45 deg ("x") or 0 deg ("plus") from the body x axis, then every 90 deg
        counter-clockwise seen from above (z up); s_j = +1, -1, +1, -1 is the sign of the rotor's
        reaction yaw moment s_j*k_m*thrust_j (alternating spin)."""
        first = math.pi / 4 if self.layout == "x" else 0.0
        out = []
        for j in range(N_ROTORS):
            angle = first + j * math.pi / 2
            out.append((self.a * math.cos(angle), self.a * math.sin(angle), 1.0 if j % 2 == 0 else -1.0))
        return tuple(out)


def _check(name: str, value: float, ok: bool, valid: str) -> None:
    if not ok:
        if valid == "finite":
            raise ValueError(f"plant parameter {name} = {value!r} is outside the valid range: finite numbers")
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
            n = N_ROTORS if f.name in ROTOR_FIELDS else N_CHANNELS
            if len(v) != n:
                raise ValueError(f"plant parameter {f.name} has {len(v)} entries; it needs {n}")
            for i, x in enumerate(v, start=1):
                if f.name == "t_stuck":  # inf: never
                    _check(f"{f.name}_{i}", x, not math.isnan(x), "[-inf, inf] (inf: never)")
                else:
                    _check(f"{f.name}_{i}", x, math.isfinite(x), "finite")
    for i, w in enumerate(p.d_amp, start=1):
        _check(f"d_amp_{i}", w, w >= 0.0, "[0, inf)")
    for i, r in enumerate(p.rho, start=1):
        _check(f"rho_{i}", r, 0.0 < r <= 1.0, "(0, 1]")
    for i, w in enumerate(p.d_div, start=1):
        _check(f"d_div_{i}", w, w != 0.0, "nonzero")
    _check("tau_T_min", p.tau_T_min, math.isfinite(p.tau_T_min) and p.tau_T_min >= 0, "[0, tau_T_max)")
    _check("tau_T_max", p.tau_T_max, p.tau_T_max > p.tau_T_min, f"({p.tau_T_min}, inf]")
    for name in ("tau_rp_max", "tau_psi_max", "torque_max"):
        v = getattr(p, name)
        _check(name, v, v > 0, "(0, inf]")
    if math.isfinite(p.torque_max):
        log.warning("plant parameter torque_max is deprecated (it bounds tau_phi, tau_theta [N] and "
                    "tau_psi [N m] alike): use tau_rp_max [N] and tau_psi_max [N m]")
    _check("form", p.form, p.form in PLANT_FORMS, str(PLANT_FORMS))
    _check("actuation", p.actuation, p.actuation in ACTUATIONS, str(ACTUATIONS))
    _check("layout", p.layout, p.layout in LAYOUTS, str(LAYOUTS))
    _check("f_max", p.f_max, math.isfinite(p.f_max) and p.f_max > 0, "(0, inf)")
    _check("k_m", p.k_m, math.isfinite(p.k_m) and p.k_m > 0, "(0, inf)")
    _check("tau_motor", p.tau_motor, math.isfinite(p.tau_motor) and p.tau_motor >= 0, "[0, inf) (0: no lag)")
    for i, r in enumerate(p.rho_r, start=1):
        _check(f"rho_r_{i}", r, 0.0 <= r <= 1.0, "[0, 1]")
    if p.actuation == "rotors" and p.form != "rigid_body":
        raise ValueError(f"plant parameter form = {p.form!r} cannot be combined with actuation = 'rotors': "
                         "the rotors produce a thrust and body moments, which drive translation only "
                         "through the attitude (form = 'rigid_body'); the channel form's virtual forces "
                         "u_4..u_6 have no rotor equivalent")
    _check("n_sub", p.n_sub, isinstance(p.n_sub, int) and p.n_sub >= 1, "integers >= 1")
    for name in ("sd_eta", "sd_eta_dot"):
        for i, x in enumerate(getattr(p, name), start=1):
            _check(f"{name}_{i}", x, x >= 0.0, "[0, inf) (0: exact)")
    _check("noise_tc", p.noise_tc, math.isfinite(p.noise_tc) and p.noise_tc >= 0, "[0, inf) (0: white)")
    _check("noise_seed", p.noise_seed, isinstance(p.noise_seed, int) and not isinstance(p.noise_seed, bool)
           and 0 <= p.noise_seed < 2 ** 31, "integers in [0, 2^31)")
