"""The least tracking error any controller could reach, with foresight: a linear program.

feasibility.check asks whether exact tracking fits the rotors at each instant, and its bounds
(Feasibility.least_error) hold the other channels on their demands. Where exact tracking fits
most of the time but not always (one rotor at 0.6, every rotor at 0.7), those bounds stay small
and say nothing about trading one channel for another. This module asks instead: over all rotor
thrust plans within each rotor's range, and all initial states, what is the smallest b such that
every tracking error (phi, theta, psi [rad]; z, x, y [m]) stays within b from t_settle on?

The plant is linearised about exact tracking (feasibility: the reference's positions, the
attitude and thrust of the force it needs, psi = 0), with the plant's own eq. (1)-(3) kernel
(plant_fmu.kernels.derivative, central differences) and its wrench map, discretised by forward
Euler with the inputs held over each interval of the grid (sparse, so the LP solves in seconds;
the exact hold by matrix exponential gives the same b to 1 %, docs/FLIGHT.md). The LP is solved
by HiGHS (scipy.optimize.linprog).

**What the number means.** It is the optimum of a plan that knows the whole future (the biases,
the disturbances, the fault onsets) and the state exactly: no causal controller does better on
this model, and a feedback controller usually does much worse. It is an *estimate* of a lower
bound, not a proof: the linearisation holds while the deviations stay small (the plan is held to
|angle|, |position error| <= `limit` at every instant, 0.3 by default; beyond that the problem is
reported as leaving the linear region), the rotor limits are checked at the grid's instants only,
and the inputs are held for the grid's interval (0.05 s by default; docs/FLIGHT.md gives the
0.02 s check). No motor lag: the rotors follow the plan at once, and the bias steps at the fault
onsets are taken as followed exactly by the nominal thrusts, a transient no vehicle follows
(both relaxations, as in feasibility).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from controller_fmu.reference import paper_reference
from fmu_common.accel import python_function
from plant_fmu import kernels as K
from plant_fmu.parameters import N_ROTORS, PlantParameters

from . import feasibility as F

_derivative = python_function(K.derivative)

N_STATE = 12  # the plant's states (scenario.STATES)
N_WRENCH = 4  # tau_T, tau_phi, tau_theta, tau_psi
_EPS = 1e-6  # step of the central differences (states in rad, m, rad/s, m/s; inputs in N, N m)
_PRUNE = 1e-9  # matrix entries below this are dropped (roundoff of the central differences)
TIME_LIMIT = 120.0  # s, HiGHS gives up after this (cases far outside the rotors' range can stall it)


@dataclass
class LeastError:
    """Outcome of the LP. status: 'ok', 'leaves the linear region' (no plan keeps every angle and
    position error within `limit` at all instants) or 'solver failed'; b: the least largest error
    after t_settle [rad or m], one bound for all six errors (None unless ok); seconds: solve time;
    interior_point: the dual simplex gave no answer and the interior-point method decided
    (solve_lp). (Which error forces b is not computed: the LP has no reason to keep the others
    below it.)"""

    status: str
    b: Optional[float]
    limit: float
    h: float
    seconds: float
    message: str = ""
    interior_point: bool = False

    def summary(self) -> str:
        how = "; by the interior-point method, the dual simplex gave no answer" if self.interior_point else ""
        if self.status == "ok":
            return f"least error with foresight {self.b:.3g} rad or m (linearised LP, h {self.h:g} s{how})"
        if self.status == "leaves the linear region":
            return f"no plan keeps every error within {self.limit:g} (rad, m) at all instants (linearised LP{how})"
        return f"LP solver failed: {self.message}"


def dynamics_equalities(Ad: np.ndarray, Bd: np.ndarray, iu: int, ix: int, nv: int) -> sp.csr_matrix:
    """The rows x_{k+1} - Ad_k x_k - Bd_k u_k = 0 (k = 0..steps-1) of an LP whose variables hold the
    inputs u_k from column iu and the states x_k from column ix (nv columns in all)."""
    steps, n, m = Bd.shape
    blk_r, blk_c, blk_v = [], [], []
    for k in range(steps):
        blocks = ((np.eye(n), ix + (k + 1) * n), (-Ad[k], ix + k * n), (-Bd[k], iu + k * m))
        for M, col0 in blocks:
            r, c = np.nonzero(np.abs(M) > _PRUNE)
            blk_r.append(k * n + r)
            blk_c.append(col0 + c)
            blk_v.append(M[r, c])
    return sp.csr_matrix((np.concatenate(blk_v), (np.concatenate(blk_r), np.concatenate(blk_c))),
                         shape=(steps * n, nv))


def min_max_lp(Ad: np.ndarray, Bd: np.ndarray, lo: np.ndarray, hi: np.ndarray, watch: np.ndarray,
               errors: Sequence[int], limit: float, *, time_limit: float = TIME_LIMIT
               ) -> tuple[str, Optional[float], Optional[np.ndarray], str, bool]:
    """min b over inputs u_k in [lo_k, hi_k] and a free initial state, for x_{k+1} = Ad_k x_k +
    Bd_k u_k (k = 0..N-2), subject to |x_k[j]| <= b for j in errors where watch[k], and
    |x_k[j]| <= limit at every k. Ad: (N-1, n, n); Bd: (N-1, n, m); lo, hi: (N-1, m); watch: (N,)
    bool. HiGHS stops after time_limit [s] (solve_lp). Returns (status: 'ok', 'infeasible' or
    'failed', b, x (N, n) or None, solver message, whether the interior-point method decided)."""
    steps, n, m = Bd.shape
    N = steps + 1
    iu, ix = 0, steps * m
    ib = ix + N * n
    nv = ib + 1
    A_eq = dynamics_equalities(Ad, Bd, iu, ix, nv)
    # |x_k[j]| <= b at the watched instants: +-x_k[j] - b <= 0
    ks = np.flatnonzero(watch)
    Cs = sp.csr_matrix(np.eye(n)[list(errors)])
    rows = []
    for s in (1.0, -1.0):
        sel = sp.kron(sp.identity(N, format="csr")[ks], s * Cs)  # (len(ks) len(errors), N n)
        rows.append(sp.hstack([sp.csr_matrix((sel.shape[0], steps * m)), sel,
                               -sp.csr_matrix(np.ones((sel.shape[0], 1)))]))
    A_ub = sp.vstack(rows).tocsr()
    # |x_k[j]| <= limit at every instant: bounds on those variables
    x_lo = np.full((N, n), -np.inf)
    x_hi = np.full((N, n), np.inf)
    x_lo[:, list(errors)], x_hi[:, list(errors)] = -limit, limit
    bounds = np.vstack([np.column_stack([lo.ravel(), hi.ravel()]),
                        np.column_stack([x_lo.ravel(), x_hi.ravel()]), [[0.0, np.inf]]])
    c = np.zeros(nv)
    c[ib] = 1.0
    res, by_ipm = solve_lp(c, A_ub, A_eq, bounds, time_limit)
    if res.status == 0:
        return "ok", max(float(res.x[ib]), 0.0), res.x[ix:ib].reshape(N, n), res.message, by_ipm
    if res.status == 2:
        return "infeasible", None, None, res.message, by_ipm
    return "failed", None, None, res.message, by_ipm


def solve_lp(c: np.ndarray, A_ub, A_eq, bounds: np.ndarray, time_limit: float):
    """min c x subject to A_ub x <= 0, A_eq x = 0 and bounds, by HiGHS: its default (dual simplex)
    first and, where that gives no answer, its interior-point method. On cases far outside the
    rotors' range the simplex can stop without a status ('Not Set') or run into time_limit, and
    the interior-point method decides them in about a second (docs/FLIGHT.md). Each stops after
    time_limit [s]. Returns (scipy's result, True where the interior-point method gave it; its
    message then names both)."""
    kw = dict(A_ub=A_ub, b_ub=np.zeros(A_ub.shape[0]), A_eq=A_eq, b_eq=np.zeros(A_eq.shape[0]), bounds=bounds,
              options={"time_limit": time_limit})
    res = linprog(c, method="highs", **kw)
    if res.status in (0, 2):  # optimal, or infeasible
        return res, False
    first = res.message
    res = linprog(c, method="highs-ipm", **kw)
    res.message = f"interior point: {res.message} (after the dual simplex: {first})"
    return res, True


def reference_state(p: PlantParameters, t: np.ndarray) -> np.ndarray:
    """(N, 12) plant state of exact tracking along t: the attitude of the force it needs
    (feasibility._attitude, psi = psi_d = 0), the reference's positions and velocities, and the
    roll and pitch rates by differences along t."""
    P = K.pack_parameters(p)
    X = np.zeros((len(t), N_STATE))
    for k, tk in enumerate(t):
        (psi, z, x, y), (_, dz, dx, dy) = paper_reference(float(tk))
        _, phi, theta = F._attitude(F._required_force(p, P, float(tk)))
        X[k, :6] = phi, theta, psi, z, x, y
        X[k, 9:] = dz, dx, dy
    X[:, 6] = np.gradient(X[:, 0], t)
    X[:, 7] = np.gradient(X[:, 1], t)
    return X


def _rhs(P, t: float, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    dx = [0.0] * N_STATE
    _derivative(P, t, list(x), list(q) + [0.0, 0.0, 0.0], [0.0] * 7, dx)
    return np.array(dx)


def linearise(P, t: float, x: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(d rhs/dx (12 x 12), d rhs/dq (12 x 4)) of the plant's eq. (1)-(3) at (t, x, q), q the
    wrench (tau_T, tau_phi, tau_theta, tau_psi), by central differences."""
    Ax = np.empty((N_STATE, N_STATE))
    Bq = np.empty((N_STATE, N_WRENCH))
    for j in range(N_STATE):
        e = np.zeros(N_STATE)
        e[j] = _EPS
        Ax[:, j] = (_rhs(P, t, x + e, q) - _rhs(P, t, x - e, q)) / (2 * _EPS)
    for j in range(N_WRENCH):
        e = np.zeros(N_WRENCH)
        e[j] = _EPS
        Bq[:, j] = (_rhs(P, t, x, q + e) - _rhs(P, t, x, q - e)) / (2 * _EPS)
    return Ax, Bq


