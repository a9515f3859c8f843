"""Quadrotor dynamics with actuator faults and disturbances, eqs. (1)-(3) of the paper.

State x (12): eta = (phi, theta, psi, z, x, y) [rad, m], then eta_dot [rad/s, m/s].

Inputs, per form:
- "rigid_body" (eq. 1 with the faults of eq. 3): total thrust tau_T [N] and tau_phi, tau_theta [N]
  (eq. 1 multiplies them by the arm a), tau_psi [N m]. The translational channels see the
  gravity-compensated force components u4..u6 of eq. (3), computed from the real attitude.
- "channel" (eqs. 2-3 taken channel by channel): the torques as above, and the virtual forces
  u4..u6 [N] drive translation directly, whatever the attitude.

In both forms each channel applies u_f = rho*u + b(t) (eqs. 2-3). Pure Python floats: for a
12-state system this is several times faster than small NumPy arrays.
"""
from __future__ import annotations

import math

from .parameters import N_CHANNELS, PlantParameters


class Plant:
    """Fixed-step RK4 integrator of eqs. (1)-(3) with zero-order-hold inputs."""

    def __init__(self, params: PlantParameters) -> None:
        self.p = params
        self.g_i = params.g_i
        self.x = list(params.eta0) + list(params.eta_dot0)
        self.u_f = [0.0] * N_CHANNELS  # faulted channel inputs u_f last applied [N, N m]
        self.b = [0.0] * N_CHANNELS  # bias values at the current time [N, N m]
        self.t = 0.0

    # --- fault and disturbance signals (Sect. 5, Table 1) ---
    def rho_at(self, i: int, t: float) -> float:
        return self.p.rho[i] if t >= self.p.t_rho[i] else 1.0

    def bias(self, i: int, t: float) -> float:
        p = self.p
        if t < p.b_onset[i]:
            return 0.0
        return p.b_amp[i] * math.sin(p.b_freq[i] * t + p.b_phase[i])

    def disturbance(self, i: int, t: float) -> float:
        p = self.p
        if p.d_scale == 0.0:
            return 0.0
        return p.d_scale * math.sin(math.pi * t / p.d_div[i] + p.d_phase[i])

    # --- actuator commands to channel inputs ---
    def saturate(self, tau_T: float, torques: tuple[float, float, float]) -> tuple[float, list[float]]:
        """Physical limits: thrust in [tau_T_min, tau_T_max], torques in +-torque_max."""
        p = self.p
        T = min(max(tau_T, p.tau_T_min), p.tau_T_max)
        tm = p.torque_max
        return T, [min(max(q, -tm), tm) for q in torques]

    def channel_inputs(self, x: list[float], T: float, torques: list[float], u_virtual) -> list[float]:
        """Commanded (fault-free) channel inputs u_1..u_6 of eqs. (2)-(3)."""
        if self.p.form == "channel":
            return [torques[0], torques[1], torques[2], u_virtual[0], u_virtual[1], u_virtual[2]]
        phi, theta, psi = x[0], x[1], x[2]
        cphi, sphi = math.cos(phi), math.sin(phi)
        cth, sth = math.cos(theta), math.sin(theta)
        cpsi, spsi = math.cos(psi), math.sin(psi)
        u4 = T * cphi * cth - self.p.m * self.p.g  # eq. (3): gravity-compensated vertical force
        u5 = T * (cphi * sth * cpsi + sphi * spsi)
        u6 = T * (cphi * sth * spsi - sphi * cpsi)
        return [torques[0], torques[1], torques[2], u4, u5, u6]

    def derivative(self, t: float, x: list[float], T: float, torques: list[float], u_virtual) -> list[float]:
        p = self.p
        u = self.channel_inputs(x, T, torques, u_virtual)
        # eqs. (2)-(3): u_f = rho*u + b
        u_f = [self.rho_at(i, t) * u[i] + self.bias(i, t) for i in range(N_CHANNELS)]
        phid, thd, psid = x[6], x[7], x[8]
        # eq. (2): attitude nonlinearity f_i (inertia coupling and rotor gyroscopic term)
        f1 = (p.Iy - p.Iz) / p.Ix * thd * psid + p.Jr / p.Ix * p.varpi_r * thd
        f2 = (p.Iz - p.Ix) / p.Iy * phid * psid - p.Jr / p.Iy * p.varpi_r * phid
        f3 = (p.Ix - p.Iy) / p.Iz * phid * thd
        f = (f1, f2, f3, 0.0, 0.0, 0.0)
        gi = self.g_i
        acc = [gi[i] * u_f[i] + f[i] + self.disturbance(i, t) for i in range(N_CHANNELS)]
        return x[6:] + acc

    def step(self, t: float, h: float, tau_T: float, torques, u_virtual=(0.0, 0.0, 0.0)) -> list[float]:
        """Advance the state from t to t + h with the inputs held (classical RK4, n_sub sub-steps)."""
        T, tq = self.saturate(tau_T, tuple(torques))
        n = self.p.n_sub
        dt = h / n
        x = self.x
        f = self.derivative
        for k in range(n):
            tk = t + k * dt
            k1 = f(tk, x, T, tq, u_virtual)
            x2 = [xi + 0.5 * dt * di for xi, di in zip(x, k1)]
            k2 = f(tk + 0.5 * dt, x2, T, tq, u_virtual)
            x3 = [xi + 0.5 * dt * di for xi, di in zip(x, k2)]
            k3 = f(tk + 0.5 * dt, x3, T, tq, u_virtual)
            x4 = [xi + dt * di for xi, di in zip(x, k3)]
            k4 = f(tk + dt, x4, T, tq, u_virtual)
            x = [xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
        self.x = x
        self.t = t + h
        self.update_outputs(self.t, tau_T, torques, u_virtual)
        return x

    def update_outputs(self, t: float, tau_T: float, torques, u_virtual=(0.0, 0.0, 0.0)) -> None:
        """Faulted inputs u_f and bias values at time t for the current state and inputs."""
        T, tq = self.saturate(tau_T, tuple(torques))
        u = self.channel_inputs(self.x, T, tq, u_virtual)
        self.b = [self.bias(i, t) for i in range(N_CHANNELS)]
        self.u_f = [self.rho_at(i, t) * u[i] + self.b[i] for i in range(N_CHANNELS)]
