"""Can the vehicle follow the reference at all? A necessary condition on the rotor thrusts.

For a plant parameter set (vehicle, rotor faults, per-channel faults, biases, disturbances), this
computes along the scenario's time grid the wrench the vehicle must produce to stay exactly on
the Sect. 5 reference (controller_fmu.reference) against the biases and disturbances, through the
plant's own equations (plant_fmu.kernels: eq. (3) for thrust and tilt, eq. (2) for the moments),
maps it to rotor thrusts with the plant's own wrench map (kernels.rotor_wrench; with four rotors
the map is square, so the thrusts are unique), and checks that each fits in what rotor j can
produce, [clip(b_r_j), clip(rho_r_j f_max + b_r_j)] (kernels.rotor_thrusts).

**Necessary, not sufficient.** The demand here is that of exact tracking with perfect knowledge:
no start-up transient (the 1 m initial offsets), no estimation lag, no margin for feedback. A
controller needs more than this; if the check fails, no controller can hold the reference at
those instants, and where it fails for long (a standing yaw moment, a thrust below the weight)
the error grows whatever the gains. If it passes, nothing is promised.

Where it does not fit, the channel is named in the mixer's priority order (plant_fmu/README.md,
"Rotors"): "thrust" when the collective with zero roll/pitch moment does not fit, "roll/pitch"
when the collective with the roll/pitch moment does not fit for any yaw moment, else "yaw". The
shortfall is in the channel's units (thrust N, roll/pitch N m, yaw N m) and in rotor thrust (N).

The forced-error bounds (Feasibility.least_error) assume the other channels held on their
demands: giving up roll/pitch to make yaw (or the collective to make roll) is not counted.

The roll/pitch moments include the tilt accelerations phi_d'', theta_d'' of the force direction
(the circle, the disturbances and the sinusoidal biases move it; the x, y biases' 2 rad/s ask
about 1.3 N in tau_phi units of paper_x). They are taken with one-sided differences that never
step over a fault onset: a bias that starts with a step would ask an infinite moment for an
instant, a transient no vehicle follows exactly, not a standing demand.
"""
from __future__ import annotations

import json
import logging
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Iterator, Mapping, Optional

import numpy as np

from controller_fmu.reference import paper_reference
from fmu_common.accel import python_function
from fmu_common.tables import replace_flat
from plant_fmu import kernels as K
from plant_fmu.parameters import N_ROTORS, PlantParameters

log = logging.getLogger(__name__)

_bias = python_function(K.bias)
_disturbance = python_function(K.disturbance)
_rho_at = python_function(K.rho_at)
_rotor_wrench = python_function(K.rotor_wrench)

CHANNELS = ("thrust", "roll/pitch", "yaw")
UNITS = {"thrust": "N", "roll/pitch": "N m", "yaw": "N m"}
_DT = 1e-3  # s, step of the one-sided differences for phi_d'', theta_d''
_BISECT = 40  # halvings for the roll/pitch and thrust shortfalls (2^-40 of the range)


