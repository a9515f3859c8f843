"""Campaign specification (TOML): which FMU parameters vary, how, and what each case keeps.

    [campaign]
    name = "rho_severity"
    t_stop = 20.0          # s
    h = 0.001              # s
    mode = "grid"          # or "random"
    samples = 20           # random mode: number of cases
    seed = 1               # random mode
    t_settle = 12.0        # s, start of the "after convergence" window
    metrics = ["max_abs_after", "iae", "transmissions"]   # per-channel keys of results.channel_metrics

    [base]                 # fixed overrides for every case, FMU parameter names
    plant = { d_scale = 1.0 }
    controller = { }

    [[vary]]
    name = "rho"                                  # axis label (a column of the results)
    targets = ["plant.rho_1", "plant.rho_2"]      # every target gets the axis value
    values = [1.0, 0.8, 0.6]                      # grid (or random: a choice among them)
    # random mode instead: low = 0.2, high = 1.0  (uniform)
    # scale = true: the value multiplies each target's default instead of replacing it

Targets name FMU parameters as `plant.NAME` or `controller.NAME`; `plant.b_amp_*` expands to
every channel. Each case gets a stable id from its parameter values, so an interrupted campaign
resumes by skipping the ids it already has.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

MODES = ("grid", "random")
COMPONENTS = ("plant", "controller")


@dataclass(frozen=True)
class Axis:
    name: str
    targets: tuple[str, ...]
    values: tuple | None = None
    low: float | None = None
    high: float | None = None
    scale: bool = False


@dataclass(frozen=True)
class Case:
    """One run: the axis values and the FMU parameter overrides they imply."""

    id: str
    axes: dict[str, Any]
    plant: dict[str, Any]
    controller: dict[str, Any]


@dataclass(frozen=True)
class CampaignSpec:
    name: str
    t_stop: float
    h: float
    axes: tuple[Axis, ...]
    mode: str = "grid"
    samples: int = 0
    seed: int = 0
    t_settle: float = 12.0
    metrics: tuple[str, ...] = ("max_abs_after", "iae", "transmissions")
    base_plant: dict = field(default_factory=dict)
    base_controller: dict = field(default_factory=dict)
    source: str = ""

    def cases(self) -> list[Case]:
        """Every case of the campaign, in a deterministic order."""
        if self.mode == "grid":
            combos = itertools.product(*(ax.values for ax in self.axes))
        else:
            rng = np.random.default_rng(self.seed)
            combos = []
            for _ in range(self.samples):
                combos.append(tuple(
                    ax.values[int(rng.integers(len(ax.values)))] if ax.values is not None
                    else float(rng.uniform(ax.low, ax.high)) for ax in self.axes))
        return [self._case(dict(zip((ax.name for ax in self.axes), combo))) for combo in combos]

    def _case(self, axes: dict[str, Any]) -> Case:
        plant, controller = dict(self.base_plant), dict(self.base_controller)
        for ax in self.axes:
            for target in ax.targets:
                for comp, name in _expand(target):
                    value = axes[ax.name]
                    if ax.scale:
                        value = value * _default(comp, name)
                    (plant if comp == "plant" else controller)[name] = value
        key = json.dumps({"axes": axes, "t_stop": self.t_stop, "h": self.h,
                          "plant": plant, "controller": controller}, sort_keys=True, default=str)
        return Case(hashlib.sha1(key.encode()).hexdigest()[:12], axes, plant, controller)


def _expand(target: str) -> list[tuple[str, str]]:
    comp, dot, name = target.partition(".")
    if comp not in COMPONENTS or not dot or not name:
        raise ValueError(f"vary target {target!r} must look like plant.NAME or controller.NAME")
    if name.endswith("_*"):
        return [(comp, f"{name[:-2]}_{i}") for i in range(1, 7)]
    return [(comp, name)]


def _default(comp: str, name: str) -> float:
    """Default value of an FMU parameter (flat name) from the core's parameter dataclass."""
    from controller_fmu.parameters import ControllerParameters
    from plant_fmu.parameters import PlantParameters

    params = PlantParameters() if comp == "plant" else ControllerParameters()
    if hasattr(params, name):
        return getattr(params, name)
    base, _, idx = name.rpartition("_")
    if hasattr(params, base) and idx.isdigit():
        return getattr(params, base)[int(idx) - 1]
    raise KeyError(f"{comp} has no parameter {name!r}")


def _need(table: dict, key: str, kind, where: str):
    if key not in table:
        raise ValueError(f"campaign spec: {where} needs '{key}'")
    value = table[key]
    if not isinstance(value, kind):
        raise ValueError(f"campaign spec: {where}.{key} = {value!r} must be {getattr(kind, '__name__', kind)}")
    return value


def parse_spec(text: str, *, source: str = "") -> CampaignSpec:
    """Parse and check a campaign spec; ValueError names the field, its value and what is valid."""
    data = tomllib.loads(text)
    camp = data.get("campaign", {})
    name = _need(camp, "name", str, "[campaign]")
    t_stop = float(_need(camp, "t_stop", (int, float), "[campaign]"))
    h = float(_need(camp, "h", (int, float), "[campaign]"))
    if not (math.isfinite(t_stop) and t_stop > 0):
        raise ValueError(f"campaign spec: t_stop = {t_stop!r} s is outside (0, inf)")
    if not (math.isfinite(h) and 0 < h <= t_stop):
        raise ValueError(f"campaign spec: h = {h!r} s is outside (0, t_stop]")
    mode = camp.get("mode", "grid")
    if mode not in MODES:
        raise ValueError(f"campaign spec: mode = {mode!r} is not one of {MODES}")
    samples = int(camp.get("samples", 0))
    if mode == "random" and samples < 1:
        raise ValueError(f"campaign spec: samples = {samples!r} must be >= 1 in random mode")
    axes = []
    for k, raw in enumerate(data.get("vary", []), start=1):
        where = f"[[vary]] #{k}"
        ax_name = _need(raw, "name", str, where)
        targets = tuple(_need(raw, "targets", list, where))
        for t in targets:
            _expand(t)
        values = tuple(raw["values"]) if "values" in raw else None
        low, high = raw.get("low"), raw.get("high")
        if values is None and (mode == "grid" or low is None or high is None):
            raise ValueError(f"campaign spec: {where} ({ax_name}) needs 'values'"
                             + ("" if mode == "grid" else " or 'low' and 'high'"))
        if values is not None and not values:
            raise ValueError(f"campaign spec: {where} ({ax_name}) has an empty 'values' list")
        if values is None and not float(low) < float(high):
            raise ValueError(f"campaign spec: {where} ({ax_name}) low = {low!r} must be < high = {high!r}")
        axes.append(Axis(ax_name, targets, values, None if low is None else float(low),
                         None if high is None else float(high), bool(raw.get("scale", False))))
    if not axes:
        raise ValueError("campaign spec: at least one [[vary]] axis is needed")
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise ValueError(f"campaign spec: axis names {names} must be unique")
    base = data.get("base", {})
    return CampaignSpec(name=name, t_stop=t_stop, h=h, axes=tuple(axes), mode=mode, samples=samples,
                        seed=int(camp.get("seed", 0)), t_settle=float(camp.get("t_settle", 12.0)),
                        metrics=tuple(camp.get("metrics", CampaignSpec.metrics)),
                        base_plant=dict(base.get("plant", {})), base_controller=dict(base.get("controller", {})),
                        source=source)


def load_spec(path: str | Path) -> CampaignSpec:
    path = Path(path)
    return parse_spec(path.read_text(), source=str(path))
