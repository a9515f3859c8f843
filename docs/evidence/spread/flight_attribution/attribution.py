"""Which channel's events set the event/time error ratios of the flight and x500 profiles
(docs/FLIGHT.md, the 20 % target of issue 8). Event-triggered spreads with the absolute
thresholds s2_i of some channels scaled, or the band's relative share narrowed (band_share_i),
against the time-triggered medians of docs/evidence/spread/ (flight: flight_eps1e-3_<h>/, eta0
perturbed by 1e-3; x500: x500*/, by 1e-9; seed 0). Neither s2 nor band_share is in the law
(15), so the time-triggered runs are those of that folder; mu and s1 are, so they stay at the
profile's values. Run from the repository root (about 10 min on 2 cores):

    python docs/evidence/spread/flight_attribution/attribution.py

It writes <setting>/<profile>/spread.{json,md} and summary.md next to this file.

The committed outputs are of flight profile 43 (flight.ssv at git c773f56, before DESIGN.md's
#44 lowered its thresholds and added the hold on z, x, y and u_switch 0.2). flight.ssv and
flight_eps1e-3_<h>/ now hold #44, so a rerun measures #44 against its own time-triggered runs.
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

# (name, profile, h [s], runs, {channel 1..6: factor on s2_i}, {channel: band_share_i}, what it asks)
E = {}
ATT, POS, ALL6 = (1, 2, 3), (4, 5, 6), tuple(range(1, 7))
ALWAYS = 1e-9  # an s2 factor that, with band_share 0, makes a channel transmit at every step
SETTINGS = [
    ("base_1ms", "flight", 0.001, 10, E, E, "flight.ssv"),
    ("all0.5_1ms", "flight", 0.001, 10, dict.fromkeys(ALL6, 0.5), E, "every channel"),
    ("all0.25_1ms", "flight", 0.001, 10, dict.fromkeys(ALL6, 0.25), E, "every channel"),
    ("all0.1_1ms", "flight", 0.001, 10, dict.fromkeys(ALL6, 0.1), E, "every channel"),
    ("att0.5_1ms", "flight", 0.001, 10, dict.fromkeys(ATT, 0.5), E, "attitude only"),
    ("pos0.5_1ms", "flight", 0.001, 10, dict.fromkeys(POS, 0.5), E, "position only"),
    ("z0.5_1ms", "flight", 0.001, 10, {4: 0.5}, E, "z only"),
    ("xy0.5_1ms", "flight", 0.001, 10, {5: 0.5, 6: 0.5}, E, "x, y only"),
    ("x0.9_1ms", "flight", 0.001, 10, {5: 0.9}, E, "x only"),
    ("x0.8_1ms", "flight", 0.001, 10, {5: 0.8}, E, "x only"),
    ("x0.7_1ms", "flight", 0.001, 10, {5: 0.7}, E, "x only"),
    ("x0.5_1ms", "flight", 0.001, 10, {5: 0.5}, E, "x only"),
    ("pitch0.01_1ms", "flight", 0.001, 10, {2: 0.01}, E, "pitch only"),
    ("x0.5_pitch0.01_1ms", "flight", 0.001, 10, {2: 0.01, 5: 0.5}, E, "x and pitch"),
    ("yaw0.5_1ms", "flight", 0.001, 10, {3: 0.5}, E, "yaw only"),
    ("yaw0.3_1ms", "flight", 0.001, 20, {3: 0.3}, E, "yaw only"),
    ("yawband0.5_1ms", "flight", 0.001, 20, E, {3: 0.5}, "yaw band only"),
    ("yawband0.2_1ms", "flight", 0.001, 20, E, {3: 0.2}, "yaw band only"),
    ("base_5ms", "flight", 0.005, 20, E, E, "flight.ssv"),
    ("yaw0.5_5ms", "flight", 0.005, 20, {3: 0.5}, E, "yaw only"),
    ("yaw0.3_5ms", "flight", 0.005, 20, {3: 0.3}, E, "yaw only"),
    ("yaw0.2_5ms", "flight", 0.005, 20, {3: 0.2}, E, "yaw only"),
    ("yawband0.5_5ms", "flight", 0.005, 20, E, {3: 0.5}, "yaw band only"),
    ("yawband0.2_5ms", "flight", 0.005, 20, E, {3: 0.2}, "yaw band only"),
    ("xy0.5_5ms", "flight", 0.005, 10, {5: 0.5, 6: 0.5}, E, "x, y only"),
    ("z0.5_5ms", "flight", 0.005, 10, {4: 0.5}, E, "z only"),
    ("all0.5_5ms", "flight", 0.005, 10, dict.fromkeys(ALL6, 0.5), E, "every channel"),
    ("yaw0.3_10ms", "flight", 0.01, 20, {3: 0.3}, E, "yaw only"),
    ("x500_base_5ms", "x500", 0.005, 10, E, E, "x500.ssv"),
    ("x500_att_z0.5_5ms", "x500", 0.005, 10, dict.fromkeys((1, 2, 3, 4), 0.5), E, "attitude and z"),
    ("x500_att_z0.3_5ms", "x500", 0.005, 10, dict.fromkeys((1, 2, 3, 4), 0.3), E, "attitude and z"),
    ("x500_all0.5_5ms", "x500", 0.005, 10, dict.fromkeys(ALL6, 0.5), E, "every channel"),
    ("x500_attband0.25_5ms", "x500", 0.005, 10, E, dict.fromkeys(ATT, 0.25), "attitude band only"),
    ("x500_always_roll_5ms", "x500", 0.005, 10, {1: ALWAYS}, {1: 0.0}, "roll at every step"),
    ("x500_always_att_5ms", "x500", 0.005, 10, dict.fromkeys(ATT, ALWAYS), dict.fromkeys(ATT, 0.0),
     "attitude at every step"),
    ("x500_always_xy_5ms", "x500", 0.005, 10, {5: ALWAYS, 6: ALWAYS}, {5: 0.0, 6: 0.0}, "x, y at every step"),
    ("x500_always_pos_5ms", "x500", 0.005, 10, dict.fromkeys(POS, ALWAYS), dict.fromkeys(POS, 0.0),
     "position at every step"),
    ("x500_always_all_5ms", "x500", 0.005, 10, dict.fromkeys(ALL6, ALWAYS), dict.fromkeys(ALL6, 0.0),
     "every channel at every step"),
]
EPS = {"flight": "1e-3", "x500": "1e-9"}
REFERENCE = {("flight", 0.001): "flight_eps1e-3_1ms", ("flight", 0.005): "flight_eps1e-3_5ms",
             ("flight", 0.01): "flight_eps1e-3_10ms", ("x500", 0.005): "x500"}


def run(name, profile, h, runs, scale, band):
    s2 = profiles.load(profile)
    sets = [a for i, k in scale.items() for a in ("--set", f"controller.s2_{i}={s2['s2_%d' % i] * k!r}")]
    sets += [a for i, k in band.items() for a in ("--set", f"controller.band_share_{i}={k!r}")]
    subprocess.run(["quadfmu", "spread", "--profile", profile, "--trigger", "event", "--runs", str(runs),
                    "--eps", EPS[profile], "--step", repr(h), *sets, "-o", str(HERE / name)],
                   check=True, stdout=subprocess.DEVNULL)
    return json.loads((HERE / name / profile / "spread.json").read_text())["modes"]["event"]


def main():
    rows = []
    for name, profile, h, runs, scale, band, what in SETTINGS:
        ev = run(name, profile, h, runs, scale, band)
        ref = json.loads((SPREAD / REFERENCE[profile, h] / "spread.json").read_text())
        time = ref["modes"]["time"]["channels"]
        ratio = [ev["channels"][c]["max_abs_after"]["median"] / time[c]["max_abs_after"]["median"] for c in CHANNELS]
        tx = [ev["channels"][c]["transmissions"]["max"] for c in CHANNELS]
        change = ", ".join([f"s2_{i} x {k:g}" for i, k in scale.items()]
                           + [f"band_share_{i} {k:g}" for i, k in band.items()]) or "none"
        mark = lambda ok: "yes" if ok else "no"  # noqa: E731
        rows.append(f"| {profile} | {STEP_NAME[h]} | {what}: {change} | {ev['finished']}/{runs} | "
                    + " | ".join(f"{r:.2f}" for r in ratio) + " | " + ", ".join(f"{t:.0f}" for t in tx)
                    + f" | {mark(max(ratio) <= 1.2)} | {mark(all(t <= m for t, m in zip(tx, TABLE2)))} |")
    s2 = {p: ", ".join(format(profiles.load(p)["s2_%d" % i], "g") for i in range(1, 7)) for p in EPS}
    head = ("# Event/time error ratios with scaled thresholds (flight profile on paper_x, x500 profile)\n\n"
            "Written by attribution.py. Ratio: the event-triggered median of max |v1| over [12, 20] s over "
            "the time-triggered median of docs/evidence/spread/ (flight_eps1e-3_<h>/, eta0 perturbed by 1e-3; "
            f"x500/, by 1e-9; seed 0). s2 of flight.ssv: {s2['flight']}; of x500.ssv: {s2['x500']}. "
            "Transmissions: the most in any run (Table 2: 712, 1636, 367, 271, 246, 260).\n\n"
            "| profile | h | changed | finished | phi | theta | psi | z | x | y | transmissions, most "
            "| all within 20 % | within Table 2 |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    (HERE / "summary.md").write_text(head + "\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
