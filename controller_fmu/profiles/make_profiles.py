"""Write paper.ssv (every controller FMU parameter at its default), flight.ssv (FLIGHT below,
with the reason of each value), x500.ssv (_x500 below) and x500_exact.ssv (X500_EXACT). Run:
python -m controller_fmu.profiles.make_profiles"""
from __future__ import annotations

from pathlib import Path

from controller_fmu.adapter import PARAMETER_DOCS
from controller_fmu.parameters import ControllerParameters
from fmu_common import ssv
from fmu_common.tables import parameter_vars

HERE = Path(__file__).resolve().parent
LOG = "docs/evidence/flight/DESIGN.md"


def _vec(name: str, values, why: str) -> dict:
    return {f"{name}_{i}": (float(v), why) for i, v in enumerate(values, start=1)}


# The flight profile for paper_x: value and reason (numbers measured in docs/evidence/flight/DESIGN.md)
FLIGHT: dict = {
    "attitude_reference": ("split", f"phi_d, theta_d from the law beta, tau_T from the held u_a: on the rotor vehicle the attitude references stay inside the controller and only tau_T and the torques are sent, so z, x, y events gate the thrust alone; with 'transmitted' each x transmission stepped theta_d, and pitch at 1 ms stayed 1.18-1.22 times its time-triggered error whatever pitch's own band (in-process, 20 runs at 1e-3; twelfth round); with the split and the roll/pitch bands below 1.09, 1.12 at 1 ms (#45); through the FMUs every channel's event/time ratio within 1.13 at 1, 5 and 10 ms (10 runs at 1e-9 and 20 at 1e-3, docs/FLIGHT.md); {LOG}"),
    "beta_form": ("linear", f"eq. (15)'s tanh form has the sign of -zeta2, so the bias estimate cannot act on u; {LOG}"),
    "f_max": (8.55, "paper_x rotor limit, PX4 x500 motorConstant x maxRotVelocity^2 (docs/FLIGHT.md)"),
    "k_m": (0.016, "paper_x yaw moment constant, PX4 x500 momentConstant (docs/FLIGHT.md)"),
    "rotor_layout": ("x", "paper_x layout (docs/FLIGHT.md)"),
    "aw_gain": (1.0, f"full anti-windup through z2: the compensated error excludes what the rotors cannot give; {LOG}"),
    "wn_d": (10.0, f"attitude reference filter well inside the 5 ms Nyquist band and above the position loop; its delay (about 2/wn_d) is what dob_lead predicts over; {LOG}"),
    "rate_d": (2.0, f"tilt-rate limit that the roll/pitch authority (about 2 rad/s^2 with the fault) can follow; {LOG}"),
    "t_ramp": (8.0, f"yaw authority 0.13 rad/s^2 (faulted): a pi/4 yaw step needs about 5 s, so blend over 8 s; {LOG}"),
    "Gamma_max": (1.0, f"bounded fuzzy gain: the fuzzy term stays a small share of the attitude law; {LOG}"),
    "tilt_max": (0.5235987755982988, "30 deg: the x, y authority of docs/FLIGHT.md is m g tan(30 deg)"),
    **_vec("R", [0.04] * 6, f"filter (4) poles near sqrt(L1)/R = 71 rad/s, resolved by a 5 ms RK4 step; {LOG}"),
    **_vec("p1", [5.2, 5.2, 1, 3, 1.5, 1.2], f"outer gains: attitude within the faulted roll/pitch authority (the observer takes the disturbances, so 0.65 of the former 8), z stiffer (3) against the onset of the position biases, x 1.5; {LOG}"),
    **_vec("p2", [7.8, 7.8, 2, 3, 2.5, 2.5], f"inner gains (attitude 0.65 of the former 12); x, y p2 = 4 made the position/attitude cascade oscillate at about 1 Hz; {LOG}"),
    **_vec("q1", [0.0] * 6, f"fractional-power terms off: sig(.)^(3/5) has unbounded slope at 0 and made a 5 ms hold chatter (mixer saturated 25 % with no fault but the rotor loss, 0.3 % without); {LOG}"),
    **_vec("q2", [0.0] * 6, f"as q1; {LOG}"),
    **_vec("r1", [0.0] * 6, f"as q1 (compensation's fractional terms); {LOG}"),
    **_vec("r2", [0.0] * 6, f"as r1; {LOG}"),
    **_vec("k1", [10, 10, 2, 5, 5, 5], f"bias-estimate gain: Lambda_hat acts on u through the linear form (integral action); on z, x, y 5, the observer takes most of the bias; {LOG}"),
    **_vec("l1", [0.01] * 6, f"almost no leakage, so the bias estimate needs no standing error; {LOG}"),
    **_vec("mu", [0.1, 0.1, 0.5, 0.05, 0.05, 0.05], f"small relative thresholds on roll, pitch (0.1: the (1 + mu) of eq. (15) inflates the whole law, feed-forward included) and position (with 0.5 the held position forces step phi_d/theta_d, the roll/pitch demand saturates and the vehicle loses height); {LOG}"),
    "mu_base": ("feedback", f"the relative threshold counts the held input less the observer's feed-forward (the loss of effectiveness and the biases), the share that (1 + mu) inflates: mixer saturated 2.2 % instead of 3.3 % at 5 ms, z error at 10 ms within 6 % of time-triggered instead of 44 % (#41); {LOG}"),
    **_vec("u_switch", [0, 0, 0, 0.2, 0.2, 0.2], f"switching threshold on z, x, y: the band's relative share and eq. (15)'s inflation count at most 0.2 N (the feedback share's 95th percentile over 2-10 s is 0.2-0.55 N, its peak at the bias onsets 4-12 N): with mu 0.2 to 0.5 on every channel the onsets' transients no longer widen the band or the law (position 0.16-1.25 m -> at most 0.041 m, #43); 0.2 / 0.5 / 1.0 converged 15 / 13 / 8 of the 15 mu cases (with 0.3, #43); with the hold and thresholds of #44, 0.3 left mu 0.5 at 10 ms 0.053-0.085 m off (z, at 12 s: the tail of the bias onsets' transient) and 0.2 converges in 44 of the 45 mu cases at 1, 5 and 10 ms (in-process, one run each; 0.15: 45, but y 263 > 260 transmissions at 1 ms) (#44); {LOG}"),
    **_vec("band_share", [0.3, 0.3, 1, 1, 1, 1], f"roll, pitch: the trigger's relative band uses 0.3 of mu (the law's inflation keeps 1 + mu): with the split attitude reference roll and pitch transmitted 292 and 370 times at 1 ms and their own band set their error (1.33 and 1.27 times time-triggered); 0.3 with half the thresholds below: 1.09 and 1.12, at most 630 and 823 transmissions (in-process, 20 runs at 1e-3, #45); {LOG}"),
    **_vec("s2", [0.09, 0.025, 0.00175, 0.1, 0.054, 0.1], f"absolute trigger thresholds scaled to each channel's authority; roll and pitch half of #44's (0.18, 0.05) with the split attitude reference and band_share 0.3 above (#45); yaw, z, x, y as #44, lowered to 0.35, 0.5, 0.45, 0.5 of flight profile 43's (0.3, 0.1, 0.005, 0.2, 0.12, 0.2) with the first-order hold on z, x, y paying for them: over 20 runs through the FMUs (eta0 perturbed by 1e-3) every channel's event/time error ratio within 1.20 at 5 and 10 ms and at 1 ms all but pitch (1.27; 43: roll, pitch, yaw, x at 1 ms and yaw at 5 ms over 1.20), at most 603, 1310, 194, 214, 222, 257 transmissions (1 ms); in-process, roll 0.6, not 0.5: 0.5 gave up to 692 roll transmissions at 1 ms (Table 2: 712); yaw 0.35: 0.25 and 0.2 left its 1 ms ratio at 1.17 (#44); {LOG}"),
    **_vec("hold_slope", [0, 0, 0, 0.5, 0.55, 0.5], f"first-order hold at half slope on z, x, y: between events their input extrapolates half the secant of its last two transmitted values, so the lower thresholds above cost z, x, y at most 214, 222, 257 transmissions at 1 ms (20 runs) instead of 343, 431, 468 with the zero-order hold; slope 1 (or 0.7 on x) put pitch at 1 ms to 1.37 (1.23) and roll over Table 2, 0.3 left x, y over it; x 0.55: 0.5 with x's threshold gave x 259 > 246 at 1 ms; roll, pitch, yaw keep the zero-order hold: there the hold took yaw at 1 ms to 3.1 times its time-triggered error (tenth round, #44); {LOG}"),
    **_vec("s1", [0.66, 0.22, 0.012, 0.45, 0.264, 0.44], f"2.2 times flight profile 43's s2 (3.7 to 6.9 times the s2 above), so s1 > s2/(1 - mu) (eq. 15) holds for every mu up to 0.5 (the robustness campaign's range); {LOG}"),
    **_vec("dob_wn", [20, 20, 5, 10, 12, 12], f"disturbance observer bandwidths: attitude 20 rad/s, yaw 5 (its authority is 0.13 rad/s^2), z 10, x, y 12 (the y bias is at 2 rad/s); {LOG}"),
    **_vec("dob_lead", [0, 0, 0, 0, 0.25, 0.25], f"x, y: predict the estimate over the tilt path's delay (the phi_d/theta_d filter, 2/wn_d = 0.2 s, and the attitude loop); {LOG}"),
    "dob_tau": (0.02, f"paper_x motor lag (docs/FLIGHT.md): without it in the observer's model the rotors' lag read as a disturbance and roll/pitch went into a 4 Hz limit cycle after the bias onsets; {LOG}"),
    "thrust_keep": (0.6, f"the saturation keeps at least 60 % of the collective when roll/pitch needs room (0: roll/pitch first cut it to 70 % and z dropped at the bias onsets; 0.8 and more left roll/pitch too little); {LOG}"),
}