@dataclass
class Feasibility:
    """Outcome along the grid t (s). demand: (N, 4) wrench (tau_T [N], tau_phi [N], tau_theta [N],
    tau_psi [N m]) in the plant's input units; f: (N, 4) rotor thrusts it needs [N]; lo, hi:
    (N, 4) what each rotor can produce [N]; slack: (N,) min_j distance of f_j inside [lo_j, hi_j]
    [N], negative where it does not fit; channel: (N,) '' or the channel that does not fit;
    shortfall: (N,) in that channel's units, signed by its direction (0 where it fits)."""

    t: np.ndarray
    demand: np.ndarray
    f: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    slack: np.ndarray
    channel: np.ndarray
    shortfall: np.ndarray
    t_from: float = 0.0
    notes: list = field(default_factory=list)
    inertia: dict = field(default_factory=dict)  # per channel, for least_error (kg; kg m^2; roll, pitch: I/a)
    axis_short: Optional[np.ndarray] = None  # (N, 2) signed shortfall of tau_phi, tau_theta alone [N]

    def least_error(self) -> dict:
        """Per channel, a lower bound on the largest tracking error [m for thrust, along the
        collective; rad otherwise] that the shortfall forces, at or after t_from, while the other
        channels are held on their demands (_run_bound). Thrust and yaw: from their shortfall in
        the mixer's priority order. Roll/pitch: per axis, from what that axis's moment can reach
        at the demanded collective with the other two moments left free (a relaxation, so still
        a bound); the larger of roll and pitch. 0 where the channel always fits."""
        sel = (self.slack < 0.0) & (self.t >= self.t_from)
        out = {}
        for ch in ("thrust", "yaw"):
            out[ch] = _run_bound(self.t, np.where(sel & (self.channel == ch), self.shortfall, 0.0), self.inertia[ch])
        keep = self.t >= self.t_from
        out["roll/pitch"] = max(_run_bound(self.t, np.where(keep, self.axis_short[:, k], 0.0), self.inertia[ax])
                                for k, ax in enumerate(("roll", "pitch")))
        return out

    @property
    def feasible(self) -> bool:
        return bool(np.all(self.slack[self.t >= self.t_from] >= 0.0))

    def first(self) -> Optional[dict]:
        """The first instant (at or after t_from) that does not fit, with the largest shortfall
        of its channel over the run, or None."""
        bad = np.flatnonzero((self.slack < 0.0) & (self.t >= self.t_from))
        if bad.size == 0:
            return None
        k = int(bad[0])
        ch = str(self.channel[k])
        same = bad[self.channel[bad] == ch]
        worst = int(same[np.argmax(np.abs(self.shortfall[same]))])
        return {"t": float(self.t[k]), "channel": ch, "shortfall": float(abs(self.shortfall[k])),
                "worst_t": float(self.t[worst]), "worst_shortfall": float(abs(self.shortfall[worst])),
                "unit": UNITS[ch], "rotor_shortfall": float(-self.slack[bad].min()),
                "fraction": float(bad.size / np.count_nonzero(self.t >= self.t_from))}

    def summary(self) -> str:
        """One line: 'feasible (...)' or 'infeasible: <channel> from t = ... s ...'."""
        sel = self.t >= self.t_from
        if self.feasible:
            k = int(np.argmin(np.where(sel, self.slack, np.inf)))
            return (f"feasible: least rotor slack {self.slack[k]:.3f} N at t = {self.t[k]:.3f} s "
                    f"(necessary condition only)")
        d = self.first()
        return (f"infeasible: {d['channel']} from t = {d['t']:.3f} s, short by {d['shortfall']:.4g} {d['unit']} "
                f"(at most {d['worst_shortfall']:.4g} {d['unit']} at t = {d['worst_t']:.3f} s; "
                f"{100 * d['fraction']:.0f} % of the instants; a rotor {d['rotor_shortfall']:.3f} N out of range; "
                f"forced {d['channel']} error >= {self.least_error()[d['channel']]:.3g} "
                f"{'m' if d['channel'] == 'thrust' else 'rad'})")


def _run_bound(t: np.ndarray, short: np.ndarray, inertia: float) -> float:
    """Largest lower bound on max |e| over the runs of instants with short != 0 of one sign:
    e'' <= -sigma there, sigma = |short| / inertia, so e + G is concave (G'' = sigma, G = G' = 0
    at the run's start) and, with t_m the run's middle, max |e| >= ((G(t_0) + G(t_1))/2 - G(t_m))/2
    (sigma D^2/16 for a constant sigma over a run of length D)."""
    best, k, n = 0.0, 0, len(t)
    sgn = np.sign(short)
    while k < n:
        if sgn[k] == 0:
            k += 1
            continue
        j = k
        while j + 1 < n and sgn[j + 1] == sgn[k]:
            j += 1
        if j - k >= 2:
            tt = t[k:j + 1] - t[k]
            sigma = np.abs(short[k:j + 1]) / inertia
            G1 = np.concatenate([[0.0], np.cumsum(0.5 * (sigma[1:] + sigma[:-1]) * np.diff(tt))])
            G = np.concatenate([[0.0], np.cumsum(0.5 * (G1[1:] + G1[:-1]) * np.diff(tt))])
            best = max(best, 0.5 * (0.5 * (G[0] + G[-1]) - np.interp(0.5 * tt[-1], tt, G)))
        k = j + 1
    return float(best)


