"""Quadrotor dynamics with actuator faults and disturbances, eqs. (1)-(3) of the paper.

State x (12): eta = (phi, theta, psi, z, x, y) [rad, m], then eta_dot [rad/s, m/s].

Inputs, per form:
- "rigid_body" (eq. 1 with the faults of eq. 3): total thrust tau_T [N] and tau_phi, tau_theta [N]
  (eq. 1 multiplies them by the arm a), tau_psi [N m]. The translational channels see the
  gravity-compensated force components u4..u6 of eq. (3), computed from the real attitude.
- "channel" (eqs. 2-3 taken channel by channel): the torques as above, and the virtual forces
  u4..u6 [N] drive translation directly, whatever the attitude.

In both forms each channel applies u_f = rho*u + b(t) (eqs. 2-3). The mathematics is in
plant_fmu/kernels.py (scalar kernels, compiled by numba when it is available, plain Python
otherwise); this module holds the state and the public API, with plain Python floats and lists.
"""
from __future__ import annotations

import numpy as np

from fmu_common.accel import BACKEND, python_function

from . import kernels as K
from .parameters import N_CHANNELS, PlantParameters

_JIT = BACKEND == "numba"
_py = {name: python_function(getattr(K, name))
       for name in ("rho_at", "bias", "disturbance", "saturate", "channel_inputs", "derivative")}


def _inputs(tau_T, torques, u_virtual) -> tuple:
    if len(torques) != 3 or len(u_virtual) != 3:
        raise ValueError(f"the plant needs 3 torques and 3 virtual forces; got {len(torques)} and {len(u_virtual)}")
    return (tau_T, *torques, *u_virtual)


class Plant:
    """Fixed-step RK4 integrator of eqs. (1)-(3) with zero-order-hold inputs.

    x (12 states), u_f and b (6 channels) read as fresh lists of floats; assigning x replaces
    the state."""

    def __init__(self, params: PlantParameters) -> None:
        self.p = params
        self.g_i = params.g_i
        P = K.pack_parameters(params)
        self._Pl = P
        if _JIT:
            self._P = np.array(P)
            self._W = np.zeros((7, K.N_X))
        else:
            self._P = P
            self._W = [[0.0] * K.N_X for _ in range(7)]
        self.x = list(params.eta0) + list(params.eta_dot0)
        self._u_f = self._new(N_CHANNELS)  # faulted channel inputs u_f last applied [N, N m]
        self._b = self._new(N_CHANNELS)  # bias values at the current time [N, N m]
        self.t = 0.0

    @staticmethod
    def _new(n: int):
        return np.zeros(n) if _JIT else [0.0] * n

    # --- state and outputs, as lists of floats ---
    @property
    def x(self) -> list[float]:
        return self._x.tolist() if _JIT else list(self._x)

    @x.setter
    def x(self, value) -> None:
        if len(value) != K.N_X:
            raise ValueError(f"the plant state x has {len(value)} entries; it needs {K.N_X}")
        self._x = np.array(value, dtype=float) if _JIT else [float(v) for v in value]

    @property
    def u_f(self) -> list[float]:
        return self._u_f.tolist() if _JIT else list(self._u_f)

    @u_f.setter
    def u_f(self, value) -> None:
        self._u_f = np.array(value, dtype=float) if _JIT else [float(v) for v in value]

    @property
    def b(self) -> list[float]:
        return self._b.tolist() if _JIT else list(self._b)

    @b.setter
    def b(self, value) -> None:
        self._b = np.array(value, dtype=float) if _JIT else [float(v) for v in value]

    # --- fault and disturbance signals (Sect. 5, Table 1) ---
    def rho_at(self, i: int, t: float) -> float:
        return _py["rho_at"](self._Pl, i, t)

    def bias(self, i: int, t: float) -> float:
        return _py["bias"](self._Pl, i, t)

    def disturbance(self, i: int, t: float) -> float:
        return _py["disturbance"](self._Pl, i, t)

    # --- actuator commands to channel inputs ---
    def saturate(self, tau_T: float, torques: tuple[float, float, float]) -> tuple[float, list[float]]:
        """Physical limits: thrust in [tau_T_min, tau_T_max], torques in +-torque_max."""
        q = [0.0] * K.N_INPUTS
        _py["saturate"](self._Pl, _inputs(tau_T, torques, (0.0, 0.0, 0.0)), q)
        return q[0], q[1:4]

    def channel_inputs(self, x: list[float], T: float, torques: list[float], u_virtual) -> list[float]:
        """Commanded (fault-free) channel inputs u_1..u_6 of eqs. (2)-(3)."""
        u = [0.0] * N_CHANNELS
        _py["channel_inputs"](self._Pl, x, _inputs(T, torques, u_virtual), u)
        return u

    def derivative(self, t: float, x: list[float], T: float, torques: list[float], u_virtual) -> list[float]:
        """dx/dt at t for already saturated inputs (T, torques) and the virtual forces."""
        dx = [0.0] * K.N_X
        _py["derivative"](self._Pl, t, x, _inputs(T, torques, u_virtual), [0.0] * N_CHANNELS, dx)
        return dx

    def step(self, t: float, h: float, tau_T: float, torques, u_virtual=(0.0, 0.0, 0.0)) -> list[float]:
        """Advance the state from t to t + h with the inputs held (classical RK4, n_sub sub-steps);
        then u_f and b at t + h for the same inputs."""
        v = (tau_T, *torques, *u_virtual)
        if len(v) != K.N_INPUTS:
            _inputs(tau_T, torques, u_virtual)  # raises, naming the lengths
        try:
            K.step(self._P, self._x, t, h, v, self._u_f, self._b, self._W)
        except TypeError:  # numba: not all floats (ints, a mix); the kernel takes floats
            if not _JIT:
                raise
            K.step(self._P, self._x, float(t), float(h), tuple(float(a) for a in v), self._u_f, self._b, self._W)
        self.t = t + h
        return self.x

    def update_outputs(self, t: float, tau_T: float, torques, u_virtual=(0.0, 0.0, 0.0)) -> None:
        """Faulted inputs u_f and bias values at time t for the current state and inputs."""
        v = _inputs(tau_T, torques, u_virtual)
        try:
            K.outputs(self._P, t, self._x, v, self._u_f, self._b, self._W)
        except TypeError:  # as in step()
            if not _JIT:
                raise
            K.outputs(self._P, float(t), self._x, tuple(float(a) for a in v), self._u_f, self._b, self._W)
