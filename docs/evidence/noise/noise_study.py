"""The flight and x500 profiles with measurement noise (docs/FLIGHT.md, "Measurement noise").

The paper, and every other number in docs/FLIGHT.md, assumes exact measurements. Here the
controller measures eta + n and eta_dot + n (the plant's measured outputs, plant_fmu/sensors.py): zero-mean Gaussian,
one sequence per signal and seed, white (a new draw every 5 ms sample) or first-order
Gauss-Markov (correlation time tc). The two cores run in-process (orchestration/study/inprocess.py,
the master's Gauss-Seidel order, no FMI layer), the physical scenario of each profile at 5 ms,
both trigger modes, 10 seeds per setting; x500.ssv as shipped, without its noise-aware trigger
(noise_k), without that and its dob_ff_wn (the low-pass on the observer's innovation), with
the zero-order hold instead of its first-order hold (hold_slope), and with larger noise_k; x500_exact.ssv (x500.ssv with
lower trigger thresholds) as shipped and with some of the same variants; flight.ssv as shipped, with the x500's dob_ff_wn and with noise_k. Errors are true (plant state against eta_d), not what
the controller measured. Run from the repository root (about 6 min on one core):

    python docs/evidence/noise/noise_study.py

It writes summary.md next to this file.
"""
from pathlib import Path

import numpy as np

from controller_fmu import profiles as controller_profiles
from orchestration.study.inprocess import error_after, run_inprocess
from orchestration.study.profiles import scenario
from orchestration.study.results import markdown_table
from plant_fmu.sensors import noise_parameters

HERE = Path(__file__).resolve().parent
CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
TABLE2 = (712, 1636, 367, 271, 246, 260)  # the paper's event-triggered transmissions over 20 s
SEEDS = range(10)
T_SETTLE, T_SAT = 12.0, 2.0  # s: errors after 12 s, mixer saturation after 2 s (issue 8's targets)

# (name, angle [rad], position [m], angular rate [rad/s], velocity [m/s], tc [s])
LEVELS = [
    ("none", 0, 0, 0, 0, 0.0),
    ("L1 white", 1e-4, 1e-4, 5e-4, 5e-4, 0.0),
    ("L2 white", 3e-4, 3e-4, 1e-3, 1e-3, 0.0),
    ("L3 white", 1e-3, 1e-3, 5e-3, 5e-3, 0.0),
    ("L2, tc 0.02 s", 3e-4, 3e-4, 1e-3, 1e-3, 0.02),
    ("L3, tc 0.02 s", 1e-3, 1e-3, 5e-3, 5e-3, 0.02),
]
# which measured signal's noise does it, at L3 (white), flight profile
SOURCES = [
    ("L3 on the angles only", 1e-3, 0, 0, 0, 0.0),
    ("L3 on the positions only", 0, 1e-3, 0, 0, 0.0),
    ("L3 on the angular rates only", 0, 0, 5e-3, 0, 0.0),
    ("L3 on the velocities only", 0, 0, 0, 5e-3, 0.0),
]


FF_OFF = {f"dob_ff_wn_{i}": 0.0 for i in range(1, 7)}  # the observer's innovation as measured
FF_ZXY = {f"dob_ff_wn_{i}": 50.0 for i in (4, 5, 6)}  # x500.ssv's low-pass on z, x, y
NK_OFF = {f"noise_k_{i}": 0.0 for i in range(1, 7)}  # the noise-aware trigger off
NK_X500 = {**{f"noise_k_{i}": 4.0 for i in (1, 2, 3)}, **{f"noise_k_{i}": 8.0 for i in (4, 5, 6)}}  # x500.ssv's
NK_ATT = {f"noise_k_{i}": 4.0 for i in (1, 2, 3)}  # on roll, pitch, yaw only
NK_COLOURED = {**{f"noise_k_{i}": 10.0 for i in (1, 2, 3)}, **{f"noise_k_{i}": 20.0 for i in (4, 5, 6)}}
ZOH = {f"hold_slope_{i}": 0.0 for i in range(1, 7)}  # the zero-order hold (x500.ssv has the first-order one)
NK_EXACT_COLOURED = {k: 2.5 * v for k, v in controller_profiles.load("x500_exact").items() if k.startswith("noise_k_")}


def one(profile, trigger, level, seed, controller):
    _, ang, pos, rate, vel, tc = level
    r = run_inprocess(scenario(profile, controller={**controller, "trigger": trigger},
                               plant=noise_parameters(ang, pos, rate, vel, tc=tc, seed=seed)))
    t = r["time"]
    return (error_after(r, T_SETTLE), r["n_tx"], 100 * r["saturated"][t >= T_SAT].mean(),
            float(np.abs(r["error"]).max()))


