"""Co-simulation results: CSV storage, per-channel metrics, JSON summary, terminal tables.

A result is the master's NumPy structured array: field ``time`` [s] first, then fields named
``component.variable`` (e.g. ``controller.v1_3``); rows are the communication points.
numpy only, so the CLI and the tests can use it without matplotlib.
"""
from __future__ import annotations

import csv
import math
import os
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence, Union

import numpy as np

PathLike = Union[str, Path]

# Channel order i = 1..6 of the paper (eq. 3): attitude first, then position.
CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
# Paper's Table 2: transmissions per channel of the event-triggered controller.
PAPER_TABLE2 = (712, 1636, 367, 271, 246, 260)

# The rotor plant's 0/1 output: the mixer cut the command or a rotor is at 0 or f_max (plant_fmu).
SATURATION = "plant.mixer_saturated"
SATURATION_FROM = 2.0  # s, issue 8's target: saturated less than 5 % of the time after 2 s

# 17 significant digits round-trip every float64 exactly (repr-equivalent).
_FLOAT_FMT = "%.17g"


# --------------------------------------------------------------------------- atomic writes

@contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """A temporary path next to `path` (same folder, so same file system, same suffix, so
    savefig infers the format) that becomes `path` with os.replace when the block ends
    normally, and is removed when it raises or is interrupted. A reader, or an interrupted
    run, never sees a half-written file under the final name."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: PathLike, text: str) -> Path:
    """Path.write_text through atomic_path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def savefig_atomic(fig, path: PathLike, **kwargs) -> Path:
    """fig.savefig through atomic_path."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)
    return Path(path)


# --------------------------------------------------------------------------- CSV

def write_csv(result: np.ndarray, path: PathLike) -> Path:
    """Write the result as CSV: one header line of field names, one row per sample.

    No comment marker on the header, so pandas.read_csv reads it as column names and
    numpy.genfromtxt(names=True) also accepts it (genfromtxt strips the dots from the names
    unless given deletechars=set(); read_csv below keeps them exactly)."""
    path = Path(path)
    names = result.dtype.names
    if not names:
        raise ValueError("write_csv needs a structured array (dtype with field names)")
    data = _as_float_matrix(result)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        fh.write(",".join(names) + "\n")
        if data.size:
            np.savetxt(fh, data, fmt=_FLOAT_FMT, delimiter=",")
    return path


def read_csv(path: PathLike) -> np.ndarray:
    """Read a CSV written by write_csv back into a float64 structured array (same names)."""
    path = Path(path)
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
        # loadtxt parses 'nan'/'inf' as written by savetxt; ndmin=2 keeps a 1-row file 2-D.
        rows = [line for line in fh if line.strip()]
    names = [h.strip() for h in header]
    data = (np.loadtxt(rows, delimiter=",", ndmin=2, dtype=np.float64) if rows
            else np.empty((0, len(names))))
    if data.shape[1] != len(names):
        raise ValueError(f"{path}: {data.shape[1]} columns but {len(names)} header names")
    out = np.empty(data.shape[0], dtype=[(n, np.float64) for n in names])
    for j, n in enumerate(names):
        out[n] = data[:, j]
    return out


def _as_float_matrix(result: np.ndarray) -> np.ndarray:
    """(n_samples, n_fields) float64 copy; booleans/ints become floats (what the CSV stores)."""
    names = result.dtype.names
    return np.column_stack([np.asarray(result[n], dtype=np.float64) for n in names]) \
        if len(result) else np.empty((0, len(names)))


# --------------------------------------------------------------------------- metrics

def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.trapezoid(y, t)) if len(t) >= 2 else 0.0  # NumPy >= 2.0 (pyproject: >= 2.1.3)


def _opt(x) -> float | None:
    """Plain float, or None for NaN/inf/missing (JSON has no NaN)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def event_times(result: np.ndarray, channel: int) -> np.ndarray | None:
    """Sample instants at which channel i (1..6) transmitted, or None if not recorded.

    Uses controller.event_i; falls back to increments of the cumulative controller.n_tx_i."""
    names = result.dtype.names
    t = np.asarray(result["time"], dtype=float)
    ev, ntx = f"controller.event_{channel}", f"controller.n_tx_{channel}"
    if ev in names:
        return t[np.asarray(result[ev], dtype=float) > 0.5]
    if ntx in names:
        n = np.asarray(result[ntx], dtype=float)
        # The first row counts if it already holds a transmission (event at t0).
        inc = np.diff(n, prepend=0.0)
        return t[inc > 0.5]
    return None


def tracking_error(result: np.ndarray, i: int) -> np.ndarray:
    """The true tracking error of channel i (1..6): the controller's v1_i, less the measurement
    noise of that channel (plant.<ch>_m - plant.<ch>) when both are recorded (with noise off
    that difference is 0, so this is v1_i). v1_i is what the controller measured."""
    v1 = np.asarray(result[f"controller.v1_{i}"], dtype=float)
    ch = CHANNELS[i - 1]
    names = result.dtype.names
    if f"plant.{ch}_m" in names and f"plant.{ch}" in names:
        return v1 - (np.asarray(result[f"plant.{ch}_m"], dtype=float) - np.asarray(result[f"plant.{ch}"], dtype=float))
    return v1


