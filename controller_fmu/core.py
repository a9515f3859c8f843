"""Event-triggered adaptive finite-time command-filtered backstepping controller (FTCFB).

Paper: "Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV
with Actuator Faults", Int. J. Fuzzy Systems (2022), Sect. 3, eqs. (4)-(28); the reading of the
OCR-garbled eq. (11) follows ../shared/paper/NOTES.md (see controller_fmu/README.md).

Channels i = 1..6 = (phi, theta, psi, z, x, y) are NumPy arrays of length 6. A sampled-data
implementation in the manner of python-control's adaptive examples:

- ``evaluate(t, ...)`` is the output function: from the sampled measurement and reference at
  t_k and the internal state it computes the laws, the intermediate law beta (15)/(25), the
  trigger decision (16)/(27) and the held inputs u_a. It does not change the state, so a host may
  call it as often as it likes.
- ``commit(out)`` latches u_a and the transmission counters (the event at t_k).
- ``advance(t, h, out)`` integrates the controller dynamics (filter, error compensation,
  adaptive laws, attitude-reference differentiator) over [t_k, t_k + h] with the sample held.

Schemes (Sect. 5, Fig. 8), sharing everything else:
- FTCFB: finite-time filter (4), fractional-power error compensation (6), (12), (19), (23).
- CFB:   linear second-order filter (eq. 4 linearised), compensation without the r-terms.
- DSC:   first-order filter R*alpha1c' = alpha1 - alpha1c, no error compensation (z = 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .filters import finite_time_filter, first_order_filter, linear_filter
from .fuzzy import basis_square_norm
from .parameters import ControllerParameters
from .signals import sig
from .trigger import transmit

ATT = slice(0, 3)
POS = slice(3, 6)
# layout of the continuous state vector X
_EPS1, _EPS2, _Z1, _Z2, _LAM = (slice(6 * k, 6 * k + 6) for k in range(5))
_GAM = slice(30, 33)
_W1, _W2 = slice(33, 35), slice(35, 37)
N_STATES = 37


@dataclass
class ControlOutput:
    """Everything the controller computes at a sample time t_k."""

    t: float
    u_a: np.ndarray  # held channel inputs after the trigger, N (N m for psi)
    events: np.ndarray  # bool, channel transmitted at t_k
    beta: np.ndarray  # intermediate law (15)/(25)
    alpha1: np.ndarray
    alpha2: np.ndarray
    v1: np.ndarray  # tracking errors eta - eta_d, rad / m
    zeta2: np.ndarray
    eta_d: np.ndarray  # references of all six channels (phi_d, theta_d from the conversion)
    eta_d_dot: np.ndarray
    tau_T: float  # N, total thrust command
    fuzzy_S: np.ndarray  # phi^T phi of the three attitude fuzzy systems
    # sample held for advance()
    eta: np.ndarray
    eta_dot: np.ndarray


class Controller:
    def __init__(self, params: ControllerParameters) -> None:
        self.p = params
        P = params
        arr = lambda v: np.asarray(v, dtype=float)  # noqa: E731
        self.R, self.L1, self.L2 = arr(P.R), arr(P.L1), arr(P.L2)
        self.p1, self.p2, self.q1, self.q2 = arr(P.p1), arr(P.p2), arr(P.q1), arr(P.q2)
        fractional_ec = P.scheme == "FTCFB"
        self.r1 = arr(P.r1) if fractional_ec else np.zeros(6)
        self.r2 = arr(P.r2) if fractional_ec else np.zeros(6)
        self.k1, self.l1 = arr(P.k1), arr(P.l1)
        self.k2, self.l2, self.h = arr(P.k2), arr(P.l2), arr(P.h)
        self.mu, self.kappa, self.s1, self.s2 = arr(P.mu), arr(P.kappa), arr(P.s1), arr(P.s2)
        self.gi = arr(P.g_i)
        self.g_rho = self.gi * arr(P.rho_c)
        self.n = P.n
        self.X = np.zeros(N_STATES)
        self.u_a = np.zeros(6)
        self.transmissions = np.zeros(6, dtype=np.int64)
        self.initialized = False

    # ------------------------------------------------------------------ algebra
    def _alpha1(self, X, sl, eta, eta_d, eta_d_dot):
        """Virtual law (5)/(18); returns (v1, alpha1)."""
        v1 = eta[sl] - eta_d
        zeta1 = v1 - X[_Z1][sl]
        return v1, -self.p1[sl] * v1 + eta_d_dot - self.q1[sl] * sig(zeta1, self.n)

    def _alpha1c_dot(self, X, sl, alpha1):
        if self.p.scheme == "DSC":
            return first_order_filter(X[_EPS1][sl], alpha1, self.R[sl])
        return X[_EPS2][sl]

    def _laws(self, X, sl, eta, eta_dot, eta_d, eta_d_dot, S=None):
        """Laws of the channels in slice sl at the sample: (v1, alpha1, zeta2, alpha2, beta)."""
        v1, alpha1 = self._alpha1(X, sl, eta, eta_d, eta_d_dot)
        alpha1c_dot = self._alpha1c_dot(X, sl, alpha1)
        v2 = eta_dot[sl] - X[_EPS1][sl]
        zeta2 = v2 - X[_Z2][sl]
        # eq. (11)/(22), as read in NOTES.md: cancels the cross terms of steps (29)-(33)
        bracket = (self.p2[sl] * v2 + self.q2[sl] * sig(zeta2, self.n) + v1 - alpha1c_dot + zeta2
                   + self.gi[sl] * X[_LAM][sl])
        if S is not None:  # attitude: fuzzy bound on f_i, eq. (10)
            bracket = bracket + zeta2 * X[_GAM] * S / (2.0 * self.h ** 2)
        alpha2 = bracket / self.g_rho[sl]
        # eq. (15)/(25)
        mu, kappa, s1 = self.mu[sl], self.kappa[sl], self.s1[sl]
        beta = -(1.0 + mu) * (alpha2 * np.tanh(zeta2 * alpha2 / kappa) + s1 * np.tanh(zeta2 * s1 / kappa))
        return v1, alpha1, zeta2, alpha2, beta

    def attitude_reference(self, u_pos, psi):
        """End of Sect. 3.2: (tau_T, phi_d, theta_d) from the position inputs (u4, u5, u6)."""
        P = self.p
        if not (math.isfinite(psi) and all(math.isfinite(u) for u in u_pos)):
            return math.nan, math.nan, math.nan  # a diverged loop gives nan; raising would reach pythonfmu
        mg = P.m * P.g
        U4 = u_pos[0] + mg
        if P.thrust_floor > 0.0:  # thrust positivity (0: the paper's formula as printed)
            U4 = max(U4, P.thrust_floor * mg)
        elif U4 == 0.0:
            U4 = 1e-12  # atan(y/U4) -> +-pi/2, then bounded by tilt_max
        u5, u6 = u_pos[1], u_pos[2]
        tau_T = math.sqrt(U4 * U4 + u5 * u5 + u6 * u6)
        sp, cp = math.sin(psi), math.cos(psi)
        smax = math.sin(P.tilt_max)
        phi_d = math.asin(min(max((u5 * sp - u6 * cp) / tau_T, -smax), smax))
        theta_d = min(max(math.atan((u5 * cp + u6 * sp) / U4), -P.tilt_max), P.tilt_max)
        return tau_T, phi_d, theta_d

    def fuzzy_inputs(self, eta_dot):
        """Inputs of the three fuzzy systems: the body rates that f_1..f_3 of eq. (2) depend on."""
        pd, td, sd = eta_dot[0], eta_dot[1], eta_dot[2]
        return np.array([[td, sd], [pd, sd], [pd, td]])

    # ------------------------------------------------------------------ output function
    def _initialize(self, eta, eta_dot, ref, ref_dot) -> None:
        """Start the filters at their inputs, so alpha1c(t0) = alpha1(t0) (no start-up transient),
        and the error compensation and estimates at zero."""
        X = self.X
        X[:] = 0.0
        _, a_pos = self._alpha1(X, POS, eta, ref[1:], ref_dot[1:])
        X[_EPS1][POS] = a_pos
        # the first sample always transmits, so u_a(t0) = beta(t0) for either attitude source
        beta_pos = self._laws(X, POS, eta, eta_dot, ref[1:], ref_dot[1:])[4]
        _, phi_d, theta_d = self.attitude_reference(beta_pos, eta[2])
        X[_W1] = (phi_d, theta_d)
        eta_d = np.array([phi_d, theta_d, ref[0]])
        eta_d_dot = np.array([0.0, 0.0, ref_dot[0]])
        _, a_att = self._alpha1(X, ATT, eta, eta_d, eta_d_dot)
        X[_EPS1][ATT] = a_att

    def evaluate(self, t: float, eta, eta_dot, ref, ref_dot) -> ControlOutput:
        """Output at sample t_k. ref = (psi_d, z_d, x_d, y_d), ref_dot their derivatives."""
        eta = np.asarray(eta, dtype=float)
        eta_dot = np.asarray(eta_dot, dtype=float)
        ref = np.asarray(ref, dtype=float)
        ref_dot = np.asarray(ref_dot, dtype=float)
        if not self.initialized:  # until the first commit the state follows the sample at t0,
            self._initialize(eta, eta_dot, ref, ref_dot)  # whatever a master evaluated before
        X = self.X
        first = not self.transmissions.any()
        time_triggered = self.p.trigger == "time"
        out_u = np.empty(6)
        events = np.empty(6, dtype=bool)
        v1 = np.empty(6); alpha1 = np.empty(6); zeta2 = np.empty(6); alpha2 = np.empty(6); beta = np.empty(6)

        # position subsystem, eqs. (18)-(27)
        res = self._laws(X, POS, eta, eta_dot, ref[1:], ref_dot[1:])
        v1[POS], alpha1[POS], zeta2[POS], alpha2[POS], beta[POS] = res
        self._trigger(POS, beta, out_u, events, first or time_triggered)

        # position-to-attitude conversion
        u_src = out_u[POS] if self.p.attitude_reference == "transmitted" else beta[POS]
        tau_T, phi_d, theta_d = self.attitude_reference(u_src, eta[2])
        eta_d = np.array([phi_d, theta_d, ref[0], ref[1], ref[2], ref[3]])
        eta_d_dot = np.array([X[_W2][0], X[_W2][1], ref_dot[0], ref_dot[1], ref_dot[2], ref_dot[3]])

        # attitude subsystem, eqs. (4)-(17)
        S = basis_square_norm(self.fuzzy_inputs(eta_dot), self.p.fuzzy_centers, self.p.fuzzy_width)
        res = self._laws(X, ATT, eta, eta_dot, eta_d[ATT], eta_d_dot[ATT], S)
        v1[ATT], alpha1[ATT], zeta2[ATT], alpha2[ATT], beta[ATT] = res
        self._trigger(ATT, beta, out_u, events, first or time_triggered)

        return ControlOutput(t=t, u_a=out_u, events=events, beta=beta, alpha1=alpha1, alpha2=alpha2,
                             v1=v1, zeta2=zeta2, eta_d=eta_d, eta_d_dot=eta_d_dot, tau_T=tau_T,
                             fuzzy_S=S, eta=eta, eta_dot=eta_dot)

    def _trigger(self, sl, beta, out_u, events, always: bool) -> None:
        fire = transmit(beta[sl], self.u_a[sl], self.mu[sl], self.s2[sl], always)
        events[sl] = fire
        out_u[sl] = np.where(fire, beta[sl], self.u_a[sl])

    def commit(self, out: ControlOutput) -> None:
        """Latch the transmission at t_k: u_a(t) = beta(t_k) until the next event (16)/(27)."""
        self.u_a = out.u_a.copy()
        self.transmissions += out.events
        self.initialized = True

    # ------------------------------------------------------------------ state update
    def derivative(self, X, out: ControlOutput):
        """dX/dt over [t_k, t_k + h] with the sample (measurement, reference) held."""
        eta, eta_dot, eta_d = out.eta, out.eta_dot, out.eta_d
        eta_d_dot = out.eta_d_dot.copy()
        eta_d_dot[0:2] = X[_W2]
        eps1, eps2, z1, z2 = X[_EPS1], X[_EPS2], X[_Z1], X[_Z2]
        v1 = eta - eta_d
        alpha1 = -self.p1 * v1 + eta_d_dot - self.q1 * sig(v1 - z1, self.n)
        zeta2 = eta_dot - eps1 - z2
        dX = np.empty_like(X)
        scheme = self.p.scheme
        if scheme == "FTCFB":
            dX[_EPS1], dX[_EPS2] = finite_time_filter(eps1, eps2, alpha1, self.R, self.L1, self.L2)
        elif scheme == "CFB":
            dX[_EPS1], dX[_EPS2] = linear_filter(eps1, eps2, alpha1, self.R, self.L1, self.L2)
        else:
            dX[_EPS1] = first_order_filter(eps1, alpha1, self.R)
            dX[_EPS2] = 0.0
        if scheme == "DSC":  # no error compensation: z stays 0
            dX[_Z1] = 0.0
            dX[_Z2] = 0.0
        else:  # eqs. (6), (12), (19), (23)
            dX[_Z1] = -self.p1 * z1 + z2 + (eps1 - alpha1) - self.r1 * sig(z1, self.n)
            dX[_Z2] = -self.p2 * z2 - z1 - self.r2 * sig(z2, self.n)
        dX[_LAM] = self.k1 * self.gi * zeta2 - self.l1 * X[_LAM]  # eqs. (13), (24)
        dX[_GAM] = self.k2 * zeta2[ATT] ** 2 * out.fuzzy_S / (2.0 * self.h ** 2) - self.l2 * X[_GAM]  # eq. (14)
        P = self.p
        dX[_W1], dX[_W2] = finite_time_filter(X[_W1], X[_W2], eta_d[0:2], P.R_d, P.L1_d, P.L2_d)
        return dX

    def advance(self, t: float, h: float, out: ControlOutput) -> None:
        """Integrate the controller state over [t, t + h] (RK4, n_sub sub-steps)."""
        n = self.p.n_sub
        dt = h / n
        X = self.X
        f = self.derivative
        for _ in range(n):
            k1 = f(X, out)
            k2 = f(X + 0.5 * dt * k1, out)
            k3 = f(X + 0.5 * dt * k2, out)
            k4 = f(X + dt * k3, out)
            X = X + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.X = X

    def step(self, t: float, h: float, eta, eta_dot, ref, ref_dot) -> ControlOutput:
        """evaluate + commit + advance: one sampling period of the controller."""
        out = self.evaluate(t, eta, eta_dot, ref, ref_dot)
        self.commit(out)
        self.advance(t, h, out)
        return out

    # ------------------------------------------------------------------ views
    @property
    def Lambda_hat(self) -> np.ndarray:
        return self.X[_LAM].copy()

    @property
    def Gamma_hat(self) -> np.ndarray:
        return self.X[_GAM].copy()
