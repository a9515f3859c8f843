"""The least error without foresight: a receding-horizon plan that knows only the present.

least_error gives the optimum of a plan that knows the whole future (biases, disturbances, fault
onsets). A controller does not. This module estimates what an idealised causal controller reaches:
at every instant of the grid it knows the state exactly and the present exactly (the nominal rotor
thrusts that exact tracking needs now, i.e. the present biases, disturbances and rotor faults), it
predicts the nominal thrusts over a horizon from the present alone, plans the rotor thrusts over
that horizon by a linear program, applies the first interval's thrusts and plans again at the
next instant. The vehicle it flies is least_error's: linearised about exact tracking, forward
Euler, no motor lag, so between the planner and the vehicle there is no model error other than
the prediction.

Predictions (`predict`):
- "present": the nominal thrusts stay at their present values over the horizon;
- "linear": they go on changing at their last interval's rate;
- "learned": a linear predictor fitted to the past alone (`learned_prediction`): per rotor, an
  autoregressive model of LEARN_ORDER lags of h and a constant, fitted by least squares to the
  last LEARN_WINDOW s, run forward over the horizon. It knows nothing of the waveforms (a sum of
  sinusoids is what such a model predicts exactly); where its forecast goes a whole rotor range
  beyond the rotor's range, or there is not yet a window of past, the present is held on that
  rotor (counted as a fallback);
- "foresight": the true future (a check of the planner: with a long enough horizon it comes near
  least_error's b; docs/FLIGHT.md gives both).

The plan minimises the largest error over the horizon plus `reg` times their mean absolute value
(without that term any plan under the largest error would do, and the first move is arbitrary).

**What the number means.** The largest error after t_settle of this closed loop. Like
least_error's, it holds while the deviations from exact tracking stay small: the first instant
an angle or position error passes `limit` (0.3 rad or m) is reported, and beyond it the number
only says that the error got that large, not how large it would get. A controller
that predicts the biases better than these predictions (a model of their waveform, say) can do
better; one without exact state, with estimation lag or motor lag usually does worse. It is an estimate
for controllers that know the present and predict it forward, not a bound on every causal
controller. "learned" is one such better predictor, fitted online from the past like the rest of
this loop's knowledge.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from plant_fmu.parameters import PlantParameters

# scipy and least_error are imported where they are used: the CLI imports PREDICTIONS at start-up
PREDICTIONS = ("present", "linear", "learned", "foresight")
REG = 0.1  # 1, weight of the mean absolute error next to the largest in the plan's objective
LEARN_WINDOW = 4.0  # s, the past a "learned" prediction is fitted to (4 s: from 14 s on clear of the 10 s onsets)
LEARN_ORDER = 16  # 1, its autoregressive lags (of h; 16 lags at 0.05 s span 0.8 s)
STEP_TIME_LIMIT = 300.0  # s, HiGHS gives up on one instant's plan after this (the instant then counts as
# missed). A few plans of a run take 2-10 s; a limit near that would make the result depend on the load


def plan_first_input(Ad: np.ndarray, Bd: np.ndarray, lo: np.ndarray, hi: np.ndarray, x0: np.ndarray,
                     errors: Sequence[int], *, reg: float = REG,
                     time_limit: float = STEP_TIME_LIMIT) -> tuple[Optional[np.ndarray], bool]:
    """The first input of the plan over the horizon: min b + reg mean_j,e s_je over u_j in
    [lo_j, hi_j] (j = 0..H-1) for x_{j+1} = Ad_j x_j + Bd_j u_j from x_0 = x0, with |x_j[e]| <= b
    and |x_j[e]| <= s_je for j = 1..H and e in errors. Ad: (H, n, n); Bd: (H, n, m); lo, hi:
    (H, m). Returns (that input, None if the solver gives no plan; whether HiGHS's interior-point
    method gave it: least_error.solve_lp, stopped after time_limit s)."""
    import scipy.sparse as sp

    from .least_error import dynamics_equalities, solve_lp

    H, n, m = Bd.shape
    ne = len(errors)
    iu, ix = 0, H * m
    i_s = ix + (H + 1) * n
    ib = i_s + H * ne
    nv = ib + 1
    A_eq = dynamics_equalities(Ad, Bd, iu, ix, nv)
    # +-x_j[e] - s_je <= 0 and +-x_j[e] - b <= 0
    j, q = np.meshgrid(np.arange(1, H + 1), np.arange(ne), indexing="ij")
    xcol = (ix + j * n + np.asarray(errors)[q]).ravel()
    scol = (i_s + (j - 1) * ne + q).ravel()
    N = xcol.size
    rows, cols, vals = [], [], []
    for k, (sign, other) in enumerate(((1.0, scol), (-1.0, scol), (1.0, np.full(N, ib)), (-1.0, np.full(N, ib)))):
        rk = k * N + np.arange(N)
        rows += [rk, rk]
        cols += [xcol, other]
        vals += [np.full(N, sign), np.full(N, -1.0)]
    A_ub = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(4 * N, nv))
    bounds = np.vstack([np.column_stack([lo.ravel(), hi.ravel()]),
                        np.column_stack([x0, x0]), np.full((H * n, 2), [-np.inf, np.inf]),
                        np.full((H * ne + 1, 2), [0.0, np.inf])])
    cost = np.zeros(nv)
    cost[i_s:ib] = reg / (H * ne)
    cost[ib] = 1.0
    res, by_ipm = solve_lp(cost, A_ub, A_eq, bounds, time_limit)
    return (res.x[:m] if res.status == 0 else None), by_ipm


def learned_prediction(past: np.ndarray, steps: int, order: int, lo: np.ndarray,
                       hi: np.ndarray) -> tuple[np.ndarray, int]:
    """Forecast of each column of past (W, m; the last row is the present) over steps instants from
    the present on: x_k = sum_i a_i x_{k-i} (i = 1..order) + c fitted by least squares to the
    column's past and run forward. A column whose forecast leaves [lo, hi] (m,) somewhere (or is
    not finite) holds the present instead. Returns (forecast (steps, m), the number of columns
    that fell back)."""
    W, m = past.shape
    if W < 2 * order + 2:
        raise ValueError(f"past has {W} rows; the fit of {order} lags needs at least {2 * order + 2}")
    out = np.tile(past[-1], (steps, 1))
    fell = 0
    for c in range(m):
        y = past[:, c]
        X = np.column_stack([y[order - i:W - i] for i in range(1, order + 1)] + [np.ones(W - order)])
        a = np.linalg.lstsq(X, y[order:], rcond=None)[0]
        buf = list(y[W - order:])  # the last `order` values, oldest first
        with np.errstate(over="ignore", invalid="ignore"):  # a fit that grows is caught below
            for j in range(1, steps):
                v = float(np.dot(a[:order], buf[:-order - 1:-1])) + a[order]
                buf = buf[1:] + [v]
                out[j, c] = v
        if not (np.isfinite(out[:, c]).all() and (out[:, c] >= lo[c]).all() and (out[:, c] <= hi[c]).all()):
            out[:, c] = y[-1]
            fell += 1
    return out, fell


def receding_run(Ad: np.ndarray, Bd: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 errors: Sequence[int], *, horizon: int, predict: str = "present", reg: float = REG,
                 time_limit: float = STEP_TIME_LIMIT, window: int = 0,
                 order: int = LEARN_ORDER) -> tuple[np.ndarray, int, int, int]:
    """The closed loop of the module docstring on x_{k+1} = Ad_k x_k + Bd_k (u_k - f_k), u_k in
    [lo_k, hi_k], from x_0 = 0: f (N-1, m) the nominal inputs, known at k for the present only (as
    `predict` says beyond it), lo, hi (N-1, m) the input ranges (known); with "learned", window
    and order: the past rows (f_{k-window..k}) the predictor is fitted to and its lags. Returns
    (x (N, n), the number of instants without a plan, where the input closest to f_k was held, the
    number of instants where a "learned" prediction fell back to the present on some rotor, the
    number of plans the interior-point method gave where the dual simplex gave none)."""
    if predict not in PREDICTIONS:
        raise ValueError(f"predict = {predict!r} is not one of {PREDICTIONS}")
    if not (isinstance(horizon, int) and horizon >= 1):
        raise ValueError(f"horizon = {horizon!r} is outside the valid range (integers >= 1)")
    if predict == "learned" and not (isinstance(order, int) and order >= 1 and isinstance(window, int)
                                     and window >= 2 * order + 1):
        raise ValueError(f"window = {window!r}, order = {order!r}: a learned prediction needs integers "
                         f"order >= 1 and window >= 2 order + 1")
    steps, n, _ = Bd.shape
    x = np.zeros((steps + 1, n))
    missed = fallbacks = by_ipm = 0
    for k in range(steps):
        idx = np.arange(k, min(k + horizon, steps))
        if predict == "foresight":
            f_hat = f[idx]
        elif predict == "learned":
            if k >= window:
                width = hi[k] - lo[k]  # a forecast a whole rotor range beyond the rotor's is not one
                f_hat, fell = learned_prediction(f[k - window:k + 1], len(idx), order, lo[k] - width, hi[k] + width)
            else:
                f_hat, fell = np.tile(f[k], (len(idx), 1)), 1
            fallbacks += fell > 0
        else:
            rate = f[k] - f[k - 1] if (predict == "linear" and k > 0) else 0.0
            f_hat = f[k] + np.outer(idx - k, rate)
        lo_k, hi_k = lo[idx] - f_hat, hi[idx] - f_hat
        if not x[k].any() and (lo_k <= 0.0).all() and (hi_k >= 0.0).all():
            # at rest, with a prediction the rotors meet: u = 0 keeps every error at 0, the least cost,
            # so it is a plan the LP could return without solving it; on the vehicle over two or more
            # instants it is the only one (a first input reaches the errors one interval later through an
            # invertible map), and HiGHS returns exactly 0 there too (docs/FLIGHT.md)
            x[k + 1] = 0.0
            continue
        u, ipm = plan_first_input(Ad[idx], Bd[idx], lo_k, hi_k, x[k], errors, reg=reg, time_limit=time_limit)
        by_ipm += ipm and u is not None
        if u is None:
            missed += 1
            u = np.zeros(Bd.shape[2])
        u = np.clip(u, lo[k] - f[k], hi[k] - f[k])  # the present is known, so this is the plan's own range
        x[k + 1] = Ad[k] @ x[k] + Bd[k] @ u
    return x, missed, fallbacks, by_ipm


@dataclass
class RecedingError:
    """b: the largest of the six tracking errors after t_settle [rad or m] of the receding-horizon
    loop; per_channel: each error's largest after t_settle (phi, theta, psi, z, x, y); t_exit: the
    first instant [s] an error passed limit (the linearisation's range), None if none did;
    missed: instants without a plan; fallbacks: instants where a "learned" prediction held the
    present on some rotor; learn: its (window [s], order); interior_point: plans the
    interior-point method gave where the dual simplex gave none; seconds: wall time."""

    b: float
    per_channel: tuple[float, ...]
    predict: str
    horizon: float
    h: float
    limit: float
    t_exit: Optional[float]
    missed: int
    fallbacks: int
    learn: tuple[float, int]
    interior_point: int
    seconds: float

    def summary(self) -> str:
        what = ("receding-horizon error with the true future (a check of the planner)" if self.predict == "foresight"
                else "least error without foresight")
        how = f"receding horizon {self.horizon:g} s, prediction '{self.predict}', h {self.h:g} s" + (
            f"; {self.missed} instant{'s' * (self.missed != 1)} without a plan" if self.missed else "") + (
            f"; {self.interior_point} plan{'s' * (self.interior_point != 1)} by the interior-point method, the dual "
            f"simplex gave none" if self.interior_point else "") + (
            f"; fitted to the last {self.learn[0]:g} s, {self.learn[1]} lags, the present held at {self.fallbacks} "
            f"instants" if self.predict == "learned" else "")
        if self.t_exit is not None:
            return (f"{what}: an error passes {self.limit:g} (rad, m) at t = {self.t_exit:.2f} s, where the "
                    f"linearisation stops holding ({how})")
        chans = ", ".join(f"{c} {v:.3g}" for c, v in zip(("phi", "theta", "psi", "z", "x", "y"), self.per_channel))
        return f"{what} {self.b:.3g} rad or m ({chans}; {how})"


def receding_error(p: PlantParameters, *, t_stop: float, t_settle: float, h: float = 0.05,
                   horizon: float = 2.0, predict: str = "present", reg: float = REG,
                   limit: float = 0.3) -> RecedingError:
    """receding_run on the vehicle of least_error (plant parameters p, a rotor plant) on 0, h, ...,
    t_stop: the six tracking errors from exact tracking at t = 0."""
    from .least_error import check_ranges, linearised_vehicle

    check_ranges(h, t_stop, t_settle,
                 ("horizon", horizon, math.isfinite(horizon) and horizon >= h, f"[h, inf) = [{h:g}, inf) s"),
                 ("reg", reg, math.isfinite(reg) and reg >= 0, "[0, inf)"), ("limit", limit, limit > 0, "(0, inf]"))

    start = time.perf_counter()
    t, feas, Ad, Bd = linearised_vehicle(p, t_stop, h)
    x, missed, fallbacks, by_ipm = receding_run(Ad, Bd, feas.f[:-1], feas.lo[:-1], feas.hi[:-1], range(6),
                                                horizon=int(round(horizon / h)), predict=predict, reg=reg,
                                                window=int(round(LEARN_WINDOW / h)), order=LEARN_ORDER)
    e = np.abs(x[:, :6])
    after = e[t >= t_settle].max(axis=0)
    out = np.flatnonzero(e.max(axis=1) > limit)
    return RecedingError(float(after.max()), tuple(float(v) for v in after), predict, horizon, h, limit,
                         float(t[out[0]]) if out.size else None, missed, fallbacks, (LEARN_WINDOW, LEARN_ORDER),
                         by_ipm, time.perf_counter() - start)