def channel_metrics(result: np.ndarray, *, t_settle: float = 12.0) -> dict[str, dict[str, Any]]:
    """Per-channel metrics keyed "phi", "theta", "psi", "z", "x", "y".

    max_abs_after / rms_after: over samples with t >= t_settle (None if there are none);
    iae / ise: integral of |v1| and v1^2 over the whole run (trapezoid in time);
    transmissions: number of event samples; min/mean_inter_event: from successive event
    instants [s] (None with fewer than two events); n_tx_final: last cumulative counter."""
    t = np.asarray(result["time"], dtype=float)
    after = t >= t_settle
    names = result.dtype.names
    out: dict[str, dict[str, Any]] = {}
    for i, ch in enumerate(CHANNELS, start=1):
        v1 = tracking_error(result, i)
        va = v1[after]
        m: dict[str, Any] = {
            "max_abs_after": _opt(np.max(np.abs(va))) if va.size else None,
            "rms_after": _opt(np.sqrt(np.mean(va ** 2))) if va.size else None,
            "iae": _opt(_trapezoid(np.abs(v1), t)),
            "ise": _opt(_trapezoid(v1 ** 2, t)),
        }
        te = event_times(result, i)
        gaps = np.diff(te) if te is not None else np.empty(0)
        m["transmissions"] = int(te.size) if te is not None else None
        m["min_inter_event"] = _opt(gaps.min()) if gaps.size else None
        m["mean_inter_event"] = _opt(gaps.mean()) if gaps.size else None
        ntx = f"controller.n_tx_{i}"
        m["n_tx_final"] = int(round(float(result[ntx][-1]))) if ntx in names and len(t) else None
        out[ch] = m
    return out


def saturated_fraction(result: np.ndarray, *, t_from: float = SATURATION_FROM) -> float | None:
    """Fraction of the samples with t >= t_from at which the mixer was saturated (None when the
    result has no SATURATION column)."""
    if SATURATION not in (result.dtype.names or ()):
        return None
    t = np.asarray(result["time"], dtype=float)
    sat = np.asarray(result[SATURATION], dtype=float)[t >= t_from]
    return float(np.mean(sat > 0.5)) if sat.size else None


# --------------------------------------------------------------------------- summary

def _jsonable(x: Any) -> Any:
    """Recursively turn numpy/Path/tuple values into plain JSON types; NaN/inf -> None."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return _opt(x)
    if x is None or isinstance(x, str):
        return x
    if isinstance(x, Path):
        return str(x)
    return str(x)  # last resort so a summary never fails to serialise


def summary(result: np.ndarray, *, t_settle: float = 12.0,
            extra: Mapping[str, Any] | None = None, rotors: bool = False) -> dict[str, Any]:
    """JSON-serialisable run summary: run length, step, per-channel metrics and `extra`."""
    t = np.asarray(result["time"], dtype=float)
    steps = np.diff(t)
    return _jsonable({
        "n_samples": int(t.size),
        "t_start": float(t[0]) if t.size else None,
        "t_end": float(t[-1]) if t.size else None,
        "duration": float(t[-1] - t[0]) if t.size else None,
        # median: robust to one shortened last step when t_end is not a multiple of h
        "step": float(np.median(steps)) if steps.size else None,
        "t_settle": float(t_settle),
        "channels": channel_metrics(result, t_settle=t_settle),
        # only a rotor plant has a mixer (the channel plant's output is 0 throughout)
        "mixer_saturated_after_2s": saturated_fraction(result) if rotors else None,
        "extra": dict(extra) if extra else {},
    })


# --------------------------------------------------------------------------- tables

Column = Union[str, tuple]


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[Column], *,
                 float_format: str = "{:.4g}", missing: str = "-") -> str:
    """Plain-text aligned table: header, dashed rule, one line per row.

    columns: key, or (key, header), or (key, header, format) with a str.format spec for
    that column. Numbers are right-aligned, text left-aligned; None/missing keys show `missing`."""
    specs = []
    for c in columns:
        key, head, fmt = (c, c, None) if isinstance(c, str) else (tuple(c) + (None, None))[:3]
        specs.append((key, str(head), fmt or float_format))

    def cell(v, fmt):
        if v is None:
            return missing, False
        if isinstance(v, (bool, np.bool_)):
            return str(bool(v)), False
        if isinstance(v, (int, np.integer)):
            return str(int(v)), True
        if isinstance(v, (float, np.floating)):
            return (fmt.format(float(v)) if math.isfinite(v) else missing), True
        return str(v), False

    body = [[cell(r.get(k), f) for k, _, f in specs] for r in rows]
    widths = [max([len(h)] + [len(b[j][0]) for b in body]) for j, (_, h, _) in enumerate(specs)]
    numeric = [any(b[j][1] for b in body) for j in range(len(specs))]

    def line(cells):
        return "  ".join(s.rjust(w) if num else s.ljust(w)
                         for s, w, num in zip(cells, widths, numeric)).rstrip()

    out = [line([h for _, h, _ in specs]), line(["-" * w for w in widths])]
    out += [line([s for s, _ in b]) for b in body]
    return "\n".join(out)


def transmission_rows(result: np.ndarray, *, time_triggered_count=None,
                      paper: Sequence[int] | None = PAPER_TABLE2) -> list[dict[str, Any]]:
    """Rows for format_table: channel, event-triggered count, time-triggered count, paper's.

    time_triggered_count: one int for all channels (every sample transmits) or six ints."""
    tt = _per_channel(time_triggered_count)
    pp = _per_channel(paper)
    rows = []
    for i, ch in enumerate(CHANNELS):
        te = event_times(result, i + 1)
        rows.append({"channel": ch, "event": int(te.size) if te is not None else None,
                     "time": tt[i], "paper": pp[i]})
    return rows


def _per_channel(x) -> list:
    if x is None:
        return [None] * 6
    if np.isscalar(x):
        return [int(x)] * 6
    x = list(x)
    if len(x) != 6:
        raise ValueError(f"expected 6 per-channel values, got {len(x)}")
    return [None if v is None else int(v) for v in x]


# --------------------------------------------------------------------------- study metrics

def channel_bands(*, angle_band: float = 0.05, position_band: float = 0.1) -> dict[str, float]:
    """Tolerance band per channel: angle_band [rad] for phi/theta/psi, position_band [m] for z/x/y."""
    return {ch: (angle_band if i < 3 else position_band) for i, ch in enumerate(CHANNELS)}


def settling_time(t: np.ndarray, error: np.ndarray, band: float) -> float | None:
    """First instant after which |error| stays <= band up to the last sample (None: it never does).

    A NaN sample counts as outside the band; an error inside the band from the first sample
    settles at t[0]."""
    t = np.asarray(t, dtype=float)
    out = ~(np.abs(np.asarray(error, dtype=float)) <= band)
    if t.size == 0 or out[-1]:
        return None
    idx = np.flatnonzero(out)
    return float(t[0] if idx.size == 0 else t[idx[-1] + 1])


def control_effort(t: np.ndarray, u: np.ndarray, *, h: float | None = None) -> tuple[float, float]:
    """(integral of u^2 dt, integral of |u| dt) of a held (zero-order-hold) control signal.

    Sample k holds u_k over [t_k, t_k+1); the last sample is held for h (default: the median
    step), which makes the integrals exact over [t_0, t_end + h) for a held signal."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if t.size == 0:
        return 0.0, 0.0
    steps = np.diff(t)
    last = h if h is not None else (float(np.median(steps)) if steps.size else 0.0)
    dt = np.append(steps, last)
    return float(np.sum(u ** 2 * dt)), float(np.sum(np.abs(u) * dt))


