"""Summary of a campaign: results.csv, summary.md and the figures a person would rather look at.

- severity.png: yaw and position error and transmissions against the first swept axis, one
  line per value of the other axes (e.g. per scheme); cases that did not run to the end are
  marked with an x at the top of the panel.
- success_map.png: outcome of every case over the first two swept axes.
- tradeoff.png: transmissions against position error, coloured by the first axis.
- summary.md: the table of cases, and per line of severity.png the first axis value at which
  the controller stops coping (the first case that does not converge).

Every file is written to a temporary name and renamed into place (study.results.atomic_path),
so an interrupted run never leaves a truncated file under a final name.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Sequence

from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from ..study.results import atomic_path, savefig_atomic, write_text_atomic
from .case import BANDS, FLIGHT_BANDS
from .spec import CampaignSpec

OUTCOME_COLOURS = {"converged": "#2ca02c", "bounded": "#dbb40c", "diverged": "#d62728",
                   "fmu_error": "#9467bd", "failed": "#222222"}
POS = ("z", "x", "y")


def position_error(row) -> float | None:
    vals = [row.get(f"max_abs_after_{c}") for c in POS]
    return None if any(v is None for v in vals) else max(vals)


def total_transmissions(row) -> int | None:
    vals = [row.get(f"transmissions_{c}") for c in ("phi", "theta", "psi", *POS)]
    return None if any(v is None for v in vals) else int(sum(vals))


def write_results_csv(rows: Sequence[dict], path: Path) -> Path:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
    return path


def _lines(spec: CampaignSpec, rows):
    """(label, [rows sorted by the first axis]) for each combination of the other axes."""
    first, others = spec.axes[0].name, [a.name for a in spec.axes[1:]]
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(o) for o in others), []).append(r)
    out = []
    for key, rs in groups.items():
        label = ", ".join(f"{o}={v}" for o, v in zip(others, key)) or spec.name
        out.append((label, sorted(rs, key=lambda r: r[first])))
    return out


def stops_coping(spec: CampaignSpec, rows) -> list[dict[str, Any]]:
    """Per line: the first value of the first axis, in the order of the spec, whose case ran and
    did not converge (a `failed` case, which has no result, is skipped)."""
    first = spec.axes[0]
    order = {v: i for i, v in enumerate(first.values)} if first.values is not None else None
    out = []
    for label, rs in _lines(spec, rows):
        rs = sorted(rs, key=lambda r: order.get(r[first.name], 0)) if order else rs
        # a failed case has no result (the worker crashed): it is no evidence of where the
        # controller stops coping, and a rerun runs it again
        bad = next((r for r in rs if r["outcome"] not in ("converged", "failed")), None)
        by = {o: [r[first.name] for r in rs if r["outcome"] == o] for o in OUTCOME_COLOURS}
        out.append({"line": label, "axis": first.name,
                    "first_not_converged": None if bad is None else bad[first.name],
                    "outcome": None if bad is None else bad["outcome"],
                    "detail": None if bad is None else (bad.get("message") or "")[:120],
                    **{f"{o}_at": v for o, v in by.items() if v}})
    return out


def plot_severity(spec: CampaignSpec, rows) -> Figure:
    fig = Figure(figsize=(11, 7.5), layout="constrained")
    axs = fig.subplots(3, 1, sharex=True)
    first = spec.axes[0].name
    categorical = not all(isinstance(r[first], (int, float)) for r in rows)
    xs_all = sorted({r[first] for r in rows}, key=str) if categorical else None
    plotted = [False, False, False]
    for label, rs in _lines(spec, rows):
        x = [xs_all.index(r[first]) if categorical else r[first] for r in rs]
        series = ([r.get("max_abs_after_psi") for r in rs], [position_error(r) for r in rs],
                  [total_transmissions(r) for r in rs])
        for k, (ax, ys) in enumerate(zip(axs, series)):
            ok = [(xi, yi) for xi, yi, r in zip(x, ys, rs) if yi is not None and r["outcome"] in ("converged", "bounded")]
            plotted[k] = plotted[k] or bool(ok)
            line, = ax.plot([p[0] for p in ok], [p[1] for p in ok], "o-", label=label)
            bad = [xi for xi, r in zip(x, rs) if r["outcome"] not in ("converged", "bounded")]
            if bad:
                ax.plot(bad, [1.0] * len(bad), "x", color=line.get_color(), markersize=9,
                        transform=ax.get_xaxis_transform(), clip_on=False)
    axs[0].set_ylabel("yaw error [rad]")
    axs[1].set_ylabel("position error [m]")
    axs[2].set_ylabel("transmissions (all channels)")
    axs[0].axhline(0.05, color="0.5", lw=0.8, ls="--")
    axs[1].axhline(0.1, color="0.5", lw=0.8, ls="--")
    for ax, band, has_data in zip(axs[:2], (0.05, 0.1), plotted):
        if not has_data:  # no case ran to the end: only the band would set the limits
            ax.set_ylim(band / 10, band * 10)
        ax.set_yscale("log")
    axs[-1].set_xlabel(first)
    if categorical:
        axs[-1].set_xticks(range(len(xs_all)), [str(v) for v in xs_all])
    for ax in axs:
        ax.grid(True, alpha=0.3)
    axs[0].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"{spec.name}: largest error after convergence and transmissions "
                 "(x at the top: did not run to the end; dashed: bands)")
    return fig


def plot_success_map(spec: CampaignSpec, rows) -> Figure:
    fig = Figure(figsize=(9, 5.5), layout="constrained")
    names = [a.name for a in spec.axes]
    xa = names[0]
    ya = names[1] if len(names) > 1 else None
    xv = sorted({r[xa] for r in rows}, key=lambda v: (str(type(v)), v))
    yv = sorted({r[ya] for r in rows}, key=lambda v: (str(type(v)), v)) if ya else [None]
    rest = names[2:]
    panels = sorted({tuple(r.get(n) for n in rest) for r in rows}, key=str) or [()]
    axs = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, key in zip(axs, panels):
        for r in rows:
            if tuple(r.get(n) for n in rest) != key:
                continue
            i, j = xv.index(r[xa]), yv.index(r[ya]) if ya else 0
            ax.add_patch(Rectangle(
                (i - 0.45, j - 0.45), 0.9, 0.9, color=OUTCOME_COLOURS.get(r["outcome"], "white")))
        ax.set_xlim(-0.5, len(xv) - 0.5)
        ax.set_ylim(-0.5, len(yv) - 0.5)
        ax.set_xticks(range(len(xv)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xv], rotation=45)
        ax.set_yticks(range(len(yv)), [("" if v is None else f"{v:g}" if isinstance(v, float) else str(v)) for v in yv])
        ax.set_xlabel(xa)
        if ya:
            ax.set_ylabel(ya)
        if rest:
            ax.set_title(", ".join(f"{n}={v}" for n, v in zip(rest, key)))
    handles = [Patch(color=c, label=o)
               for o, c in OUTCOME_COLOURS.items()]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=9)
    fig.suptitle(f"{spec.name}: outcome of every case")
    return fig


def plot_tradeoff(spec: CampaignSpec, rows) -> Figure:
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax = fig.subplots()
    first = spec.axes[0].name
    done = [r for r in rows if r["outcome"] in ("converged", "bounded")]
    for label, rs in _lines(spec, done):
        ax.plot([total_transmissions(r) for r in rs], [position_error(r) for r in rs], "o-", label=label)
        for r in rs:
            ax.annotate(f"{r[first]}", (total_transmissions(r), position_error(r)), fontsize=7,
                        textcoords="offset points", xytext=(3, 3))
    ax.set_xlabel("transmissions, all six channels")
    ax.set_ylabel("largest position error after convergence [m]")
    ax.grid(True, alpha=0.3)
    if done:
        ax.legend(fontsize=8)
    ax.set_title(f"{spec.name}: communication vs tracking (labels: {first})")
    return fig


def outcome_legend(spec: CampaignSpec) -> str:
    """What each outcome means for this campaign (orchestration.campaign.case): its bands and the
    scenario's limits (orchestration.study.scenario.LIMITS)."""
    bands = BANDS if spec.profile == "paper" else FLIGHT_BANDS
    within = ", ".join(f"{c} {b:g} {'m' if c in POS else 'rad'}" for c, b in bands.items())
    return (f"Outcomes: converged = every error after t_settle = {spec.t_settle:g} s within its band ({within}); "
            "bounded = ran to the end inside the scenario's limits (|phi|, |theta| < pi/2, |psi| < pi, position "
            "within 100 m, rates under 1e3) but outside a band, however far (results.csv has every channel's error); "
            "diverged = a limit crossed (time and channel in results.csv); fmu_error = an FMU refused or failed; "
            "failed = no result (the worker crashed or the case raised).")