def check_ranges(h: float, t_stop: float, t_settle: float, *more) -> None:
    """ValueError naming the value and its valid range for the grid step h, the run t_stop and
    t_settle [s], and for each further (name, value, ok, range)."""
    for name, v, ok, rng in (("h", h, math.isfinite(h) and h > 0, "(0, inf)"),
                             ("t_stop", t_stop, math.isfinite(t_stop) and t_stop > 2 * h, f"({2 * h:g}, inf)"),
                             ("t_settle", t_settle, 0 <= t_settle < t_stop, f"[0, {t_stop:g})"), *more):
        if not ok:
            raise ValueError(f"{name} = {v!r} is outside the valid range {rng}")


def linearised_vehicle(p: PlantParameters, t_stop: float, h: float):
    """(t, feasibility.check on t, Ad, Bd) on the grid t = 0, h, ..., t_stop: the vehicle
    linearised about exact tracking, x_{k+1} = Ad_k x_k + Bd_k (f - feas.f_k), f the four rotor
    thrusts [N] (forward Euler, inputs held over each interval)."""
    t = np.arange(int(round(t_stop / h)) + 1) * h
    feas = F.check(p, t)  # validates p (rotors, no stuck rotor in the run) and gives the rotor ranges
    P = K.pack_parameters(p)
    X = reference_state(p, t)
    W = F._wrench_map(p)
    steps = len(t) - 1
    Ad = np.empty((steps, N_STATE, N_STATE))
    Bd = np.empty((steps, N_STATE, N_ROTORS))
    for k in range(steps):
        Ax, Bq = linearise(P, float(t[k]), X[k], feas.demand[k])
        Ad[k], Bd[k] = np.eye(N_STATE) + h * Ax, h * (Bq @ W)  # forward Euler
    return t, feas, Ad, Bd


def least_error(p: PlantParameters, *, t_stop: float, t_settle: float, h: float = 0.05,
                limit: float = 0.3, time_limit: float = TIME_LIMIT) -> LeastError:
    """The LP of the module docstring for plant parameters p (a rotor plant) on 0, h, ..., t_stop."""
    check_ranges(h, t_stop, t_settle, ("limit", limit, limit > 0, "(0, inf]"),
                 ("time_limit", time_limit, time_limit > 0, "(0, inf] s"))
    t, feas, Ad, Bd = linearised_vehicle(p, t_stop, h)
    start = time.perf_counter()
    status, b, _, msg, by_ipm = min_max_lp(Ad, Bd, (feas.lo - feas.f)[:-1], (feas.hi - feas.f)[:-1],
                                           t >= t_settle, range(6), limit, time_limit=time_limit)  # the six errors
    verdict = {"ok": "ok", "infeasible": "leaves the linear region"}.get(status, "solver failed")
    return LeastError(verdict, b, limit, h, time.perf_counter() - start, msg, by_ipm)