def plant_parameters(start_values: Mapping[str, object]) -> PlantParameters:
    """PlantParameters from FMU start values by flat name (a campaign case's plant dict); the
    solver settings (n_sub) do not matter here."""
    return replace_flat(PlantParameters(), dict(start_values))


def _required_force(p: PlantParameters, P: list, t: float) -> tuple[float, float, float]:
    """Force (F_x, F_y, F_z) [N] the rotors' collective must point along, in the world frame,
    for the reference's acceleration at t against the biases and disturbances of eq. (3):
    m a_i = rho_i(t) u_i + b_i(t) + m d_i(t), u_4 = T c(phi) c(theta) - m g."""
    w = math.pi / 9.0  # controller_fmu.reference.OMEGA
    (_, _, xr, yr), _ = paper_reference(t)
    acc = (0.0, -w * w * xr, -w * w * yr)  # z_d = t/8: no acceleration
    u = [(p.m * (acc[k] - _disturbance(P, 3 + k, t)) - _bias(P, 3 + k, t)) / _rho_at(P, 3 + k, t)
         for k in range(3)]
    return u[1], u[2], u[0] + p.m * p.g


def _attitude(F) -> tuple[float, float, float]:
    """(T, phi, theta) with psi = psi_d = 0: F = T (c phi s theta, -s phi, c phi c theta) (eq. 3)."""
    T = math.sqrt(F[0] ** 2 + F[1] ** 2 + F[2] ** 2)
    return T, math.asin(max(-1.0, min(1.0, -F[1] / T))) if T > 0 else 0.0, math.atan2(F[0], F[2])


def _onsets(p: PlantParameters) -> list[float]:
    return sorted(set(p.b_onset) | set(p.t_rho))


def demand(p: PlantParameters, t: np.ndarray) -> np.ndarray:
    """(N, 4) wrench (tau_T, tau_phi, tau_theta, tau_psi) of exact tracking along t."""
    P = K.pack_parameters(p)
    onsets = _onsets(p)
    gi = p.g_i
    c1a, c2a, c3 = (p.Iy - p.Iz) / p.Ix, (p.Iz - p.Ix) / p.Iy, (p.Ix - p.Iy) / p.Iz
    c1b, c2b = p.Jr / p.Ix * p.varpi_r, p.Jr / p.Iy * p.varpi_r
    out = np.empty((len(t), 4))
    for k, tk in enumerate(t):
        tk = float(tk)
        # forward points unless an onset lies in (t, t + 2 dt]: then backward (never across one)
        h = -_DT if any(tk < o <= tk + 2 * _DT for o in onsets) else _DT
        att = [_attitude(_required_force(p, P, tk + j * h)) for j in range(3)]
        T = att[0][0]
        ang = np.array([[a[1], a[2]] for a in att])  # phi, theta at t, t+h, t+2h
        rate = (-3 * ang[0] + 4 * ang[1] - ang[2]) / (2 * h)  # second-order one-sided
        accel = (ang[0] - 2 * ang[1] + ang[2]) / (h * h)
        phid, thd, psid = rate[0], rate[1], 0.0
        f = (c1a * thd * psid + c1b * thd, c2a * phid * psid - c2b * phid, c3 * phid * thd)
        acc = (accel[0], accel[1], 0.0)  # psi_d = 0
        # eq. (2): eta_i'' = g_i (rho_i u_i + b_i) + f_i + d_i, solved for u_i
        m = [((acc[i] - f[i] - _disturbance(P, i, tk)) / gi[i] - _bias(P, i, tk)) / _rho_at(P, i, tk)
             for i in range(3)]
        out[k] = (T, m[0], m[1], m[2])
    return out