def study_metrics(result: np.ndarray, *, t_settle: float, bands: Mapping[str, float],
                  h: float | None = None) -> dict[str, dict[str, Any]]:
    """channel_metrics plus settling time into `bands` and control effort of u_a, per channel.

    Added keys: band, settling_time (settling_time above; None when it never settles),
    effort_u2 and effort_abs (control_effort of controller.u_a_i; None if not recorded)."""
    out = channel_metrics(result, t_settle=t_settle)
    t = np.asarray(result["time"], dtype=float)
    names = result.dtype.names
    for i, ch in enumerate(CHANNELS, start=1):
        m = out[ch]
        m["band"] = float(bands[ch])
        m["settling_time"] = settling_time(t, tracking_error(result, i), bands[ch])
        ua = f"controller.u_a_{i}"
        e2, e1 = control_effort(t, result[ua], h=h) if ua in names else (None, None)
        m["effort_u2"], m["effort_abs"] = _opt(e2), _opt(e1)
    return out


# --------------------------------------------------------------------------- row tables (md, csv)

def _cell(v: Any, fmt: str, missing: str) -> str:
    if v is None:
        return missing
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return fmt.format(float(v)) if math.isfinite(v) else missing
    return str(v)


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[Column], *,
                   float_format: str = "{:.4g}", missing: str = "n/a") -> str:
    """GitHub-flavoured Markdown table; columns as in format_table (key, header, format)."""
    specs = []
    for c in columns:
        key, head, fmt = (c, c, None) if isinstance(c, str) else (tuple(c) + (None, None))[:3]
        specs.append((key, str(head), fmt or float_format))
    out = ["| " + " | ".join(h for _, h, _ in specs) + " |", "|" + "---|" * len(specs)]
    for r in rows:
        out.append("| " + " | ".join(_cell(r.get(k), f, missing).replace("|", "\\|")
                                     for k, _, f in specs) + " |")
    return "\n".join(out)


def write_rows_csv(rows: Sequence[Mapping[str, Any]], path: PathLike,
                   columns: Sequence[str] | None = None) -> Path:
    """Rows of dicts as CSV; floats at full precision (repr), None as an empty cell."""
    path = Path(path)
    columns = list(columns or (rows[0].keys() if rows else ()))

    def fmt(v):
        if v is None:
            return ""
        if isinstance(v, (float, np.floating)):
            return repr(float(v))
        return v

    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([fmt(r.get(c)) for c in columns])
    return path
