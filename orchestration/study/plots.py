"""Report figures of a co-simulation result (see results.py for the result format).

Figures are built as matplotlib.figure.Figure objects with an Agg canvas attached, never
through pyplot: that needs no global matplotlib.use("Agg") (which would break a user's
interactive session or notebook) and works on headless CI. Each plot_* function draws into
`fig` (cleared first) or a new Figure and returns it; save_all writes the PNGs.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence, Union

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine

from .results import CHANNELS, PAPER_TABLE2, _per_channel, event_times, savefig_atomic, tracking_error

PathLike = Union[str, Path]

# Channel display names and units; attitude in rad as in the paper's Fig. 2.
_SYM = {"phi": r"\phi", "theta": r"\theta", "psi": r"\psi", "z": "z", "x": "x", "y": "y"}
_TEX = {ch: f"${s}$" for ch, s in _SYM.items()}
_NAME = {"phi": "roll", "theta": "pitch", "psi": "yaw", "z": "altitude", "x": "x position",
         "y": "y position"}
_UNIT = {"phi": "rad", "theta": "rad", "psi": "rad", "z": "m", "x": "m", "y": "m"}
# Held inputs u_a: forces for every channel except yaw, which is a torque (controller core).
_U_UNIT = {"phi": "N", "theta": "N", "psi": "N m", "z": "N", "x": "N", "y": "N"}
# Reference of each output: phi_d/theta_d come from the position loop, the rest are commands.
_REF = {"phi": "phi_d", "theta": "theta_d", "psi": "psi_d", "z": "z_d", "x": "x_d", "y": "y_d"}

# Panel positions in the 3x2 grid: attitude down the left column, position down the right.
_GRID = {"phi": (0, 0), "theta": (1, 0), "psi": (2, 0), "z": (0, 1), "x": (1, 1), "y": (2, 1)}


def _figure(fig: Figure | None, *, size=(11.0, 8.0)) -> Figure:
    if fig is None:
        fig = Figure(figsize=size, layout="constrained")
        FigureCanvasAgg(fig)
    else:
        fig.clear()
    return fig


def _six_axes(fig: Figure) -> dict[str, object]:
    """Six channel panels sharing the time axis, in the _GRID layout."""
    axs = fig.subplots(3, 2, sharex=True, squeeze=False)
    for ax in axs[-1]:
        ax.set_xlabel("time t [s]")
    return {ch: axs[r][c] for ch, (r, c) in _GRID.items()}


def _figure_legend(fig: Figure, *, ncol: int) -> None:
    """One legend below all panels, from the first artist of each label on any axes."""
    seen = {}
    for ax in fig.axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    if seen:
        # "outside" needs constrained layout (our own figures); a caller's figure gets it inside.
        outside = isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)
        fig.legend(list(seen.values()), list(seen), ncol=ncol, fontsize="small",
                   loc="outside lower center" if outside else "lower center")


def _field(result, name):
    return np.asarray(result[name], dtype=float) if name in result.dtype.names else None


def _error(result, i):
    """The true tracking error of channel i (results.tracking_error), None when v1_i is missing."""
    return tracking_error(result, i) if f"controller.v1_{i}" in result.dtype.names else None


def _style(ax, *, legend=True, legend_loc="best"):
    ax.grid(True, alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:  # fields may be missing: no empty legend
        ax.legend(loc=legend_loc, fontsize="small")
    ax.margins(x=0)


# --------------------------------------------------------------------------- figures

def plot_tracking(result: np.ndarray, *, fig: Figure | None = None) -> Figure:
    """Outputs vs references per channel (paper's Fig. 2); reference dashed."""
    fig = _figure(fig)
    t = _field(result, "time")
    for i, (ch, ax) in enumerate(_six_axes(fig).items()):
        y = _field(result, f"plant.{ch}")
        ref = _field(result, f"controller.{_REF[ch]}")
        if y is not None:
            ax.plot(t, y, color="C0", lw=1.4, label=f"{_TEX[ch]}")
        if ref is not None:
            ax.plot(t, ref, color="C3", lw=1.2, ls="--", label=f"${_SYM[ch]}_d$")
        ax.set_title(f"{_NAME[ch]} {_TEX[ch]}: output vs reference")
        ax.set_ylabel(f"{_TEX[ch]} [{_UNIT[ch]}]")
        _style(ax)
    fig.suptitle("Tracking performance")
    return fig


def plot_errors(result: np.ndarray, *, t_settle: float = 12.0, fig: Figure | None = None) -> Figure:
    """Tracking errors v1_i = eta_i - eta_d,i (true, with measurement noise: results.tracking_error)
    with the t >= t_settle metrics window shaded."""
    fig = _figure(fig)
    t = _field(result, "time")
    after = t >= t_settle
    for i, (ch, ax) in enumerate(_six_axes(fig).items(), start=1):
        v1 = _error(result, i)
        ax.plot(t, v1, color="C0", lw=1.2)
        ax.axhline(0.0, color="k", lw=0.6)
        if after.any():
            ax.axvspan(t_settle, t[-1], color="C2", alpha=0.12, lw=0,
                       label=f"t $\\geq$ {t_settle:g} s")
            peak = float(np.max(np.abs(v1[after])))
            ax.text(0.98, 0.95, f"max|$v_{{1,{i}}}$| (t$\\geq${t_settle:g} s) = {peak:.3g} {_UNIT[ch]}",
                    transform=ax.transAxes, ha="right", va="top", fontsize=8,
                    bbox=dict(boxstyle="round", fc="white", alpha=0.8, lw=0.5))
        ax.set_title(f"{_NAME[ch]} error $v_{{1,{i}}}$ ({ch})")
        ax.set_ylabel(f"$v_{{1,{i}}}$ [{_UNIT[ch]}]")
        _style(ax, legend_loc="lower right")  # upper right holds the max|v1| box
    fig.suptitle("Tracking errors")
    return fig


def plot_controls(result: np.ndarray, *, fig: Figure | None = None) -> Figure:
    """Held actuator values u_a_i (zero-order hold), beta_i thin, event instants as ticks."""
    fig = _figure(fig)
    t = _field(result, "time")
    for i, (ch, ax) in enumerate(_six_axes(fig).items(), start=1):
        beta = _field(result, f"controller.beta_{i}")
        ua = _field(result, f"controller.u_a_{i}")
        if beta is not None:
            ax.plot(t, beta, color="0.55", lw=0.6, label=r"$\beta_i$ (law before the trigger)")
        if ua is not None:
            ax.plot(t, ua, color="C0", lw=1.1, drawstyle="steps-post",
                    label=r"$u_{a,i}$ (held value sent to the actuator)")
        te = event_times(result, i)
        title = f"{_NAME[ch]} channel {i} ({ch}): control"
        if te is not None:
            # x in data, y in axes coordinates: ticks sit on the bottom edge whatever the scale.
            ax.plot(te, np.full(te.size, 0.03), ls="none", marker="|", ms=5, mew=0.6,
                    color="C3", transform=ax.get_xaxis_transform(), label="transmission instants")
            title += f", {te.size} transmission" + ("" if te.size == 1 else "s")
        ax.set_title(title)
        ax.set_ylabel(f"$u_{{a,{i}}}$ [{_U_UNIT[ch]}]")
        _style(ax, legend=False)
    # One shared legend: per-panel legends would hide the traces, and all panels look alike.
    _figure_legend(fig, ncol=3)
    fig.suptitle("Control inputs sent to the actuators (event-triggered)")
    return fig


def plot_transmissions(result: np.ndarray, *, time_triggered_count=None,
                       paper: Sequence[int] | None = PAPER_TABLE2,
                       fig: Figure | None = None) -> Figure:
    """Grouped bars per channel: ours (event-triggered), time-triggered, paper's Table 2.

    time_triggered_count: one int (every sample transmits on every channel) or six ints."""
    fig = _figure(fig, size=(10.0, 5.0))
    ours = []
    for i in range(1, 7):
        te = event_times(result, i)
        ours.append(None if te is None else int(te.size))
    series = [("this run, event-triggered", ours, "C0")]
    if time_triggered_count is not None:
        series.append(("time-triggered", _per_channel(time_triggered_count), "0.6"))
    if paper is not None:
        series.append(("paper, Table 2", _per_channel(paper), "C1"))
    ax = fig.subplots()
    x = np.arange(6)
    w = 0.8 / len(series)
    for k, (label, vals, color) in enumerate(series):
        h = [np.nan if v is None else v for v in vals]
        bars = ax.bar(x + (k - (len(series) - 1) / 2) * w, h, w, label=label, color=color)
        ax.bar_label(bars, labels=["" if v is None else str(v) for v in vals],
                     fontsize=7, padding=2, rotation=90 if len(series) > 2 else 0)
    ax.set_xticks(x, [f"{_TEX[c]}\n({c})" for c in CHANNELS])
    ax.set_ylabel("transmissions [count]")
    ax.set_title("Transmissions per channel")
    ax.margins(y=0.15)  # headroom for the value labels
    ax.grid(True, axis="y", alpha=0.3)
    _figure_legend(fig, ncol=len(series))  # outside: inside it would cover the value labels
    return fig


def plot_adaptive(result: np.ndarray, *, fig: Figure | None = None) -> Figure:
    """Adaptive estimates Lambda_hat_1..6 and Gamma_hat_1..3 (panels only for present fields)."""
    fig = _figure(fig, size=(11.0, 4.5))
    t = _field(result, "time")
    groups = [(r"\hat\Lambda", "Lambda_hat", 6), (r"\hat\Gamma", "Gamma_hat", 3)]
    present = [(tex, base, [(j, _field(result, f"controller.{base}_{j}")) for j in range(1, n + 1)])
               for tex, base, n in groups]
    present = [(tex, base, [(j, y) for j, y in s if y is not None]) for tex, base, s in present]
    present = [g for g in present if g[2]]
    if not present:
        ax = fig.subplots()
        ax.text(0.5, 0.5, "no adaptive estimates in this result", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    axs = fig.subplots(1, len(present), squeeze=False)[0]
    for ax, (tex, base, series) in zip(axs, present):
        for j, y in series:
            label = f"${tex}_{j}$" + (f" ({CHANNELS[j - 1]})" if base == "Lambda_hat" else "")
            ax.plot(t, y, lw=1.2, label=label)
        ax.set_title(f"adaptive estimates ${tex}_i$")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(f"${tex}_i$ [-]")
        _style(ax)
    fig.suptitle("Adaptive parameter estimates")
    return fig


def save_all(result: np.ndarray, folder: PathLike, *, prefix: str = "", t_settle: float = 12.0,
             time_triggered_count=None, dpi: int = 150) -> list[Path]:
    """Write every figure as <folder>/<prefix><name>.png; returns the paths written."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures = {
        "tracking": lambda: plot_tracking(result),
        "errors": lambda: plot_errors(result, t_settle=t_settle),
        "controls": lambda: plot_controls(result),
        "transmissions": lambda: plot_transmissions(result, time_triggered_count=time_triggered_count),
        "adaptive": lambda: plot_adaptive(result),
    }
    paths = []
    for name, make in figures.items():
        path = folder / f"{prefix}{name}.png"
        savefig_atomic(make(), path, dpi=dpi)
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- study figures

ATTITUDE = ("phi", "theta", "psi")
POSITION = ("z", "x", "y")


def _stacked_axes(fig: Figure, n: int) -> list:
    axs = list(fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0])
    axs[-1].set_xlabel("time t [s]")
    return axs


def plot_channel_controls(result: np.ndarray, *, channels: Sequence[str] = ATTITUDE,
                          title: str | None = None, fig: Figure | None = None) -> Figure:
    """Held control u_a_i of the given channels, one panel each (paper's Figs. 4 and 6)."""
    fig = _figure(fig, size=(10.0, 2.4 * len(channels) + 0.8))
    t = _field(result, "time")
    for ax, ch in zip(_stacked_axes(fig, len(channels)), channels):
        i = CHANNELS.index(ch) + 1
        ua = _field(result, f"controller.u_a_{i}")
        if ua is not None:
            ax.plot(t, ua, color="C0", lw=0.9, drawstyle="steps-post", label=f"$u_{{a,{i}}}$")
        te = event_times(result, i)
        n = "" if te is None else f", {te.size} transmissions"
        ax.set_title(f"{_NAME[ch]} channel {i} ({ch}): event-triggered control{n}", fontsize="medium")
        ax.set_ylabel(f"$u_{{a,{i}}}$ [{_U_UNIT[ch]}]")
        _style(ax, legend=False)
    fig.suptitle(title or "Event-triggered control laws")
    return fig


def plot_inter_event(result: np.ndarray, *, channels: Sequence[str] = ATTITUDE,
                     title: str | None = None, fig: Figure | None = None) -> Figure:
    """Inter-event intervals t_k - t_{k-1} as stems at the event instants t_k (Figs. 5 and 7)."""
    fig = _figure(fig, size=(10.0, 2.4 * len(channels) + 0.8))
    for ax, ch in zip(_stacked_axes(fig, len(channels)), channels):
        i = CHANNELS.index(ch) + 1
        te = event_times(result, i)
        gaps = np.diff(te) if te is not None else np.empty(0)
        if gaps.size:
            ax.vlines(te[1:], 0.0, gaps, color="C0", lw=0.6)
            ax.plot(te[1:], gaps, ls="none", marker="o", ms=2.0, color="C0")
            stats = f"{te.size} events, min {gaps.min():.3g} s, mean {gaps.mean():.3g} s"
        else:
            ax.text(0.5, 0.5, "fewer than two events", ha="center", va="center", transform=ax.transAxes)
            stats = "fewer than two events"
        ax.set_ylim(bottom=0.0)
        ax.set_title(f"{_NAME[ch]} channel {i} ({ch}): triggering interval ({stats})", fontsize="medium")
        ax.set_ylabel(r"$t_{k}-t_{k-1}$ [s]")
        _style(ax, legend=False)
    fig.suptitle(title or "Inter-event (triggering) intervals")
    return fig


def plot_scheme_errors(results: Mapping[str, np.ndarray], *,
                       stopped: Mapping[str, float] | None = None,
                       fig: Figure | None = None) -> Figure:
    """Tracking errors v1_i of several runs overlaid, per channel (paper's Fig. 8).

    results: {label: result}; stopped: {label: time} of runs that diverged, drawn up to where
    they stopped and labelled so. The y-range follows the runs that did not stop (a diverging
    trace would flatten them); when a run stopped in the first tenth of the longest run, an
    inset per panel shows that early window at its own scale."""
    fig = _figure(fig)
    stopped = dict(stopped or {})
    t_end = max((float(r["time"][-1]) for r in results.values() if len(r)), default=0.0)
    early = [ts for lab, ts in stopped.items() if lab in results and ts <= 0.1 * t_end]
    for i, (ch, ax) in enumerate(_six_axes(fig).items(), start=1):
        lo, hi = np.inf, -np.inf
        traces = []
        for k, (label, res) in enumerate(results.items()):
            t, v1 = _field(res, "time"), _error(res, i)
            if t is None or v1 is None or not len(t):
                continue
            color = f"C{k}"
            if label in stopped:
                text = f"{label} (diverged at t={stopped[label]:.3g} s)"
                ax.axvline(stopped[label], color=color, ls=":", lw=1.0)
            else:
                text = label
                fin = v1[np.isfinite(v1)]
                if fin.size:
                    lo, hi = min(lo, fin.min()), max(hi, fin.max())
            ax.plot(t, v1, color=color, lw=1.0, label=text)
            traces.append((t, v1, color))
        if np.isfinite(lo) and hi > lo:
            pad = 0.08 * (hi - lo)
            ax.set_ylim(lo - pad, hi + pad)
        if early:  # in the half of the panel away from where the errors settle (zero)
            y0, y1 = ax.get_ylim()
            upper = not (y1 > y0 and (0.0 - y0) / (y1 - y0) > 0.5)
            inset = ax.inset_axes([0.58, 0.52 if upper else 0.06, 0.4, 0.42])
            t_win = 2.0 * max(early) + 1e-9
            for t, v1, color in traces:
                win = t <= t_win
                inset.plot(t[win], v1[win], color=color, lw=0.9)
            inset.set_xlim(0.0, t_win)
            inset.tick_params(labelsize=6)
            inset.grid(True, alpha=0.3)
            inset.set_title(f"first {t_win * 1e3:.0f} ms", fontsize=6, pad=2)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_title(f"{_NAME[ch]} error $v_{{1,{i}}}$ ({ch})")
        ax.set_ylabel(f"$v_{{1,{i}}}$ [{_UNIT[ch]}]")
        _style(ax, legend=False)
    _figure_legend(fig, ncol=max(1, len(results)))
    fig.suptitle("Tracking errors under different control schemes")
    return fig