def _wrench_map(p: PlantParameters) -> np.ndarray:
    """4 x 4 map from rotor thrusts to (tau_T, tau_phi, tau_theta, tau_psi), column j the wrench of
    rotor j alone at 1 N, from the plant's own kernel."""
    P = K.pack_parameters(p)
    A = np.empty((4, N_ROTORS))
    for j in range(N_ROTORS):
        f = [0.0] * 8
        f[4 + j] = 1.0
        w = [0.0] * 7
        _rotor_wrench(P, f, w)
        A[:, j] = w[:4]
    return A


def _bounds(p: PlantParameters, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What rotor j produces at most and at least: f_j = clip(rho_r_j(t) s_j + b_r_j(t), 0, f_max)
    with s_j in [0, f_max] (kernels.rotor_thrusts)."""
    rho = np.where(t[:, None] >= np.array(p.t_rho_r), np.array(p.rho_r), 1.0)
    b = np.where(t[:, None] >= np.array(p.t_b_r), np.array(p.b_r), 0.0)
    return np.clip(b, 0.0, p.f_max), np.clip(rho * p.f_max + b, 0.0, p.f_max)


def _interval(fp, n, lo, hi):
    """Range [l, u] of lambda with lo <= fp + lambda n <= hi (rows: instants), l > u if empty."""
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (lo - fp) / n, (hi - fp) / n
    low = np.where(n > 0, a, np.where(n < 0, b, np.where((fp >= lo) & (fp <= hi), -np.inf, np.inf)))
    up = np.where(n > 0, b, np.where(n < 0, a, np.where((fp >= lo) & (fp <= hi), np.inf, -np.inf)))
    return low.max(axis=1), up.min(axis=1)


def check(p: PlantParameters, t: np.ndarray, *, t_from: float = 0.0) -> Feasibility:
    """The feasibility of exact tracking for plant parameters p along the grid t [s]; the verdict
    counts instants at or after t_from."""
    if p.actuation != "rotors":
        raise ValueError(f"plant parameter actuation = {p.actuation!r}: the feasibility check needs 'rotors' "
                         "(a mixer and rotor limits to check against)")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 3 or not np.all(np.diff(t) > 0):
        raise ValueError(f"time grid t (size {t.size}) must be increasing with at least 3 instants")
    if any(ts < t[-1] for ts in p.t_stuck):
        raise ValueError(f"plant parameter t_stuck = {p.t_stuck!r}: a stuck rotor holds a thrust that depends on "
                         "the flight so far; the feasibility check covers only t_stuck beyond the run")
    W = demand(p, t)
    A = _wrench_map(p)
    f = np.linalg.solve(A, W.T).T
    lo, hi = _bounds(p, t)
    slack = np.minimum(f - lo, hi - f).min(axis=1)
    # yaw is the null direction of (tau_T, tau_phi, tau_theta): n with A[:3] n = 0
    n = np.linalg.svd(A[:3])[2][-1]
    A3p = np.linalg.pinv(A[:3])
    yaw_n = A[3] @ n

    def fits(w3):  # (N, 3) -> (bool (N,), lambda range)
        fp = w3 @ A3p.T
        l, u = _interval(fp, n[None, :], lo, hi)
        return l <= u, fp, l, u

    ok0, _, _, _ = fits(np.column_stack([W[:, 0], 0 * W[:, 0], 0 * W[:, 0]]))
    ok_rp, fp, l, u = fits(W[:, :3])
    channel = np.full(len(t), "", dtype=object)
    shortfall = np.zeros(len(t))
    sign = np.ones(len(t))  # direction of the shortfall (roll/pitch: always +1, its magnitude)
    bad = slack < 0.0
    # thrust: the collective (zero moments) that fits nearest the demand, by bisection
    th = bad & ~ok0
    if th.any():
        T = W[th, 0]
        # a collective that fits with zero moments, nearest T on a coarse scan, then bisect to T
        scan = np.linspace(lo[th].sum(axis=1), hi[th].sum(axis=1), 65).T  # (rows, 65)
        okscan = np.empty(scan.shape, dtype=bool)
        for c in range(scan.shape[1]):
            lm, um = _interval(np.outer(scan[:, c], A3p[:, 0]), n[None, :], lo[th], hi[th])
            okscan[:, c] = lm <= um
        dist = np.where(okscan, np.abs(scan - T[:, None]), np.inf)
        good, worse = scan[np.arange(len(T)), dist.argmin(axis=1)], T.copy()
        for _ in range(_BISECT):
            mid = 0.5 * (good + worse)
            fp_m = np.outer(mid, A3p[:, 0])
            lm, um = _interval(fp_m, n[None, :], lo[th], hi[th])
            ok = lm <= um
            good, worse = np.where(ok, mid, good), np.where(ok, worse, mid)
        channel[th], shortfall[th] = "thrust", np.abs(T - good)
        sign[th] = np.sign(T - good)
    # roll/pitch: the largest k in [0, 1] with (T, k tau_phi, k tau_theta) fitting
    rp = bad & ok0 & ~ok_rp
    if rp.any():
        kg, kb = np.zeros(rp.sum()), np.ones(rp.sum())
        for _ in range(_BISECT):
            km = 0.5 * (kg + kb)
            w3 = np.column_stack([W[rp, 0], km * W[rp, 1], km * W[rp, 2]])
            lm, um = _interval(w3 @ A3p.T, n[None, :], lo[rp], hi[rp])
            ok = lm <= um
            kg, kb = np.where(ok, km, kg), np.where(ok, kb, km)
        channel[rp] = "roll/pitch"
        shortfall[rp] = (1.0 - kg) * np.hypot(W[rp, 1], W[rp, 2]) * p.a  # tau in N -> N m
    # yaw: what the lambda range leaves of tau_psi
    yw = bad & ok_rp
    if yw.any():
        base = fp[yw] @ A[3]
        ends = np.stack([base + l[yw] * yaw_n, base + u[yw] * yaw_n])
        need = W[yw, 3]
        above = need > ends.max(axis=0)
        shortfall[yw] = np.maximum(need - ends.max(axis=0), ends.min(axis=0) - need)
        sign[yw] = np.where(above, 1.0, -1.0)
        channel[yw] = "yaw"
    notes = []
    if any(math.isfinite(v) and v < 1e299 for v in (p.tau_rp_max, p.tau_psi_max, p.torque_max)):
        notes.append("channel limits tau_rp_max/tau_psi_max/torque_max are not part of the check")
    inertia = {"thrust": p.m, "yaw": p.Iz, "roll": p.Ix / p.a, "pitch": p.Iy / p.a}  # tau_phi is moment/a
    axis_short = np.column_stack([_axis_shortfall(A[row], W[:, 0], W[:, row], lo, hi) for row in (1, 2)])
    return Feasibility(t, W, f, lo, hi, slack, channel, shortfall * sign, t_from, notes, inertia, axis_short)


def _axis_shortfall(w: np.ndarray, T: np.ndarray, need: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Signed amount by which the demand `need` of one wrench row w lies beyond what any rotor
    thrusts in [lo, hi] with sum T can give (the other rows free): the extremes of w.f over
    that set, filled greedily from lo by the largest (smallest) w_j first. 0 where it is reachable."""
    reach = []
    for sgn in (1.0, -1.0):
        ww = sgn * w
        rem = T - lo.sum(axis=1)
        val = lo @ ww
        for j in np.argsort(-ww):
            add = np.clip(rem, 0.0, hi[:, j] - lo[:, j])
            val = val + add * ww[j]
            rem = rem - add
        reach.append(sgn * val)
    return np.where(need > reach[0], need - reach[0], np.where(need < reach[1], need - reach[1], 0.0))


def check_start_values(plant: Mapping[str, object], *, t_stop: float, h: float, t_from: float = 0.0) -> Feasibility:
    """check() for FMU start values (a campaign case's plant dict) on the grid 0, h, ..., t_stop."""
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"h = {h!r} s is outside the valid range (0, inf)")
    if not (math.isfinite(t_stop) and t_stop > 0):
        raise ValueError(f"t_stop = {t_stop!r} s is outside the valid range (0, inf)")
    n = int(round(t_stop / h))
    return check(plant_parameters(plant), np.arange(n + 1) * h, t_from=t_from)


