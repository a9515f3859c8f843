"""A fixed-step co-simulation master over fmpy, generic in its components and connections.

Per communication step k (t_k = t0 + k*h, from the integer k, never accumulated):
- "gauss-seidel" (default): components in the given order get their inputs from the outputs
  available now, so with a controller (direct feedthrough) ordered before the plant the loop
  is: plant state x(t_k) -> controller -> u(t_k) -> plant over [t_k, t_k + h]. No hidden delay.
- "jacobi": every input is taken from the outputs read before any input of step k is set (the
  scheme of fmpy's SSP master and libcosim); a direct-feedthrough path gets one step of delay.
Then one row is recorded at t_k and every component steps from t_k to t_k + h.

One result format: a NumPy structured array, `time` first, then `component.variable` fields.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Optional, Sequence

import numpy as np

from .fmuinstance import FmuError, FmuInstance

COUPLINGS = ("gauss-seidel", "jacobi")


@dataclass(frozen=True)
class Connection:
    """src 'component.variable' (an output) feeds dst 'component.variable' (an input)."""

    src: str
    dst: str


@dataclass(frozen=True)
class Limit:
    """A bound the run must respect: |component.variable| <= bound."""

    name: str
    bound: float
    why: str = "out of bounds"


class SimulationError(RuntimeError):
    """The run stopped early. `result` holds every row recorded up to the failure."""

    def __init__(self, message: str, *, time: float, result: np.ndarray, channel: Optional[str] = None):
        super().__init__(message)
        self.time = time
        self.result = result
        self.channel = channel


@dataclass
class Component:
    name: str
    path: str
    parameters: Mapping[str, object] = field(default_factory=dict)


def _split(name: str) -> tuple[str, str]:
    comp, _, var = name.partition(".")
    if not var:
        raise ValueError(f"{name!r} must be 'component.variable'")
    return comp, var


class _Typed:
    """The variables of one instance grouped by FMI type for one get call per type."""

    def __init__(self, inst: FmuInstance, names: Sequence[str]):
        self.inst = inst
        self.names = list(names)
        fmu = inst._fmu
        self.groups = []  # (type, vrs, positions)
        for typ in ("Real", "Integer", "Boolean"):
            pos = [i for i, n in enumerate(self.names) if _type_of(inst, n) == typ]
            if pos:
                if typ == "Real":
                    vrs = inst.vr_array([self.names[i] for i in pos])
                else:
                    vrs = [inst.vr(self.names[i]) for i in pos]
                self.groups.append((typ, vrs, pos))
        self._get = {"Integer": fmu.getInteger, "Boolean": fmu.getBoolean}

    def read(self, out: np.ndarray, offset: int) -> None:
        for typ, vrs, pos in self.groups:
            if typ == "Real":
                vals = self.inst.get_vrs(vrs)
            else:
                vals = self.inst._call(f"fmi2Get{typ}", self._get[typ], vrs)
            for p, v in zip(pos, vals):
                out[offset + p] = v


def _type_of(inst: FmuInstance, name: str) -> str:
    inst.vr(name)  # KeyError with close matches
    return inst.variables[name].type


def run(components: Sequence[Component], connections: Sequence[Connection], *, t_stop: float, h: float,
        t0: float = 0.0, record: Optional[Sequence[str]] = None,
        external: Optional[Callable[[float], Mapping[str, float]]] = None,
        limits: Sequence[Limit] = (), coupling: str = "gauss-seidel",
        progress: Optional[Callable[[int, int], None]] = None) -> np.ndarray:
    """Co-simulate `components` (stepped in the given order) and return the structured result.

    external(t) returns values for inputs not driven by a connection (e.g. a reference), by
    'component.variable', with the same keys at every t. record defaults to every output of every component. Raises
    SimulationError (with the partial result) when an FMU fails or a limit is crossed."""
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling = {coupling!r} is not one of {COUPLINGS}")
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"step h = {h!r} s is outside the valid range (0, inf)")
    if not (math.isfinite(t_stop) and t_stop > t0):
        raise ValueError(f"stop time t_stop = {t_stop!r} s must be finite and > t0 = {t0!r} s")
    n_steps = int(round((t_stop - t0) / h))
    if abs(t0 + n_steps * h - t_stop) > 1e-9 * max(1.0, abs(t_stop)):
        raise ValueError(f"stop time {t_stop} s is not a whole number of steps h = {h} s from t0 = {t0} s")

    insts: dict[str, FmuInstance] = {}
    try:
        for c in components:
            inst = FmuInstance(c.path, instance_name=c.name)
            insts[c.name] = inst
            inst.instantiate()
            inst.setup(start_time=t0, stop_time=t_stop)
            inst.enter_init()
            if c.parameters:
                inst.set_parameters(c.parameters)
            if coupling != "jacobi":
                inst.exit_init()
        if coupling == "jacobi":
            # Jacobi takes every input from outputs read before any input is set, and at t0
            # there is no earlier step: without this, the first outputs of a direct-feedthrough
            # component are computed from its inputs' start values (the controller then
            # starts its filters from a vehicle at the origin). So, as libcosim does, propagate
            # the initial values in initialization mode (one Jacobi sweep per component).
            _propagate_initial_values(insts, connections, external, t0, sweeps=len(components))
            for c in components:
                insts[c.name].exit_init()
        return _loop(components, insts, connections, t0, h, n_steps, record, external, limits, coupling, progress)
    finally:
        for inst in insts.values():
            inst.close()


def _loop(components, insts, connections, t0, h, n_steps, record, external, limits, coupling, progress):
    order = [c.name for c in components]
    for conn in connections:
        for end in (conn.src, conn.dst):
            comp, var = _split(end)
            if comp not in insts:
                raise KeyError(f"connection {conn.src} -> {conn.dst}: no component {comp!r}")
            insts[comp].vr(var)
    # inputs of each component, grouped: [(dst_comp, dst_vrs, [(src_comp, src_vrs)])]
    wiring = {name: ([], []) for name in order}  # name -> (dst names, src names)
    for conn in connections:
        dc, dv = _split(conn.dst)
        wiring[dc][0].append(dv)
        wiring[dc][1].append(conn.src)
    # external inputs (same keys at every t) go into the same fmi2SetReal call as the connections
    ext_keys = {name: [] for name in order}
    for key in (external(t0) if external is not None else ()):
        comp, var = _split(key)
        if comp not in insts:
            raise KeyError(f"external input {key!r}: no component {comp!r}")
        ext_keys[comp].append(key)
    plans = []  # (component, vrs of connection dsts then external dsts, n connections, reads, ext keys)
    for name in order:
        dst, src = wiring[name]
        keys = ext_keys[name]
        if not dst and not keys:
            continue
        by_src: dict[str, list[int]] = {}
        for i, s in enumerate(src):
            by_src.setdefault(_split(s)[0], []).append(i)
        reads = [(sc, insts[sc].vr_array([_split(src[i])[1] for i in idx]), idx) for sc, idx in by_src.items()]
        vrs = insts[name].vr_array(dst + [_split(k)[1] for k in keys])
        plans.append((name, vrs, len(dst), reads, keys))

    if record is None:
        record = [f"{c}.{v.name}" for c in order for v in insts[c].model_description.modelVariables
                  if v.causality == "output"]
    record = list(record)
    rec_by_comp: dict[str, list[str]] = {}
    for r in record:
        comp, var = _split(r)
        if comp not in insts:
            raise KeyError(f"record {r!r}: no component {comp!r}")
        rec_by_comp.setdefault(comp, []).append(var)
    readers = []
    offset = 0
    for comp, names in rec_by_comp.items():
        readers.append((_Typed(insts[comp], names), offset))
        offset += len(names)
    columns = [f"{c}.{n}" for c, names in rec_by_comp.items() for n in names]
    data = np.full((n_steps + 1, len(columns)), np.nan)
    times = t0 + h * np.arange(n_steps + 1)

    lim_idx = [(columns.index(l.name), l) for l in limits if l.name in columns]

    def result(rows: int) -> np.ndarray:
        dtype = [("time", "f8")] + [(c, "f8") for c in columns]
        out = np.empty(rows, dtype=dtype)
        out["time"] = times[:rows]
        for j, c in enumerate(columns):
            out[c] = data[:rows, j]
        return out

    def fail(msg: str, t: float, rows: int, channel=None):
        return SimulationError(msg, time=t, result=result(rows), channel=channel)

    k = 0
    rows = 0
    try:
        for k in range(n_steps + 1):
            t = t0 + k * h
            ext = external(t) if external is not None else {}
            if coupling == "jacobi":
                staged = [(name, vrs, _gather(insts, reads, n) + [ext[key] for key in keys])
                          for name, vrs, n, reads, keys in plans]
                for name, vrs, vals in staged:
                    insts[name].set_vrs(vrs, vals)
            else:
                for name, vrs, n, reads, keys in plans:
                    insts[name].set_vrs(vrs, _gather(insts, reads, n) + [ext[key] for key in keys])
            row = data[k]
            for reader, off in readers:
                reader.read(row, off)
            rows = k + 1
            for j, lim in lim_idx:
                v = row[j]
                if not (abs(v) <= lim.bound):
                    raise fail(f"{lim.name} = {v:.6g} at t = {t:.6g} s: {lim.why} (|{lim.name}| <= {lim.bound:g})",
                               t, rows, channel=lim.name)
            if k == n_steps:
                break
            for name in order:
                insts[name].do_step(t, h)
            if progress is not None:
                progress(k + 1, n_steps)
    except FmuError as e:
        raise fail(f"{e}", t0 + k * h, rows) from None
    return result(n_steps + 1)


def _propagate_initial_values(insts, connections, external, t0, sweeps):
    """Jacobi sweeps of the connections (and external(t0)) in initialization mode."""
    by_dst: dict[str, tuple[list[str], list[tuple[str, str]]]] = {}
    for conn in connections:
        dc, dv = _split(conn.dst)
        by_dst.setdefault(dc, ([], []))[0].append(dv)
        by_dst[dc][1].append(_split(conn.src))
    ext = dict(external(t0)) if external is not None else {}
    for _ in range(sweeps):
        staged = []
        for dc, (dvs, srcs) in by_dst.items():
            vals = [insts[sc].get([sv])[0] for sc, sv in srcs]
            staged.append((dc, dvs, vals))
        for dc, dvs, vals in staged:
            insts[dc].set(dvs, vals)
        for key, value in ext.items():
            comp, var = _split(key)
            insts[comp].set([var], [value])


def _gather(insts, reads, n):
    vals = [0.0] * n
    for sc, vrs, idx in reads:
        got = insts[sc].get_vrs(vrs)
        for i, v in zip(idx, got):
            vals[i] = v
    return vals
