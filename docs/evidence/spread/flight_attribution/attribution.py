"""Which channel's events set the flight profile's event/time error ratios (docs/FLIGHT.md, the
20 % target of issue 8). Event-triggered spreads with the absolute thresholds s2_i of some
channels scaled, against the time-triggered medians of docs/evidence/spread/flight_eps1e-3_<h>/
(eta0 perturbed by 1e-3, seed 0). s2 is not in the law (15), so the time-triggered runs are those
of that folder whatever s2 is; mu and s1 are, so they stay at flight.ssv's values. Run from the
repository root (about 8 min on 2 cores):

    python docs/evidence/spread/flight_attribution/attribution.py

It writes <setting>/flight/spread.{json,md} and summary.md next to this file.
"""
import json
import subprocess
from pathlib import Path

from controller_fmu import profiles

HERE = Path(__file__).resolve().parent
SPREAD = HERE.parent
CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
TABLE2 = (712, 1636, 367, 271, 246, 260)  # the paper's event-triggered transmissions over 20 s
STEP_NAME = {0.001: "1ms", 0.005: "5ms", 0.01: "10ms"}

# (name, h [s], runs, {channel index 1..6: factor on s2_i}, what it asks)
SETTINGS = [
    ("base_1ms", 0.001, 10, {}, "flight.ssv"),
    ("all0.5_1ms", 0.001, 10, dict.fromkeys(range(1, 7), 0.5), "every channel"),
    ("all0.25_1ms", 0.001, 10, dict.fromkeys(range(1, 7), 0.25), "every channel"),
    ("all0.1_1ms", 0.001, 10, dict.fromkeys(range(1, 7), 0.1), "every channel"),
    ("att0.5_1ms", 0.001, 10, dict.fromkeys((1, 2, 3), 0.5), "attitude only"),
    ("pos0.5_1ms", 0.001, 10, dict.fromkeys((4, 5, 6), 0.5), "position only"),
    ("z0.5_1ms", 0.001, 10, {4: 0.5}, "z only"),
    ("xy0.5_1ms", 0.001, 10, {5: 0.5, 6: 0.5}, "x, y only"),
    ("x0.9_1ms", 0.001, 10, {5: 0.9}, "x only"),
    ("x0.8_1ms", 0.001, 10, {5: 0.8}, "x only"),
    ("x0.7_1ms", 0.001, 10, {5: 0.7}, "x only"),
    ("x0.5_1ms", 0.001, 10, {5: 0.5}, "x only"),
    ("pitch0.01_1ms", 0.001, 10, {2: 0.01}, "pitch only"),
    ("x0.5_pitch0.01_1ms", 0.001, 10, {2: 0.01, 5: 0.5}, "x and pitch"),
    ("yaw0.5_1ms", 0.001, 10, {3: 0.5}, "yaw only"),
    ("yaw0.3_1ms", 0.001, 20, {3: 0.3}, "yaw only"),
    ("base_5ms", 0.005, 20, {}, "flight.ssv"),
    ("yaw0.5_5ms", 0.005, 20, {3: 0.5}, "yaw only"),
    ("yaw0.3_5ms", 0.005, 20, {3: 0.3}, "yaw only"),
    ("yaw0.2_5ms", 0.005, 20, {3: 0.2}, "yaw only"),
    ("xy0.5_5ms", 0.005, 10, {5: 0.5, 6: 0.5}, "x, y only"),
    ("z0.5_5ms", 0.005, 10, {4: 0.5}, "z only"),
    ("all0.5_5ms", 0.005, 10, dict.fromkeys(range(1, 7), 0.5), "every channel"),
    ("yaw0.3_10ms", 0.01, 20, {3: 0.3}, "yaw only"),
]


def run(name, h, runs, scale):
    s2 = profiles.load("flight")
    sets = [a for i, k in scale.items() for a in ("--set", f"controller.s2_{i}={s2['s2_%d' % i] * k!r}")]
    subprocess.run(["quadfmu", "spread", "--profile", "flight", "--trigger", "event", "--runs", str(runs),
                    "--eps", "1e-3", "--step", repr(h), *sets, "-o", str(HERE / name)],
                   check=True, stdout=subprocess.DEVNULL)
    return json.loads((HERE / name / "flight" / "spread.json").read_text())["modes"]["event"]


def main():
    s2 = profiles.load("flight")
    rows = []
    for name, h, runs, scale, what in SETTINGS:
        ev = run(name, h, runs, scale)
        ref = json.loads((SPREAD / f"flight_eps1e-3_{STEP_NAME[h]}" / "spread.json").read_text())
        time = ref["modes"]["time"]["channels"]
        ratio = [ev["channels"][c]["max_abs_after"]["median"] / time[c]["max_abs_after"]["median"] for c in CHANNELS]
        tx = [ev["channels"][c]["transmissions"]["max"] for c in CHANNELS]
        change = ", ".join(f"s2_{i} x {k:g}" for i, k in scale.items()) or "none"
        mark = lambda ok: "yes" if ok else "no"  # noqa: E731
        rows.append(f"| {STEP_NAME[h]} | {what}: {change} | {ev['finished']}/{runs} | "
                    + " | ".join(f"{r:.2f}" for r in ratio) + " | " + ", ".join(f"{t:.0f}" for t in tx)
                    + f" | {mark(max(ratio) <= 1.2)} | {mark(all(t <= m for t, m in zip(tx, TABLE2)))} |")
    head = ("# Event/time error ratios with scaled absolute thresholds (flight profile, paper_x)\n\n"
            "Written by attribution.py. Ratio: the event-triggered median of max |v1| over [12, 20] s over "
            "the time-triggered median of docs/evidence/spread/flight_eps1e-3_<h>/ (eta0 perturbed by 1e-3, "
            f"seed 0). flight.ssv's s2: {', '.join(format(s2['s2_%d' % i], 'g') for i in range(1, 7))}. "
            "Transmissions: the most in any run (Table 2: 712, 1636, 367, 271, 246, 260).\n\n"
            "| h | s2 changed | finished | phi | theta | psi | z | x | y | transmissions, most | all within 20 % | within Table 2 |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    (HERE / "summary.md").write_text(head + "\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