# ----------------------------------------------------------------------------- campaigns, CLI
def campaign_rows(spec, *, lp_h: Optional[float] = None, causal: Optional[float] = None,
                  prediction: str = "present") -> Iterator[dict]:
    """Per case of a campaign spec (orchestration.campaign.spec.CampaignSpec), as each is done
    (with --least-error and --causal a case takes minutes; each is logged with its time): its axes, feasible
    yes/no, the first instant that does not fit (channel, shortfall) and the least error forced,
    on the campaign's grid; the verdict counts the instants from t_settle on (the window its
    convergence is judged on), the first instant reported is the first of the whole run. With
    lp_h [s], also the least error with foresight (orchestration.study.least_error) on that grid;
    with causal [s], the least error without foresight (orchestration.study.receding) over that
    horizon with that prediction."""
    from .least_error import least_error
    from .receding import receding_error

    cases = spec.cases()
    for i, case in enumerate(cases, 1):
        start = time.perf_counter()
        plant = {"form": "channel", **case.plant}  # the Scenario's default form (scenario.PLANT_FORM)
        r = check_start_values(plant, t_stop=spec.t_stop, h=spec.h)
        whole = r.first()
        r.t_from = spec.t_settle
        settle = r.first()
        row = {"case_id": case.id, **case.axes, "feasible": whole is None, "feasible_after_settle": settle is None}
        if whole is not None:
            row.update(first_t=whole["t"], channel=whole["channel"], shortfall=whole["shortfall"],
                       worst_shortfall=whole["worst_shortfall"], unit=whole["unit"],
                       fraction=whole["fraction"])
        r.t_from = 0.0
        row["least_error"] = r.least_error()
        row["least_slack"] = float(r.slack.min())
        row["summary"] = r.summary()
        if lp_h is not None:
            lp = least_error(plant_parameters(plant), t_stop=spec.t_stop, t_settle=spec.t_settle, h=lp_h)
            row["lp"] = {"status": lp.status, "b": lp.b, "h": lp.h, "interior_point": lp.interior_point,
                         "summary": lp.summary()}
        if causal is not None:
            rc = receding_error(plant_parameters(plant), t_stop=spec.t_stop, t_settle=spec.t_settle,
                                horizon=causal, predict=prediction)
            row["causal"] = {"b": rc.b, "per_channel": rc.per_channel, "horizon": rc.horizon, "prediction": rc.predict,
                             "t_exit": rc.t_exit, "missed": rc.missed, "fallbacks": rc.fallbacks,
                             "interior_point": rc.interior_point,
                             "summary": rc.summary()}
        log.info("feasibility: case %d/%d (%s) in %.1f s", i, len(cases), _axes_text(case.axes),
                 time.perf_counter() - start)
        yield row


