"""Campaign specification (TOML): which FMU parameters vary, how, and what each case keeps.

    [campaign]
    name = "rho_severity"
    t_stop = 20.0          # s
    h = 0.001              # s
    mode = "grid"          # or "random"
    samples = 20           # random mode: number of cases
    seed = 1               # random mode
    t_settle = 12.0        # s, start of the "after convergence" window, in [0, t_stop) (default: min(12, t_stop/2))
    profile = "paper"      # or "flight": the start values of orchestration/study/profiles.py under [base]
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

`parse_spec` checks the spec on its own (fields, types, ranges of the campaign settings);
`check_against_fmus` checks it against the built FMUs before any case runs: every target and
[base] entry must be a parameter of the FMU's modelDescription, every value must have that
parameter's FMI type, and every case must pass the core's own parameter validation
(PlantParameters / ControllerParameters, the same checks the FMUs run at initialization).
"""
from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..study.scenario import expand_channels
from ..study.start_values import check_core_values, core_parameters_class

MODES = ("grid", "random")
COMPONENTS = ("plant", "controller")
# the per-channel keys of orchestration.study.results.channel_metrics (tests/test_campaign.py
# checks that the two agree)
METRICS = ("max_abs_after", "rms_after", "iae", "ise", "transmissions", "min_inter_event",
           "mean_inter_event", "n_tx_final")
MAX_SAMPLES = 100_000  # random mode: cases drawn up front (a million 20 s cases would run for weeks)
_CAMPAIGN_KEYS = {"name", "t_stop", "h", "mode", "samples", "seed", "t_settle", "metrics", "profile"}
_AXIS_KEYS = {"name", "targets", "values", "low", "high", "scale"}
_NO_LIMIT = 1e300  # the modelDescription's stand-in for an infinite limit (fmu_common.tables)


class SpecError(ValueError):
    """A campaign spec that cannot run; the message names the file, the field, the value and
    what is valid."""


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
    profile: str = "paper"

    def __post_init__(self):
        if not 0 <= self.t_settle < self.t_stop:
            raise SpecError(f"campaign {self.name}: t_settle = {self.t_settle!r} s is outside the valid range "
                            f"[0, t_stop) = [0, {self.t_stop:g})")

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
                    if ax.scale:  # a factor of the profile's value, else of the core's default
                        base = self.base_plant if comp == "plant" else self.base_controller
                        value = value * (base[name] if name in base else _default(comp, name))
                    (plant if comp == "plant" else controller)[name] = value
        key = json.dumps({"axes": axes, "t_stop": self.t_stop, "h": self.h,
                          "plant": plant, "controller": controller}, sort_keys=True, default=str)
        return Case(hashlib.sha1(key.encode()).hexdigest()[:12], axes, plant, controller)

    def settings(self) -> dict[str, Any]:
        """The campaign settings, besides a case's parameters, that change its result row."""
        return {"t_stop": self.t_stop, "h": self.h, "t_settle": self.t_settle, "metrics": list(self.metrics),
                "profile": self.profile}


def _expand(target: str) -> list[tuple[str, str]]:
    comp, dot, name = target.partition(".")
    if comp not in COMPONENTS or not dot or not name:
        raise ValueError(f"vary target {target!r} must look like plant.NAME or controller.NAME")
    return [(comp, flat) for flat in expand_channels(name)]


def _default(comp: str, name: str) -> float:
    """Default value of an FMU parameter (flat name) from the core's parameter dataclass."""
    params = core_parameters_class(comp)()
    if hasattr(params, name):
        return getattr(params, name)
    base, _, idx = name.rpartition("_")
    if hasattr(params, base) and idx.isdigit() and int(idx) >= 1:
        return getattr(params, base)[int(idx) - 1]
    raise KeyError(f"{comp} has no parameter {name!r}")


class _Checker:
    """Builds SpecErrors that start with the spec file."""

    def __init__(self, source: str):
        self.where = f"campaign spec {source}" if source else "campaign spec"

    def error(self, text: str) -> SpecError:
        return SpecError(f"{self.where}: {text}")

    def need(self, table: dict, key: str, kinds: tuple, what: str, where: str):
        if key not in table:
            raise self.error(f"{where} needs '{key}' ({what})")
        value = table[key]
        if not isinstance(value, kinds) or isinstance(value, bool) and bool not in kinds:
            raise self.error(f"{where} {key} = {value!r} must be {what}")
        return value

    def unknown(self, table: dict, known: set, where: str) -> None:
        extra = sorted(set(table) - known)
        if extra:
            hints = [f"{k!r} (did you mean {m[0]!r}?)" if (m := difflib.get_close_matches(k, known, 1)) else repr(k)
                     for k in extra]
            raise self.error(f"{where} has unknown key(s) {', '.join(hints)}; valid keys: {sorted(known)}")