def summarise(spec: CampaignSpec, rows, out_dir, *, dpi: int = 150) -> dict[str, Any]:
    """Write results.csv, summary.md and the three figures; returns what it wrote and found."""
    out = Path(out_dir)
    files = [write_results_csv(rows, out / "results.csv")]
    for name, fn in (("severity", plot_severity), ("success_map", plot_success_map), ("tradeoff", plot_tradeoff)):
        path = out / f"{name}.png"
        savefig_atomic(fn(spec, rows), path, dpi=dpi)
        files.append(path)
    coping = stops_coping(spec, rows)
    axes = [a.name for a in spec.axes]
    counts = {o: sum(r["outcome"] == o for r in rows) for o in OUTCOME_COLOURS}
    lines = [f"# Campaign {spec.name}", "",
             f"{len(rows)} cases, {spec.t_stop:g} s at h = {spec.h * 1e3:g} ms; outcomes: "
             + ", ".join(f"{k} {v}" for k, v in counts.items() if v), "", outcome_legend(spec), "",
             "## Where the controller stops coping", "",
             f"| line | first {axes[0]} that does not converge | outcome | {axes[0]} per outcome |",
             "|---|---|---|---|"]
    if counts["failed"]:
        lines[-2:-2] = [f"{counts['failed']} case(s) failed (no result: the worker crashed or the case raised); "
                        "they are not taken as where a line stops coping, and a rerun runs them again.", ""]
    lines += [f"| {c['line']} | {'-' if c['first_not_converged'] is None else c['first_not_converged']} | "
              f"{c['outcome'] or 'all ran converged'} | "
              + "; ".join(f"{o}: {', '.join(map(str, c[o + '_at']))}" for o in OUTCOME_COLOURS if o + "_at" in c)
              + " |" for c in coping]
    lines += ["", "## Cases", "",
              "| " + " | ".join(axes + ["outcome", "yaw err [rad]", "pos err [m]", "transmissions", "t_end [s]"]) + " |",
              "|" + "---|" * (len(axes) + 5)]
    for r in rows:
        yaw, pos, tx = r.get("max_abs_after_psi"), position_error(r), total_transmissions(r)
        lines.append("| " + " | ".join([str(r.get(a)) for a in axes] + [
            r["outcome"], "-" if yaw is None else f"{yaw:.4f}", "-" if pos is None else f"{pos:.4f}",
            "-" if tx is None else str(tx), "-" if r.get("t_end") is None else f"{r['t_end']:.4g}"]) + " |")
    lines += ["", "Figures: [severity.png](severity.png), [success_map.png](success_map.png), "
              "[tradeoff.png](tradeoff.png). Raw rows: results.csv (every row with its resume key: the ledger "
              "results.jsonl)."]
    write_text_atomic(out / "summary.md", "\n".join(lines) + "\n")
    files.append(out / "summary.md")
    return {"files": [str(f) for f in files], "stops_coping": coping, "counts": counts}