def _axes_text(axes: Mapping[str, object]) -> str:
    return ", ".join(f"{k} = {v}" for k, v in axes.items())


def cmd_feasibility(args) -> int:
    """Print, per case of a campaign spec, whether exact tracking fits the rotors, and why not."""
    from ..campaign.spec import load_spec

    if args.prediction is not None and args.causal is None:
        raise ValueError(f"--prediction {args.prediction} needs --causal (it says how the causal plan predicts)")
    spec = load_spec(args.spec, profile=args.profile, vehicle=args.vehicle, controller_profile=args.controller_profile)
    rows = campaign_rows(spec, lp_h=args.least_error, causal=args.causal, prediction=args.prediction or "present")
    if args.json:  # one document: written when every case is done
        print(json.dumps(list(rows), indent=1, default=float))
        return 0
    print(f"campaign {spec.name}: necessary condition for exact tracking (a lower bound on the demand; "
          f"'fits' promises nothing)", flush=True)
    for row in rows:  # each case as it is done, so an interrupted run keeps the cases it finished
        axes = _axes_text({ax.name: row[ax.name] for ax in spec.axes})
        forced = {k: v for k, v in row["least_error"].items() if v > 0}
        forced_s = ", ".join(f"{k} >= {v:.3g} {'m' if k == 'thrust' else 'rad'}" for k, v in forced.items())
        if row["feasible"]:
            print(f"  {axes}: exact tracking fits (least rotor slack {row['least_slack']:.3f} N)")
        else:
            print(f"  {axes}: exact tracking does not fit: {row['channel']} from t = {row['first_t']:.3f} s, short by at most "
                  f"{row['worst_shortfall']:.3g} {row['unit']}, {100 * row['fraction']:.0f} % of the instants; "
                  f"after t_settle {'fits' if row['feasible_after_settle'] else 'does not fit'}; "
                  f"forced error {forced_s or '~0'}")
        if "lp" in row:
            print(f"    {row['lp']['summary']}")
        if "causal" in row:
            print(f"    {row['causal']['summary']}")
        sys.stdout.flush()
    return 0


