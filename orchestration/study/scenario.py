"""The paper's simulation study (Sect. 5) as a closed loop of the two FMUs.

Wiring: the plant's 12 measured states (phi_m .. y_dot_m: the states, plus the measurement noise
when the plant's sd_eta / sd_eta_dot are set) feed the controller's measurement inputs; the controller's held
thrust and torques (and, for the channel plant form, the virtual forces u_a_4..6) feed the
plant; the reference of Sect. 5 is an external input of the controller.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from controller_fmu.reference import paper_reference

from ..fmi.master import Component, Connection, Limit, run

CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
STATES = CHANNELS + tuple(f"{c}_dot" for c in CHANNELS)
PAPER_TABLE2_ETC = (712, 1636, 367, 271, 246, 260)  # Table 2, event-triggered transmissions
PAPER_TABLE2_TTC = 4000  # Table 2, time-triggered transmissions per channel (20 s at 5 ms)

# Defaults of the reproduction; each departure from the paper is argued in docs/DEPARTURES.md.
STOP_TIME = 20.0  # s, run length implied by Table 2 (4000 samples at 5 ms)
STEP = 0.001  # s, communication step (paper: 5 ms, which diverges within 0.05 s)
PLANT_FORM = "channel"  # eqs. (2)-(3) channel by channel; "rigid_body" diverged in every setting tried
T_SETTLE = 12.0  # s, errors "after convergence" are measured on [T_SETTLE, STOP_TIME]

CONNECTIONS = (
    [Connection(f"plant.{s}_m", f"controller.{s}") for s in STATES]
    + [Connection(f"controller.{u}", f"plant.{u}") for u in ("tau_T", "tau_phi", "tau_theta", "tau_psi")]
    + [Connection(f"controller.u_a_{i}", f"plant.u_{i}") for i in (4, 5, 6)]
)

# A run that crosses these has failed: the vehicle tipped over, the yaw loop lost its
# reference, or it flew off.
LIMITS = (
    [Limit(f"plant.{a}", math.pi / 2, "the vehicle tipped over") for a in ("phi", "theta")]
    + [Limit("plant.psi", math.pi, "yaw left (-pi, pi)")]
    + [Limit(f"plant.{p}", 100.0, "position diverged") for p in ("z", "x", "y")]
    + [Limit(f"plant.{s}_dot", 1e3, "rate diverged") for s in CHANNELS]
)


def settle_window(t_stop: float) -> float:
    """Start of the 'after convergence' window: T_SETTLE, or half the run when shorter."""
    return T_SETTLE if t_stop > T_SETTLE else 0.5 * t_stop


_REF_KEYS = tuple(f"controller.{n}" for n in ("psi_d", "z_d", "x_d", "y_d"))
_REF_DOT_KEYS = tuple(f"{k}_dot" for k in _REF_KEYS)


def reference_inputs(t: float) -> dict[str, float]:
    ref, ref_dot = paper_reference(t)
    out = dict(zip(_REF_KEYS, ref))  # keys made once: this runs at every step
    out.update(zip(_REF_DOT_KEYS, ref_dot))
    return out


@dataclass
class Scenario:
    """Settings of one closed-loop run; plant/controller hold FMU parameter overrides by name."""

    t_stop: float = STOP_TIME
    h: float = STEP
    plant: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    coupling: str = "gauss-seidel"
    profile: str = "paper"  # orchestration/study/profiles.py: what the start values above came from

    def plant_parameters(self) -> dict:
        return {"form": PLANT_FORM, **self.plant}

    @property
    def noisy(self) -> bool:
        """The plant measures with noise (plant_fmu/sensors.py)."""
        return any(isinstance(v, (int, float)) and v != 0 for k, v in self.plant.items() if k.startswith("sd_eta"))

    @property
    def has_rotors(self) -> bool:
        """The plant runs its rotor mixer (only then is plant.mixer_saturated a measurement)."""
        return self.plant_parameters().get("actuation") == "rotors"


def run_closed_loop(scenario: Optional[Scenario] = None, *, fmu_dir: Path | str = "fmus",
                    progress: Optional[Callable[[int, int], None]] = None, build_missing: bool = True,
                    record=None, pool=None, fmi: int = 2) -> np.ndarray:
    """Run the paper's scenario through the two FMUs (built into fmu_dir when missing or stale);
    pool: an orchestration.fmi.master.InstancePool to reuse the instances from; fmi: 2 for the
    FMI 2.0 pair (NAME.fmu), 3 for the FMI 3.0 co-simulation pair (NAME_fmi3.fmu, docs/FMI3.md)."""
    sc = scenario or Scenario()
    from ..fmi.build3 import pair_paths

    paths = pair_paths(fmu_dir, fmi, build_missing=build_missing)
    if record is not None and sc.noisy:  # the true errors need the measured eta (results.tracking_error)
        record = list(record) + [f"plant.{c}_m" for c in CHANNELS if f"plant.{c}_m" not in record]
    components = [
        Component("controller", str(paths["controller"]), sc.controller),
        Component("plant", str(paths["plant"]), sc.plant_parameters()),
    ]
    return run(components, CONNECTIONS, t_stop=sc.t_stop, h=sc.h, record=record, external=reference_inputs,
               limits=LIMITS, coupling=sc.coupling, progress=progress, pool=pool)


def expand_channels(name: str) -> list[str]:
    """A parameter name, or the six per-channel names NAME_1..NAME_6 of NAME_* (as a campaign's
    targets and --set write them)."""
    return [f"{name[:-2]}_{i}" for i in range(1, 7)] if name.endswith("_*") else [name]


def parse_overrides(items) -> tuple[dict, dict]:
    """'controller.mu_1=0.3' / 'plant.rho_4=0.5' / 'controller.mu_*=0.2' (all six channels)
    strings to (plant, controller) dicts."""
    plant, controller = {}, {}
    for item in items or ():
        key, eq, value = item.partition("=")
        comp, dot, name = key.strip().partition(".")
        if not eq or not dot or comp not in ("plant", "controller") or not name:
            raise ValueError(f"override {item!r} must look like plant.NAME=VALUE or controller.NAME=VALUE")
        target = plant if comp == "plant" else controller
        for flat in expand_channels(name):
            target[flat] = _parse_value(value.strip())
    return plant, controller


def _parse_value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text