def parse_spec(text: str, *, source: str = "", profile: str | None = None, vehicle: str | None = None,
               controller_profile: str | None = None) -> CampaignSpec:
    """Parse and check a campaign spec; SpecError (a ValueError) names the file, the field, its
    value and what is valid. `profile` (the CLI's --profile) runs the same cases from another
    profile's start values: it replaces [campaign] profile, and the name's leading
    "<spec profile>_" becomes "<profile>_" (else "<profile>_" is prepended), so
    flight_rotor_loss.toml with profile x500 is the campaign x500_rotor_loss. `vehicle` and
    `controller_profile` (files or shipped names) replace those parts of that profile
    (profiles.with_files), and the campaign is named after the result (px4_sih_quadx_trigger)."""
    ck = _Checker(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ck.error(f"not valid TOML: {e}") from None
    ck.unknown(data, {"campaign", "base", "vary"}, "the file")
    camp = data.get("campaign")
    if not isinstance(camp, dict):
        raise ck.error("needs a [campaign] table with name, t_stop and h")
    ck.unknown(camp, _CAMPAIGN_KEYS, "[campaign]")
    number = (int, float)
    name = ck.need(camp, "name", (str,), "a string", "[campaign]")
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise ck.error(f"[campaign] name = {name!r} must use only letters, digits, '_', '.' and '-'")
    t_stop = float(ck.need(camp, "t_stop", number, "a number of seconds", "[campaign]"))
    h = float(ck.need(camp, "h", number, "a number of seconds", "[campaign]"))
    if not (math.isfinite(t_stop) and t_stop > 0):
        raise ck.error(f"[campaign] t_stop = {t_stop!r} s is outside the valid range (0, inf)")
    if not (math.isfinite(h) and 0 < h <= t_stop):
        raise ck.error(f"[campaign] h = {h!r} s is outside the valid range (0, t_stop] = (0, {t_stop:g}]")
    t_settle = float(ck.need(camp, "t_settle", number, "a number of seconds", "[campaign]")
                     if "t_settle" in camp else min(12.0, 0.5 * t_stop))
    if not (math.isfinite(t_settle) and 0 <= t_settle < t_stop):
        raise ck.error(f"[campaign] t_settle = {t_settle!r} s is outside the valid range [0, t_stop) = [0, {t_stop:g})")
    mode = camp.get("mode", "grid")
    if mode not in MODES:
        raise ck.error(f"[campaign] mode = {mode!r} is not one of {MODES}")
    samples = ck.need(camp, "samples", (int,), "an integer", "[campaign]") if "samples" in camp else 0
    if mode == "random" and not 1 <= samples <= MAX_SAMPLES:
        raise ck.error(f"[campaign] samples = {samples!r} is outside the valid range (integers 1 .. {MAX_SAMPLES}) "
                       f"in random mode")
    seed = ck.need(camp, "seed", (int,), "an integer", "[campaign]") if "seed" in camp else 0
    if not 0 <= seed < 2 ** 63:  # numpy's generators take non-negative seeds
        raise ck.error(f"[campaign] seed = {seed!r} is outside the valid range (integers 0 .. 2**63 - 1)")
    from ..study.profiles import PROFILES, scenario

    prof = camp.get("profile", "paper")
    if prof not in PROFILES:
        raise ck.error(f"[campaign] profile = {prof!r} is not one of {PROFILES}")
    if profile is not None and profile not in PROFILES:
        raise SpecError(f"--profile {profile!r} is not one of {PROFILES}")
    target = profile or prof
    if vehicle is not None or controller_profile is not None:
        from ..study.profiles import with_files
        target = with_files(target, vehicle=vehicle, controller_profile=controller_profile)
    label = getattr(target, "name", target)
    if label != prof:
        name = f"{label}_{name[len(prof) + 1:] if name.startswith(prof + '_') else name}"
    prof = target
    metrics = camp.get("metrics", list(CampaignSpec.metrics))
    if not isinstance(metrics, list) or not metrics or any(m not in METRICS for m in metrics):
        raise ck.error(f"[campaign] metrics = {metrics!r}: each must be one of {METRICS}")

    raw_axes = data.get("vary", [])
    if not isinstance(raw_axes, list) or not raw_axes:
        raise ck.error("at least one [[vary]] axis is needed")
    axes = []
    for k, raw in enumerate(raw_axes, start=1):
        where = f"[[vary]] #{k}"
        ax_name = ck.need(raw, "name", (str,), "a string", where)
        where = f"[[vary]] #{k} ({ax_name!r})"
        ck.unknown(raw, _AXIS_KEYS, where)
        targets = ck.need(raw, "targets", (list,), "a list of 'plant.NAME' / 'controller.NAME' strings", where)
        if not targets:
            raise ck.error(f"{where} has an empty 'targets' list")
        for t in targets:
            if not isinstance(t, str):
                raise ck.error(f"{where} target {t!r} must be a string like plant.NAME or controller.NAME")
            try:
                _expand(t)
            except ValueError as e:
                raise ck.error(f"{where}: {e}") from None
        values = ck.need(raw, "values", (list,), "a list", where) if "values" in raw else None
        low, high = raw.get("low"), raw.get("high")
        scale = raw.get("scale", False)
        if not isinstance(scale, bool):
            raise ck.error(f"{where} scale = {scale!r} must be true or false")
        if values is None and (mode == "grid" or low is None or high is None):
            raise ck.error(f"{where} needs 'values'" + ("" if mode == "grid" else " or 'low' and 'high'"))
        if values is not None and not values:
            raise ck.error(f"{where} has an empty 'values' list")
        if values is None:
            for key, v in (("low", low), ("high", high)):
                if not isinstance(v, number) or isinstance(v, bool) or not math.isfinite(v):
                    raise ck.error(f"{where} {key} = {v!r} must be a finite number")
            if not low < high:
                raise ck.error(f"{where} low = {low!r} must be < high = {high!r}")
        if scale and values is not None:
            bad = [v for v in values if not isinstance(v, number) or isinstance(v, bool)]
            if bad:
                raise ck.error(f"{where} value {bad[0]!r}: scale = true needs numbers (factors of the defaults)")
        if values is not None and len({json.dumps(v, sort_keys=True) for v in values}) != len(values):
            raise ck.error(f"{where} values {values!r} repeat a value")
        axes.append(Axis(ax_name, tuple(targets), None if values is None else tuple(values),
                         None if low is None else float(low), None if high is None else float(high), scale))
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise ck.error(f"axis names {names} must be unique")
    base = data.get("base", {})
    if not isinstance(base, dict):
        raise ck.error("[base] must be a table with plant = {...} and controller = {...}")
    ck.unknown(base, set(COMPONENTS), "[base]")
    for comp in COMPONENTS:
        if not isinstance(base.get(comp, {}), dict):
            raise ck.error(f"[base] {comp} = {base[comp]!r} must be a table of NAME = value")
    # what each case's run would refuse in its worker: checked here, before any case starts
    from ..fmi.master import check_grid, check_result_size
    from ..study.scenario import LIMITS
    from .case import recorded
    try:
        check_result_size(check_grid(0.0, t_stop, h), h, len(recorded(tuple(metrics))) + len(LIMITS))
    except ValueError as e:
        raise ck.error(f"[campaign] t_stop = {t_stop:g} s, h = {h:g} s: {e}") from None
    sc = scenario(prof, t_stop=t_stop, h=h, plant=base.get("plant", {}), controller=base.get("controller", {}))
    return CampaignSpec(name=name, t_stop=t_stop, h=h, axes=tuple(axes), mode=mode, samples=samples,
                        seed=seed, t_settle=t_settle, metrics=tuple(metrics),
                        base_plant=sc.plant, base_controller=sc.controller, source=source, profile=sc.profile)


def load_spec(path: str | Path, profile: str | None = None, vehicle: str | None = None,
              controller_profile: str | None = None) -> CampaignSpec:
    path = Path(path)
    try:
        text = path.read_text()
    except (FileNotFoundError, IsADirectoryError, PermissionError, UnicodeDecodeError) as e:
        raise SpecError(f"campaign spec {path}: cannot be read ({type(e).__name__}: "
                        f"{getattr(e, 'strerror', None) or e})") from None
    return parse_spec(text, source=str(path), profile=profile, vehicle=vehicle, controller_profile=controller_profile)


# ----------------------------------------------------------------------------- against the FMUs
_PY_TYPES = {"Real": (int, float), "Integer": (int,), "Boolean": (bool,), "String": (str,)}
_TYPE_WORDS = {"Real": "a number", "Integer": "an integer", "Boolean": "true or false", "String": "a string"}


def fmu_parameters(fmu_paths: Mapping[str, Path | str]) -> dict[str, dict[str, Any]]:
    """{component: {parameter name: fmpy ScalarVariable}} read from each FMU's modelDescription
    (a truncated or corrupt file is named)."""
    from ..interop.bindings import read_variables

    return {comp: {n: v for n, v in read_variables(comp, Path(path)).items() if v.causality == "parameter"}
            for comp, path in fmu_paths.items()}


def check_against_fmus(spec: CampaignSpec, fmu_paths: Mapping[str, Path | str]) -> list[Case]:
    """Check every target, [base] entry and case of spec against the FMUs (fmu_paths maps
    'plant' and 'controller' to the .fmu files) before anything runs; returns the cases.

    Raises SpecError naming the spec file, the axis, the value and what is valid."""
    ck = _Checker(spec.source)
    params = fmu_parameters(fmu_paths)

    def known(comp: str, name: str, where: str):
        var = params[comp].get(name)
        if var is None:
            close = difflib.get_close_matches(name, params[comp], 3)
            hint = f"close names: {', '.join(close)}" if close else "see `fmpy info` of the FMU for its parameters"
            raise ck.error(f"{where}: {comp}.{name} is not a parameter of the {comp} FMU "
                           f"({Path(fmu_paths[comp]).name}); {hint}")
        return var

    def typed(var, comp: str, value, where: str):
        kinds = _PY_TYPES[var.type]
        if not isinstance(value, kinds) or (isinstance(value, bool) and var.type != "Boolean"):
            raise ck.error(f"{where}: value {value!r} for {comp}.{var.name} has type {type(value).__name__}; "
                           f"the FMU parameter is {var.type}, so it must be {_TYPE_WORDS[var.type]}")
        if var.type == "Real" and not math.isfinite(value) and abs(value) != math.inf:
            raise ck.error(f"{where}: value {value!r} for {comp}.{var.name} must be a finite number")

    # names first: a target the FMU does not have is refused whatever its values
    for comp in COMPONENTS:
        for name, value in getattr(spec, f"base_{comp}").items():
            typed(known(comp, name, "[base]"), comp, value, "[base]")
    for k, ax in enumerate(spec.axes, start=1):
        where = f"[[vary]] #{k} ({ax.name!r})"
        for target in ax.targets:
            for comp, name in _expand(target):
                var = known(comp, name, f"{where} target {target!r}")
                if ax.scale and var.type != "Real":
                    raise ck.error(f"{where}: scale = true needs Real targets; {comp}.{name} is {var.type}")
                if ax.values is not None and not ax.scale:
                    for v in ax.values:
                        typed(var, comp, v, where)
                elif ax.values is None and var.type != "Real":
                    raise ck.error(f"{where}: low/high draw real numbers; {comp}.{name} is {var.type}, "
                                   f"so it needs 'values'")

    cases = spec.cases()
    owner = {(comp, name): ax.name for ax in spec.axes for t in ax.targets for comp, name in _expand(t)}
    for case in cases:
        for comp in COMPONENTS:
            overrides = getattr(case, comp)
            fields = {}
            for name, value in overrides.items():
                var = params[comp][name]
                if var.type == "Real":
                    value = float(value)
                    if abs(value) >= _NO_LIMIT:  # as the FMU reads it (fmu_common.tables.collect)
                        value = math.copysign(math.inf, value)
                fields[name] = value
            try:
                check_core_values(comp, fields)
            except (ValueError, TypeError) as e:
                m = re.search(r"parameter (\w+)", str(e))
                culprit = owner.get((comp, m.group(1))) if m else None
                if culprit is None and m and m.group(1) in overrides and m.group(1) in getattr(spec, f"base_{comp}"):
                    culprit = "[base]"
                # the axis (or [base]) that set the refused parameter; none when the refusal is
                # of a combination with a parameter nobody set (e.g. s1 > s2/(1 - mu))
                axis = "" if culprit is None else "[base], " if culprit == "[base]" else f"axis {culprit!r}, "
                values = ", ".join(f"{a}={v!r}" for a, v in case.axes.items())
                raise ck.error(f"{axis}case {values}: {e}") from None
    return cases