LOG_X500 = "docs/evidence/flight/DESIGN_x500.md"
X500_VEHICLE = "plant_fmu/vehicles/x500.ssv"


def _x500() -> dict:
    """The x500 profile: flight.ssv's mechanisms, the controller's model values from x500.ssv, and
    the gains that differ for the x500's authority (roll/pitch about 52 rad/s^2, yaw about
    2.6 rad/s^2 with the rotors at 0.8, against 2 and 0.13 on paper_x); X500_GAINS below."""
    from plant_fmu import vehicles
    v = vehicles.load("x500")
    model = {k: (float(v[k]), f"x500 model value: {k} of {X500_VEHICLE}") for k in ("m", "Ix", "Iy", "Iz", "a", "f_max", "k_m")}
    model["rotor_layout"] = (v["layout"], f"x500 model value: layout of {X500_VEHICLE}")
    keep = {k: (val, f"as flight.ssv: {why}") for k, (val, why) in FLIGHT.items()}
    return {**keep, **model, **X500_GAINS}


# The gains of the x500 profile that differ from flight.ssv (numbers measured in DESIGN_x500.md)
X500_GAINS: dict = {
    **_vec("k1", [0.0125, 0.0125, 0.0042, 5, 5, 5], f"bias-estimate gain: g Lambda_hat' = k1 g^2 zeta2, so flight.ssv's k1 times (g_paper_x / g_x500)^2 keeps the integral action in rad/s^2 (roll 10 x (0.364/10.3)^2, yaw 2 x (1.04/22.7)^2; z, x, y: m nearly equal); unscaled, yaw and z were lost (#1); {LOG_X500}"),
    **_vec("p1", [8, 8, 1, 3, 1.5, 1.2], f"outer gains: roll/pitch 8 (flight 5.2): the x500 has 52 rad/s^2 of roll/pitch authority, so a stiffer attitude loop fits, and the held roll command's error then tilts the vehicle less (y 0.073 -> 0.055 m at 10 ms, #2 -> #4); psi, z, x, y as flight.ssv; {LOG_X500}"),
    **_vec("p2", [12, 12, 2, 3, 2.5, 2.5], f"inner gains: roll/pitch 12 (flight 7.8), with p1 (#4); {LOG_X500}"),
    "wn_d": (15.0, f"attitude reference filter 15 rad/s (flight 10): the faster attitude loop follows it, and x, y see 2/wn_d = 0.13 s less delay (y 0.055 -> 0.034 m at 10 ms, #5); {LOG_X500}"),
    **_vec("dob_lead", [0, 0, 0, 0, 0.18, 0.18], f"x, y: prediction over the tilt path's delay, 2/wn_d = 0.13 s plus the attitude loop (flight 0.25 with wn_d 10); {LOG_X500}"),
    **_vec("s2", [0.075, 0.025, 0.00125, 0.2, 0.12, 0.22], f"absolute trigger thresholds: roll, pitch, yaw a quarter of flight profile 43's (the x500's inertias are 23 to 28 times smaller, so the same torque error is a larger attitude error: roll 0.015 -> 0.007 rad event-triggered at 5 ms, #8); y 0.22 (0.18 gave 267 > 260 transmissions at 1 ms in one of 10 runs, #8); {LOG_X500}"),
    **_vec("s1", [0.66, 0.22, 0.012, 0.45, 0.264, 0.484], f"2.2 s2 or more, so s1 > s2/(1 - mu) (eq. 15) holds for every mu up to 0.5; {LOG_X500}"),
    **_vec("dob_ff_wn", [0, 0, 0, 50, 50, 50], f"z, x, y: the fed-forward (2/wo + dob_lead) d_hat' term takes the observer's innovation through a 50 rad/s low-pass; it passes the measured velocity's noise times 2 wo + dob_lead wo^2 (50 on x), so with 0.5 mm/s of white velocity noise x transmitted 854 times (Table 2: 246), with the low-pass 188 (medians of 10 seeds, without noise_k); without noise the errors moved by at most 0.003 m (docs/evidence/noise/); {LOG_X500}"),
    **_vec("noise_k", [4, 4, 4, 8, 8, 8], f"noise-aware trigger: the absolute threshold is at least 4 (attitude) or 8 (z, x, y) times the sd of the noise in beta, estimated online; with 1 mrad / 1 mm / 5 mrad/s / 5 mm/s of white measurement noise (L3) every channel's median over 10 seeds is under Table 2 with the errors within the targets, where without it x transmitted 1724 times (Table 2: 246); 10 and 20 take y to 0.061 m at L3; without noise the nominal 5 ms run is unchanged bit for bit (#10, docs/evidence/noise/); {LOG_X500}"),
    **_vec("hold_slope", [1] * 6, f"first-order hold: between events the input extrapolates the secant of its last two transmitted values, so a drifting law is sent again later for the same band; without noise (10 runs at 5 ms, 1e-9, in-process) every channel's error went down (roll 0.0075 -> 0.0057 rad, z 0.0050 -> 0.0036 m, y 0.0347 -> 0.0292 m, medians) with transmissions 396, 503, 93, 82, 83, 89 instead of 333, 615, 192, 91, 192, 193; with white noise up to L3 (10 seeds) every channel's largest count is under Table 2 (#11, docs/evidence/noise/); {LOG_X500}"),
    "attitude_reference": ("transmitted", f"as flight.ssv before #45 (x500.ssv was designed and measured with it; the split of flight.ssv is not tried on the x500); {LOG_X500}"),
    **_vec("band_share", [1] * 6, f"the whole mu: flight.ssv's 0.3 on roll and pitch goes with its split attitude reference (#45), not tried on the x500; {LOG_X500}"),
    **_vec("u_switch", [0] * 6, f"off: every mu case converges on the x500 without it, and with flight profile 43's 0.3 on z, x, y one run per step changed the position error by at most 0.002 m (#8b); {LOG_X500}"),
}


