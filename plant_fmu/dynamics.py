"""Quadrotor dynamics with actuator faults and disturbances, eqs. (1)-(3) of the paper.

State x (12): eta = (phi, theta, psi, z, x, y) [rad, m], then eta_dot [rad/s, m/s].

Inputs, per form:
- "rigid_body" (eq. 1 with the faults of eq. 3): total thrust tau_T [N] and tau_phi, tau_theta [N]
  (eq. 1 multiplies them by the arm a), tau_psi [N m]. The translational channels see the
  gravity-compensated force components u4..u6 of eq. (3), computed from the real attitude.
- "channel" (eqs. 2-3 taken channel by channel): the torques as above, and the virtual forces
  u4..u6 [N] drive translation directly, whatever the attitude.

actuation = "rotors" (with form "rigid_body" only): tau_T, tau_phi, tau_theta, tau_psi go through
a mixer to four rotor thrusts in [0, f_max] (optional first-order motor lag, per-rotor faults),
and the wrench of the thrusts produced drives eq. (1); four motor thrusts join the state.

measured: the state as the sensors report it (plant_fmu/sensors.py), the state itself unless a
measurement noise sd is set; a new draw at construction (t0) and at the end of every step.

In both forms each channel applies u_f = rho*u + b(t) (eqs. 2-3). The mathematics is in
plant_fmu/kernels.py (scalar kernels, compiled by numba when it is available, plain Python
otherwise); this module holds the state and the public API, with plain Python floats and lists.
"""
from __future__ import annotations

import numpy as np

from fmu_common.accel import BACKEND, python_function

from . import kernels as K
from .parameters import N_CHANNELS, N_ROTORS, PlantParameters
from .sensors import NoiseSampler

_JIT = BACKEND == "numba"
_py = {name: python_function(getattr(K, name))
       for name in ("rho_at", "bias", "disturbance", "saturate", "channel_inputs", "derivative", "derivative_rotors", "mix",
                    "rotor_thrusts", "rotor_wrench")}


def _inputs(tau_T, torques, u_virtual) -> tuple:
    if len(torques) != 3 or len(u_virtual) != 3:
        raise ValueError(f"the plant needs 3 torques and 3 virtual forces; got {len(torques)} and {len(u_virtual)}")
    return (tau_T, *torques, *u_virtual)


