"""The two profiles `quadfmu simulate --profile` runs: the paper's reproduction, and the flight.

- **paper**: the reproduction as it stands (docs/DEPARTURES.md): the channel plant of eqs. (2)-(3)
  with the Sect. 5 faults and disturbances, the controller's paper profile, h = 1 ms.
- **flight**: the physical vehicle (plant_fmu/vehicles/paper_x.ssv: Table 1's rigid body of
  eq. (1) on four x500-class rotors with a mixer, rotor limits and motor lag), the physical
  scenario below, and the controller's flight profile (controller_fmu/profiles/flight.ssv), at
  the paper's h = 5 ms.

The physical scenario keeps Sect. 5's reference, initial state and fault timing and scales the
magnitudes to what the vehicle can do (the derivation is in docs/FLIGHT.md, "The physical
scenario"): every rotor at 0.8 effectiveness from t = 0 (the paper's rho_i = 0.8 from t = 0, moved
from the channels to the rotors), the paper's bias waveforms at 20 % of each channel's authority,
and Table 1's disturbance waveforms at 10 % of it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from controller_fmu import profiles as controller_profiles
from plant_fmu import vehicles
from plant_fmu.parameters import PlantParameters

from .scenario import STEP, STOP_TIME, Scenario

PROFILES = ("paper", "flight")

# Authority of each channel of paper_x with its rotors at 0.8 effectiveness, around hover
# (thrust m g, so each rotor at 4.9 N of 6.84 N: 1.94 N of headroom): roll and pitch
# 4 * 1.94 N * a/sqrt(2) = 1.097 N m, i.e. 5.487 N in the units of tau_phi = moment / a (eq. 1);
# yaw 4 * 1.94 N * k_m = 0.1242 N m; z 4 * 1.94 N = 7.76 N; x, y m g tan(30 deg) = 11.32 N.
AUTHORITY = (5.487, 5.487, 0.1242, 7.76, 11.32, 11.32)  # N, N, N m, N, N, N (channel input units)
BIAS_FRACTION = 0.20  # 1, bias amplitude / authority
DISTURBANCE_FRACTION = 0.10  # 1, disturbance force / authority
ROTOR_EFFECTIVENESS = 0.8  # 1, every rotor, from t = 0 (Sect. 5: rho_i = 0.8 from t = 0)
PLANT_SUBSTEP = 1e-3  # s, the plant integrates at this step or finer


def _disturbance_amplitude(i: int) -> float:
    """rad/s^2 or m/s^2: the acceleration of DISTURBANCE_FRACTION of channel i's authority,
    through the input gain g_i of eqs. (2)-(3) (a/Ix, a/Iy, 1/Iz, 1/m, 1/m, 1/m)."""
    return DISTURBANCE_FRACTION * AUTHORITY[i] * PlantParameters().g_i[i]


def physical_faults() -> dict:
    """The physical scenario's faults and disturbances, as plant FMU start values."""
    out: dict = {}
    for i in range(6):
        out[f"rho_{i + 1}"] = 1.0  # the loss of effectiveness is on the rotors
        out[f"b_amp_{i + 1}"] = round(BIAS_FRACTION * AUTHORITY[i], 5)
        out[f"d_amp_{i + 1}"] = round(_disturbance_amplitude(i), 5)
    for k in range(1, 5):
        out[f"rho_r_{k}"] = ROTOR_EFFECTIVENESS
        out[f"t_rho_r_{k}"] = 0.0
    return out


@dataclass(frozen=True)
class Profile:
    name: str
    title: str
    h: float  # s, default communication step
    vehicle: Optional[str]  # plant_fmu/vehicles/<name>.ssv, None: the paper's channel plant
    controller_profile: str  # controller_fmu/profiles/<name>.ssv


PAPER = Profile("paper", "the paper's profile on the paper's plant (eqs. 2-3, Sect. 5 faults)", STEP, None, "paper")
FLIGHT = Profile("flight", "the flight profile on the physical vehicle (paper_x: rigid body, 4 rotors)",
                 0.005, "paper_x", "flight")
_BY_NAME = {p.name: p for p in (PAPER, FLIGHT)}


def profile(name: str) -> Profile:
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"profile = {name!r} is not one of {', '.join(PROFILES)}") from None


def plant_start_values(p: Profile, h: float) -> dict:
    """The plant's start values of a profile at communication step h."""
    if p.vehicle is None:
        return {}
    return {**vehicles.load(p.vehicle), **physical_faults(), "n_sub": max(1, math.ceil(h / PLANT_SUBSTEP - 1e-9))}


def scenario(name: str, *, t_stop: float = STOP_TIME, h: Optional[float] = None, plant: Optional[dict] = None,
             controller: Optional[dict] = None, coupling: str = "gauss-seidel") -> Scenario:
    """The Scenario of profile `name`; plant/controller override its start values by name."""
    p = profile(name)
    h = p.h if h is None else h
    # paper.ssv is every default written out: nothing to override (and the paper's Scenario stays
    # the one the reproduction and its evidence were made with)
    ctrl = {} if p.controller_profile == "paper" else controller_profiles.load(p.controller_profile)
    return Scenario(t_stop=t_stop, h=h, plant={**plant_start_values(p, h), **(plant or {})},
                    controller={**ctrl, **(controller or {})}, coupling=coupling, profile=p.name)