def register(subparsers) -> None:
    """Add the `feasibility` subcommand (cli.py wires it)."""
    from ..cli import _ranged, own_vehicle_options
    from .profiles import PROFILES

    p = subparsers.add_parser(
        "feasibility", help="per case of a campaign spec: can the rotors produce the wrench exact tracking needs?",
        description="For each case of a campaign spec (a rotor plant: profile = 'flight'), the wrench that exact "
                    "tracking of the Sect. 5 reference needs against the case's biases and disturbances, mapped to "
                    "rotor thrusts with the plant's wrench map and checked against each rotor's range. A necessary "
                    "condition, not a sufficient one. No FMU runs.")
    p.add_argument("spec", help="campaign spec, e.g. campaigns/flight_rotor_loss.toml")
    p.add_argument("--json", action="store_true", help="one JSON record per case instead of text")
    p.add_argument("--profile", choices=PROFILES, help="the spec's cases from this profile (as quadfmu campaign --profile)")
    own_vehicle_options(p, base="the spec's, or --profile's")
    step = _ranged(float, "a number", lambda v: 0 < v <= 1, "(0, 1] s")
    p.add_argument("--least-error", type=step, nargs="?", const=0.05, default=None, metavar="H",
                   help="also the least error any controller could reach with foresight, after t_settle: a "
                        "linear program on the plant linearised about exact tracking, inputs held for H s "
                        "(default 0.05; 10-40 s per case where the rotors nearly suffice; the simplex stops after 120 s, "
                        "and where it gives no answer HiGHS's interior-point method decides)")
    horizon = _ranged(float, "a number", lambda v: 0.05 <= v <= 20, "[0.05, 20] s")
    p.add_argument("--causal", type=horizon, nargs="?", const=2.0, default=None, metavar="HORIZON",
                   help="also the least error without foresight, after t_settle: a receding-horizon plan on the "
                        "same linearised vehicle (h 0.05 s) that knows the state and the present biases, "
                        "disturbances and faults, predicts them over HORIZON s (default 2) and replans every "
                        "step (about 1-2 min per case where the rotors nearly suffice, under a second where exact "
                        "tracking fits)")
    from .receding import PREDICTIONS
    p.add_argument("--prediction", choices=PREDICTIONS, default=None,
                   help="with --causal: the present held (default), extrapolated at its last rate, forecast "
                        "by a linear (autoregressive) model fitted to the last 4 s, or the true future (a check "
                        "of the planner)")
    p.set_defaults(func=cmd_feasibility)