def med(x, fmt):
    x = np.asarray(x)
    return f"{fmt.format(np.median(x))} [{fmt.format(x.min())}, {fmt.format(x.max())}]"


def rows(profile, levels, controller):
    out = []
    for level in levels:
        for trigger in ("event", "time"):
            runs = [one(profile, trigger, level, s, controller) for s in (SEEDS if level[1:5] != (0, 0, 0, 0) else (0,))]
            err = np.array([r[0] for r in runs]); tx = np.array([r[1] for r in runs])
            row = {"noise": level[0], "trigger": trigger, "runs": len(runs),
                   "saturated": med([r[2] for r in runs], "{:.1f}") + " %",
                   "worst": "{:.2f}".format(max(r[3] for r in runs))}
            for i, c in enumerate(CHANNELS):
                row[c] = med(err[:, i], "{:.4f}")
                row[f"n_{c}"] = med(tx[:, i], "{:.0f}") if trigger == "event" else "every step"
            out.append(row)
    return out


def main():
    err_cols = [("noise", "noise"), ("trigger", "trigger"), ("runs", "runs")] + [(c, c) for c in CHANNELS] + [
        ("saturated", "mixer saturated after 2 s"), ("worst", "largest |error| over the run")]
    tx_cols = [("noise", "noise")] + [(f"n_{c}", f"{c} (Table 2: {n})") for c, n in zip(CHANNELS, TABLE2)]
    parts = ["# Measurement noise: results of noise_study.py", "",
             "Largest true |error| after 12 s (rad; m), median [min, max] over the seeds; h = 5 ms, 20 s, the "
             "physical scenario of each profile. Noise levels (angle rad, position m, angular rate rad/s, "
             "velocity m/s): L1 1e-4, 1e-4, 5e-4, 5e-4; L2 3e-4, 3e-4, 1e-3, 1e-3; L3 1e-3, 1e-3, 5e-3, 5e-3.", ""]
    for profile, title, levels, ctrl in (
            ("flight", "flight.ssv on paper_x", LEVELS + SOURCES, {}),
            ("flight", "flight.ssv on paper_x with the x500's dob_ff_wn (50 rad/s on z, x, y; not shipped)", LEVELS[:4], FF_ZXY),
            ("flight", "flight.ssv on paper_x with the x500's noise-aware trigger (noise_k 4 on the attitude, 8 on z, x, y; not shipped)", LEVELS[:4], NK_X500),
            ("flight", "flight.ssv on paper_x with the noise-aware trigger on roll, pitch, yaw only (noise_k 4; not shipped)", LEVELS[:4], NK_ATT),
            ("x500", "x500.ssv on the x500 (dob_ff_wn 50 rad/s on z, x, y; noise_k 4 on the attitude, 8 on z, x, y; hold_slope 1)", LEVELS, {}),
            ("x500", "x500.ssv on the x500 with the zero-order hold (hold_slope 0, as before it)", LEVELS, ZOH),
            ("x500", "x500.ssv on the x500 without the noise-aware trigger (noise_k 0; hold_slope 1)", LEVELS, NK_OFF),
            ("x500", "x500.ssv on the x500 without dob_ff_wn and the noise-aware trigger (hold_slope 1)", LEVELS, {**FF_OFF, **NK_OFF}),
            ("x500", "x500.ssv on the x500 with noise_k 10 on the attitude, 20 on z, x, y (for coloured noise; not shipped)", LEVELS, NK_COLOURED),
            ("x500_exact", "x500_exact.ssv on the x500 (x500.ssv with s2 halved, roll's x 0.35, band_share_3 0.25, noise_k 5, 3, 4, 8, 12, 10)", LEVELS, {}),
            ("x500_exact", "x500_exact.ssv on the x500 with the zero-order hold (hold_slope 0)", LEVELS[:1] + LEVELS[3:4], ZOH),
            ("x500_exact", "x500_exact.ssv on the x500 without the noise-aware trigger (noise_k 0)", LEVELS[1:4], NK_OFF),
            ("x500_exact", "x500_exact.ssv on the x500 with noise_k x 2.5 (for coloured noise; not shipped)", LEVELS[3:], NK_EXACT_COLOURED)):
        rs = rows(profile, levels, ctrl)
        parts += [f"## {title}", "", "Errors:", "", markdown_table(rs, err_cols), "",
                  "Event-triggered transmissions over 20 s, median [min, max]:", "",
                  markdown_table([r for r in rs if r["trigger"] == "event"], tx_cols), ""]
        print(f"{title} done", flush=True)
    (HERE / "summary.md").write_text("\n".join(parts))


if __name__ == "__main__":
    main()