# x500_exact: x500.ssv with the trigger thresholds its first-order hold frees, for exact (or nearly
# exact) measurements. Without noise every channel's event-triggered error is within 20 % of the
# time-triggered run's at 1, 5 and 10 ms; with measurement noise it tolerates less than x500.ssv
# (DESIGN_x500.md #12; docs/FLIGHT.md, "x500_exact")
X500_EXACT: dict = {
    **_vec("s2", [0.02625, 0.0125, 0.000625, 0.1, 0.06, 0.11], f"absolute trigger thresholds: half of x500.ssv's (roll 0.35 of it): without noise (10 runs at 1, 5 and 10 ms, 1e-9, in-process) every channel's event-triggered error is within 1.17 of the time-triggered run's (x500.ssv: up to 1.67, roll at 1 ms), with at most 595, 574, 141, 100, 96, 124 transmissions; y's too, because each y transmission steps phi_d (with x500.ssv's z and y thresholds roll stayed at 1.33) (#12); {LOG_X500}"),
    **_vec("band_share", [1, 1, 0.25, 1, 1, 1], f"yaw: the relative band uses a quarter of mu_3 = 0.5 (the law's inflation keeps 0.5): yaw's error ratio 1.27 -> 1.10 at every step, with 134-141 transmissions (Table 2: 367) (#12); {LOG_X500}"),
    **_vec("noise_k", [5, 3, 4, 8, 12, 10], f"noise-aware trigger for these thresholds: with 1e-4 to 1e-3 rad / m and 5e-4 to 5e-3 rad/s / m/s of white measurement noise (L1 to L3, 10 seeds at 5 ms) every channel's largest count is under Table 2, where x500.ssv's 4, 4, 4, 8, 8, 8 let roll (L2), x (L1) and y (L2) go over; pitch 3, not 4: 4 lifted its band without noise at 5 ms; without noise the runs at 1 and 5 ms are the ones with noise_k off, bit for bit (#12, docs/evidence/noise/); {LOG_X500}"),
}