class Plant:
    """Fixed-step RK4 integrator of eqs. (1)-(3) with zero-order-hold inputs.

    x (12 states), u_f and b (6 channels) read as fresh lists of floats; assigning x replaces
    the state. With actuation = "rotors": s (the 4 motor thrusts [N], part of the state), f (the
    4 thrusts produced [N]) and mixer_saturated (1.0 when the mixer reduced the command)."""

    def __init__(self, params: PlantParameters) -> None:
        self.p = params
        self.g_i = params.g_i
        self.rotors = params.actuation == "rotors"
        self._k_step, self._k_outputs = (K.step_rotors, K.outputs_rotors) if self.rotors else (K.step, K.outputs)
        P = K.pack_parameters(params)
        self._Pl = P
        if _JIT:
            self._P = np.array(P)
            self._W = np.zeros((K.N_W, K.N_XR))
        else:
            self._P = P
            self._W = [[0.0] * K.N_XR for _ in range(K.N_W)]
        self._s0 = ()  # motor thrusts, after the 12 rigid-body states in the kernels' x
        if self.rotors:  # the motors start in steady state for the hover command (start_rotors)
            self._s0 = tuple(self.mix(params.m * params.g, (0.0, 0.0, 0.0))[0])
        self.x = list(params.eta0) + list(params.eta_dot0)
        self._u_f = self._new(N_CHANNELS)  # faulted channel inputs u_f last applied [N, N m]
        self._b = self._new(N_CHANNELS)  # bias values at the current time [N, N m]
        self._r = self._W[K.R_ROW]  # rotor thrusts produced [N] and the mixer flag, at the current time
        self.t = 0.0
        self.sensor = None  # measurement noise (None: the measured state is the state)
        if params.noisy:
            self.sensor = NoiseSampler(params.sd_eta + params.sd_eta_dot, params.noise_tc, params.noise_seed)
            self.sensor.first()

    @staticmethod
    def _new(n: int):
        return np.zeros(n) if _JIT else [0.0] * n

    # --- state and outputs, as lists of floats ---
    @property
    def x(self) -> list[float]:
        if self.rotors:
            return self._x[:K.N_X].tolist() if _JIT else self._x[:K.N_X]
        return self._x.tolist() if _JIT else list(self._x)

    @x.setter
    def x(self, value) -> None:
        if len(value) != K.N_X:
            raise ValueError(f"the plant state x has {len(value)} entries; it needs {K.N_X}")
        value = list(value) + list(self.s if self.rotors and hasattr(self, "_x") else self._s0)
        self._x = np.array(value, dtype=float) if _JIT else [float(v) for v in value]

    @property
    def s(self) -> list[float]:
        """Motor thrusts s_1..s_4 [N] (actuation = "rotors"; empty otherwise): the lag states, or
        without lag the thrust each motor last followed (held once stuck)."""
        return [float(v) for v in self._x[K.N_X:]]

    @s.setter
    def s(self, value) -> None:
        if not self.rotors or len(value) != N_ROTORS:
            raise ValueError(f"the motor state s has {len(value)} entries; it needs "
                             f"{N_ROTORS if self.rotors else 0} (actuation = {self.p.actuation!r})")
        for j, v in enumerate(value):
            self._x[K.N_X + j] = float(v)

    @property
    def f(self) -> list[float]:
        """Rotor thrusts f_1..f_4 [N] produced at the current time (0 without rotors)."""
        return [float(v) for v in self._r[:N_ROTORS]]

    @property
    def mixer_saturated(self) -> float:
        """1.0 when the mixer had to reduce the current command, else 0.0 (0.0 without rotors)."""
        return float(self._r[N_ROTORS])

    @property
    def r(self) -> list[float]:
        """f_1..f_4 and mixer_saturated, as one list (the FMU state keeps it)."""
        return [float(v) for v in self._r[:K.N_R]]

    @r.setter
    def r(self, value) -> None:
        if len(value) != K.N_R:
            raise ValueError(f"the rotor outputs have {len(value)} entries; they need {K.N_R}")
        for j, v in enumerate(value):
            self._r[j] = float(v)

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
        """dx/dt at t for already saturated inputs (T, torques) and the virtual forces. Rotors: x
        has the 4 motor thrusts after the 12 states, and so has dx."""
        n = K.N_XR if self.rotors else K.N_X
        if len(x) != n:
            raise ValueError(f"the state x has {len(x)} entries; it needs {n}")
        dx = [0.0] * n
        v = _inputs(T, torques, u_virtual)
        if self.rotors:
            rc = [0.0] * 8
            _py["mix"](self._Pl, v, rc)
            _py["derivative_rotors"](self._Pl, t, x, [0.0] * N_CHANNELS, dx, rc, [0.0] * K.N_INPUTS)
        else:
            _py["derivative"](self._Pl, t, x, v, [0.0] * N_CHANNELS, dx)
        return dx

    # --- rotors (actuation = "rotors") ---
    def mix(self, tau_T: float, torques) -> tuple[list[float], bool]:
        """The mixer alone: rotor thrust commands c_1..c_4 [N] for the commands (after the channel
        limits), and whether it had to reduce the commanded wrench (kernels.mix)."""
        q = [0.0] * K.N_INPUTS
        _py["saturate"](self._Pl, _inputs(tau_T, torques, (0.0, 0.0, 0.0)), q)
        c = [0.0] * 8
        sat = _py["mix"](self._Pl, q, c)
        return c[:N_ROTORS], sat == 1.0

    def wrench(self, f) -> list[float]:
        """(T [N], tau_phi [N], tau_theta [N], tau_psi [N m]) of eq. (1) made by rotor thrusts f."""
        w = [0.0] * K.N_INPUTS
        _py["rotor_wrench"](self._Pl, [0.0] * 4 + [float(v) for v in f], w)
        return w[:4]

    def start_rotors(self, tau_T: float, torques) -> None:
        """Motors in steady state for this command: s_j = the mixer's c_j (actuation = "rotors")."""
        self.s = self.mix(tau_T, torques)[0]

    def step(self, t: float, h: float, tau_T: float, torques, u_virtual=(0.0, 0.0, 0.0)) -> list[float]:
        """Advance the state from t to t + h with the inputs held (classical RK4, n_sub sub-steps);
        then u_f and b at t + h for the same inputs."""
        v = (tau_T, *torques, *u_virtual)
        if len(v) != K.N_INPUTS:
            _inputs(tau_T, torques, u_virtual)  # raises, naming the lengths
        try:
            self._k_step(self._P, self._x, t, h, v, self._u_f, self._b, self._W)
        except TypeError:  # numba: not all floats (ints, a mix); the kernel takes floats
            if not _JIT:
                raise
            self._k_step(self._P, self._x, float(t), float(h), tuple(float(a) for a in v), self._u_f, self._b, self._W)
        self.t = t + h
        if self.sensor is not None:
            self.sensor.next(h)
        return self.x

    @property
    def measured(self) -> list[float]:
        """The 12 states as measured at the current time: x plus the current noise."""
        return self.measure(self.x)

    def measure(self, x: list[float]) -> list[float]:
        """x (the current state, already read) as measured: x itself without noise."""
        if self.sensor is None:
            return x
        return (np.array(x) + self.sensor.n).tolist()

    def update_outputs(self, t: float, tau_T: float, torques, u_virtual=(0.0, 0.0, 0.0)) -> None:
        """Faulted inputs u_f and bias values (with rotors: f and the mixer flag) at time t for the
        current state and inputs."""
        v = _inputs(tau_T, torques, u_virtual)
        try:
            self._k_outputs(self._P, t, self._x, v, self._u_f, self._b, self._W)
        except TypeError:  # as in step()
            if not _JIT:
                raise
            self._k_outputs(self._P, float(t), self._x, tuple(float(a) for a in v), self._u_f, self._b, self._W)
