"""The profiles `quadfmu simulate --profile` runs: the paper's reproduction, the flight profile and the x500's.

- **paper**: the reproduction as it stands (docs/DEPARTURES.md): the channel plant of eqs. (2)-(3)
  with the Sect. 5 faults and disturbances, the controller's paper profile, h = 1 ms.
- **flight**: the physical vehicle (plant_fmu/vehicles/paper_x.ssv: Table 1's rigid body of
  eq. (1) on four x500-class rotors with a mixer, rotor limits and motor lag), the physical
  scenario below, and the controller's flight profile (controller_fmu/profiles/flight.ssv), at
  the paper's h = 5 ms.
- **x500**: the PX4 x500 (plant_fmu/vehicles/x500.ssv), its physical scenario (authority()
  below), and the controller's x500 profile (controller_fmu/profiles/x500.ssv), at h = 5 ms.
- **x500_exact**: the same vehicle and scenario with controller_fmu/profiles/x500_exact.ssv
  (x500.ssv with lower trigger thresholds, for exact measurements).

The physical scenario keeps Sect. 5's reference, initial state and fault timing and scales the
magnitudes to what the vehicle can do (the derivation is in docs/FLIGHT.md, "The physical
scenario"): every rotor at 0.8 effectiveness from t = 0 (the paper's rho_i = 0.8 from t = 0, moved
from the channels to the rotors), the paper's bias waveforms at 20 % of each channel's authority,
and Table 1's disturbance waveforms at 10 % of it.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from controller_fmu import profiles as controller_profiles
from fmu_common import ssv
from plant_fmu import vehicles
from plant_fmu.parameters import PlantParameters

from ..fmi.master import check_step
from .start_values import check_parameter_file
from .scenario import STEP, STOP_TIME, Scenario

PROFILES = ("paper", "flight", "x500", "x500_exact")

# Authority of each channel of paper_x with its rotors at 0.8 effectiveness, around hover
# (thrust m g, so each rotor at 4.9 N of 6.84 N: 1.94 N of headroom): roll and pitch
# 4 * 1.94 N * a/sqrt(2) = 1.097 N m, i.e. 5.487 N in the units of tau_phi = moment / a (eq. 1);
# yaw 4 * 1.94 N * k_m = 0.1242 N m; z 4 * 1.94 N = 7.76 N; x, y m g tan(30 deg) = 11.32 N.
AUTHORITY = (5.487, 5.487, 0.1242, 7.76, 11.32, 11.32)  # N, N, N m, N, N, N (channel input units)
BIAS_FRACTION = 0.20  # 1, bias amplitude / authority
DISTURBANCE_FRACTION = 0.10  # 1, disturbance force / authority
ROTOR_EFFECTIVENESS = 0.8  # 1, every rotor, from t = 0 (Sect. 5: rho_i = 0.8 from t = 0)
PLANT_SUBSTEP = 1e-3  # s, the plant integrates at this step or finer


TILT_AUTHORITY = math.radians(30.0)  # rad, the x, y authority is m g tan(30 deg)


def authority(v: dict) -> tuple[float, ...]:
    """Authority of each channel of a rotor vehicle (its .ssv values: m, g, a, f_max, k_m, layout)
    with every rotor at ROTOR_EFFECTIVENESS, around hover, in channel input units (N, N, N m, N,
    N, N): the derivation of docs/FLIGHT.md, "The physical scenario". Each rotor hovers at m g / 4
    and has ROTOR_EFFECTIVENESS f_max - m g / 4 of headroom up; roll and pitch move two rotors up
    and two down by it (X layout: lever a/sqrt(2) each; plus: one pair, lever a), in units of
    tau_phi = moment / a (eq. 1); yaw moves all four by it (k_m per newton); z is the headroom of
    all four; x, y is m g tan(30 deg)."""
    m, g, a, f_max, k_m = (float(v[k]) for k in ("m", "g", "a", "f_max", "k_m"))
    headroom = ROTOR_EFFECTIVENESS * f_max - m * g / 4  # N per rotor
    if headroom <= 0:
        raise ValueError(f"vehicle f_max = {f_max!r} N: with the rotors at {ROTOR_EFFECTIVENESS} they cannot "
                         f"carry m g / 4 = {m * g / 4:.4g} N each; f_max must exceed {m * g / 4 / ROTOR_EFFECTIVENESS:.4g} N")
    layout = v.get("layout", "x")
    if layout == "x":
        roll_moment = 4 * headroom * a / math.sqrt(2)
    elif layout == "plus":
        roll_moment = 2 * headroom * a
    else:
        raise ValueError(f"vehicle layout = {layout!r} is not one of x, plus")
    xy = m * g * math.tan(TILT_AUTHORITY)
    return (roll_moment / a, roll_moment / a, 4 * headroom * k_m, 4 * headroom, xy, xy)


def _vehicle_g_i(v: dict) -> tuple[float, ...]:
    """The input gains g_i of eqs. (2)-(3) of a vehicle (a/Ix, a/Iy, 1/Iz, 1/m, 1/m, 1/m)."""
    return PlantParameters(m=float(v["m"]), a=float(v["a"]), Ix=float(v["Ix"]), Iy=float(v["Iy"]),
                           Iz=float(v["Iz"])).g_i


def _disturbance_amplitude(i: int) -> float:
    """rad/s^2 or m/s^2: the acceleration of DISTURBANCE_FRACTION of channel i's authority,
    through the input gain g_i of eqs. (2)-(3) (a/Ix, a/Iy, 1/Iz, 1/m, 1/m, 1/m)."""
    return DISTURBANCE_FRACTION * AUTHORITY[i] * PlantParameters().g_i[i]


def physical_faults(vehicle: str = "paper_x", values: Optional[dict] = None) -> dict:
    """The physical scenario's faults and disturbances for a vehicle, as plant FMU start values
    (`values`: the vehicle's, when the caller has loaded them already). paper_x keeps its
    constants AUTHORITY (every flight number in the evidence was made with them;
    tests/test_profiles.py checks them against authority()); any other vehicle gets authority()."""
    if vehicle == "paper_x":
        auth, acc = AUTHORITY, [_disturbance_amplitude(i) for i in range(6)]
    else:
        v = load_vehicle(vehicle) if values is None else values
        auth = authority(v)
        acc = [DISTURBANCE_FRACTION * A * g for A, g in zip(auth, _vehicle_g_i(v))]
    out: dict = {}
    for i in range(6):
        out[f"rho_{i + 1}"] = 1.0  # the loss of effectiveness is on the rotors
        out[f"b_amp_{i + 1}"] = round(BIAS_FRACTION * auth[i], 5)
        out[f"d_amp_{i + 1}"] = round(acc[i], 5)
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
X500 = Profile("x500", "the x500 profile on the PX4 x500 (rigid body, 4 rotors)", 0.005, "x500", "x500")
X500_EXACT = Profile("x500_exact", "the x500_exact profile (lower trigger thresholds, for exact measurements) on the PX4 x500",
                     0.005, "x500", "x500_exact")
_BY_NAME = {p.name: p for p in (PAPER, FLIGHT, X500, X500_EXACT)}


_CUSTOM: dict[str, Profile] = {}  # made by with_files in this process, so profile(name) finds them too

# what a vehicle file needs for the rotor scenario (authority()) and the controller's model values
VEHICLE_KEYS = ("m", "g", "a", "Ix", "Iy", "Iz", "f_max", "k_m", "layout", "tau_motor")


def profile(name: str) -> Profile:
    try:
        return _BY_NAME.get(name) or _CUSTOM[name]
    except KeyError:
        raise ValueError(f"profile = {name!r} is not one of {', '.join(PROFILES)}") from None


def load_vehicle(ref: str) -> dict:
    """A rotor vehicle's values: a shipped vehicle (plant_fmu/vehicles/) or the path of an .ssv file
    of one's own; ValueError naming what is missing or not a rotor vehicle."""
    v = vehicles.load(ref)
    missing = [k for k in VEHICLE_KEYS if k not in v]
    if missing:
        raise ValueError(f"vehicle {ref!r} has no {', '.join(missing)}: a rotor vehicle needs "
                         f"{', '.join(VEHICLE_KEYS)} (plant_fmu/vehicles/x500.ssv is one)")
    for k, want in (("form", "rigid_body"), ("actuation", "rotors")):
        if v.get(k, want) != want:
            raise ValueError(f"vehicle {ref!r}: {k} = {v[k]!r}, but a rotor vehicle has {k} = {want!r}")
    for k in VEHICLE_KEYS:
        if k != "layout" and (isinstance(v[k], bool) or not isinstance(v[k], (int, float))):
            raise ValueError(f"vehicle {ref!r}: {k} = {v[k]!r} is not a number (an ssv:Real)")
    check_parameter_file("vehicle", ref, "plant", v)  # the plant's own names and checks
    authority(v)  # refuses a vehicle whose rotors cannot carry it
    return {**v, "form": "rigid_body", "actuation": "rotors"}


NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")  # what names folders, archives and FMU model identifiers


def _label(kind: str, ref: str, shipped) -> tuple[str, str]:
    """(the name, the reference to load) of a vehicle or controller profile: a shipped one by its
    name, or an .ssv file by its ssv:ParameterSet name, which must be a plain name (it names
    results folders, archives and FMUs) and not a shipped one's, unless the file is that one."""
    if not ref.endswith(".ssv"):
        return ref, ref
    name = ssv.set_name(ref)
    if not NAME.fullmatch(name):
        raise ValueError(f"{kind} {ref!r}: its name {name!r} (the ssv:ParameterSet name) is not a plain name: "
                         "letters, digits and '_', not starting with a digit (it names the results, archives "
                         "and FMUs)")
    if name in shipped.names():
        if Path(ref).resolve() == shipped.path(name).resolve():
            return name, name  # the shipped file itself, by its path
        raise ValueError(f"{kind} {ref!r}: its name {name!r} is the shipped {kind} {name!r}'s; give the file "
                         "a name of its own (the ssv:ParameterSet name)")
    return name, ref


def with_files(base: str, *, vehicle: Optional[str] = None, controller_profile: Optional[str] = None) -> Profile:
    """Rotor profile `base` with its vehicle and/or its controller profile replaced, each a shipped
    name or the path of an .ssv file (README, "Your own vehicle"). The scenario's faults and
    disturbances are scaled to that vehicle's authority as for the x500 (authority())."""
    p = profile(base)
    if p.vehicle is None:
        raise ValueError(f"profile = {base!r}: a vehicle or controller profile of one's own goes with a rotor "
                         f"profile ({', '.join(n for n, q in _BY_NAME.items() if q.vehicle)}), not the paper's "
                         "channel plant")
    vehicle = p.vehicle if vehicle is None else str(vehicle)
    ctrl = p.controller_profile if controller_profile is None else str(controller_profile)
    load_vehicle(vehicle)
    # a bad file is named before any run (and before any folder is made)
    check_parameter_file("controller profile", ctrl, "controller", controller_profiles.load(ctrl))
    vehicle, ctrl = _label("vehicle", vehicle, vehicles), _label("controller profile", ctrl, controller_profiles)
    # named by the parameter sets' own names: the controller profile's, and the vehicle's when the
    # profile is a shipped one on another vehicle (x500 on px4_sih_quadx: "x500_on_px4_sih_quadx")
    if (vehicle[0], ctrl[0]) == (p.vehicle, p.controller_profile):
        return p
    name = ctrl[0]
    if name in _BY_NAME:  # a shipped profile's name stays that profile's
        name = f"{name}_on_{vehicle[0]}"
    vehicle, ctrl = vehicle[1], ctrl[1]
    q = Profile(name, f"controller profile {ctrl} on vehicle {vehicle} (rigid body, 4 rotors)", p.h, vehicle, ctrl)
    _CUSTOM[name] = q
    return q


def chosen(profile: Optional[str], *, vehicle: Optional[str] = None, controller_profile: Optional[str] = None,
           default: str = "paper") -> "str | Profile":
    """What a command runs: `profile` (`default` when not given), or, with a vehicle and/or a
    controller profile of one's own, that rotor profile (x500 when not given) with those parts
    replaced (with_files)."""
    if vehicle is None and controller_profile is None:
        return profile or default
    return with_files(profile or "x500", vehicle=vehicle, controller_profile=controller_profile)


def vehicle_start_values(vehicle: str, h: float) -> dict:
    """The plant's start values of a rotor vehicle in its physical scenario at communication step h."""
    v = load_vehicle(vehicle)
    return {**v, **physical_faults(vehicle, v), "n_sub": max(1, math.ceil(h / PLANT_SUBSTEP - 1e-9))}


def plant_start_values(p: Profile, h: float) -> dict:
    """The plant's start values of a profile at communication step h."""
    return {} if p.vehicle is None else vehicle_start_values(p.vehicle, h)


def scenario(name: "str | Profile", *, t_stop: float = STOP_TIME, h: Optional[float] = None, plant: Optional[dict] = None,
             controller: Optional[dict] = None, coupling: str = "gauss-seidel") -> Scenario:
    """The Scenario of profile `name` (or of a Profile, e.g. from with_files); plant/controller
    override its start values by name."""
    p = name if isinstance(name, Profile) else profile(name)
    h = p.h if h is None else h
    check_step(h)
    if p.vehicle is not None and h / PLANT_SUBSTEP > 2 ** 31 - 1:  # n_sub is an FMI Integer
        raise ValueError(f"step h = {h:g} s is outside the valid range of the {p.name} profile, (0, "
                         f"{(2 ** 31 - 1) * PLANT_SUBSTEP:g}] s: the plant integrates in substeps of "
                         f"{PLANT_SUBSTEP * 1e3:g} ms, at most 2**31 - 1 of them per step")
    # paper.ssv is every default written out: nothing to override (and the paper's Scenario stays
    # the one the reproduction and its evidence were made with)
    ctrl = {} if p.controller_profile == "paper" else controller_profiles.load(p.controller_profile)
    return Scenario(t_stop=t_stop, h=h, plant={**plant_start_values(p, h), **(plant or {})},
                    controller={**ctrl, **(controller or {})}, coupling=coupling, profile=p.name)