def write_paper(path: Path = HERE / "paper.ssv") -> None:
    values, sources = {}, {}
    for v in parameter_vars(ControllerParameters(), PARAMETER_DOCS):
        values[v.name] = v.start
        sources[v.name] = "default of controller_fmu/parameters.py (the paper's Sect. 5 gains; open choices there)"
    ssv.write(path, values, name="paper", sources=sources,
              description="the paper profile: every controller parameter at its default")


def write_flight(flight: dict = FLIGHT, path: Path = HERE / "flight.ssv") -> None:
    ssv.write(path, {k: v for k, (v, _) in flight.items()}, name="flight",
              sources={k: why for k, (_, why) in flight.items()},
              description="the flight profile for the physical vehicle paper_x (issue 8); values not listed keep the paper profile's")


def write_x500(path: Path = HERE / "x500.ssv") -> None:
    x500 = _x500()
    ssv.write(path, {k: v for k, (v, _) in x500.items()}, name="x500",
              sources={k: why for k, (_, why) in x500.items()},
              description="the x500 profile for the PX4 x500 (plant_fmu/vehicles/x500.ssv, issue 8); values not listed keep the paper profile's")


def write_x500_exact(path: Path = HERE / "x500_exact.ssv") -> None:
    x500 = {**_x500(), **X500_EXACT}
    ssv.write(path, {k: v for k, (v, _) in x500.items()}, name="x500_exact",
              sources={k: why for k, (_, why) in x500.items()},
              description="the x500_exact profile: x500.ssv with lower trigger thresholds, for exact measurements (issue 8); values not listed keep the paper profile's")


if __name__ == "__main__":
    write_paper()
    write_flight()
    write_x500()
    write_x500_exact()
