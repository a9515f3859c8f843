"""Event-triggered adaptive finite-time command-filtered backstepping controller (FTCFB).

Paper: "Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control for a Quadrotor UAV
with Actuator Faults", Int. J. Fuzzy Systems (2022), Sect. 3, eqs. (4)-(28); the reading of the
OCR-garbled eq. (11) follows the reading in controller_fmu/README.md.

Channels i = 1..6 = (phi, theta, psi, z, x, y) are NumPy arrays of length 6 at this interface.
The mathematics is in controller_fmu/kernels.py (scalar kernels, compiled by numba when it is
available, plain Python otherwise); this module holds the state and the public API. A
sampled-data implementation in the manner of python-control's adaptive examples:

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

from dataclasses import dataclass, field

import numpy as np

from fmu_common.accel import BACKEND, python_function

from . import kernels as K
from .parameters import ControllerParameters

ATT = slice(0, 3)
POS = slice(3, 6)
# layout of the continuous state vector X (kernels.py)
_EPS1, _EPS2, _Z1, _Z2, _LAM = (slice(6 * k, 6 * k + 6) for k in range(5))
_GAM = slice(30, 33)
_W1, _W2 = slice(33, 35), slice(35, 37)
_DV, _DH, _DU = slice(37, 43), slice(43, 49), slice(49, 55)
N_STATES = K.N_STATES
_JIT = BACKEND == "numba"
# ControlOutput fields held in the kernels' output buffer, in field order
_VIEWS = (("u_a", K.O_UA), ("beta", K.O_BETA), ("alpha1", K.O_A1), ("alpha2", K.O_A2), ("v1", K.O_V1),
          ("zeta2", K.O_Z2), ("eta_d", K.O_ETAD), ("eta_d_dot", K.O_ETADD), ("eta", K.O_ETA),
          ("eta_dot", K.O_ETADOT))
# flight-profile fields: (name, offset, length)
_FLIGHT_VIEWS = (("u_sat", K.O_USAT, 6), ("u_cmd", K.O_CMD, 4), ("att_raw", K.O_RAW, 2),
                 ("beta_clip", K.O_BCLIP, 6), ("u_app", K.O_UAPP, 6))
_derivative = python_function(K.derivative)
_attitude_reference = python_function(K.attitude_reference)
_absolute_threshold = python_function(K.absolute_threshold)


@dataclass
class ControlOutput:
    """Everything the controller computes at a sample time t_k.

    evaluate() returns a _KernelOutput: the same fields, as views of the kernels' output buffer
    made on first access (a host reads two or three of them per step); commit() and advance()
    read that buffer. A ControlOutput built by hand (e.g. a restored FMU state) is packed into
    one."""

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
    # flight profile (issue 8); with its mechanisms off, u_sat = u_a, u_cmd = (tau_T, u_a_1..3)
    # and att_raw = eta_d[:2]
    u_sat: np.ndarray  # per channel, what the actuators and limits realise of u_a
    u_cmd: np.ndarray  # commands sent: tau_T [N], tau_phi, tau_theta [N], tau_psi [N m]
    att_raw: np.ndarray  # phi_d, theta_d of the conversion, before the command filter, rad
    beta_clip: np.ndarray  # beta clipped by u_max minus beta unclipped (0 with u_max = inf)
    # the input the disturbance observer takes as applied: u_sat for phi, theta, psi; for z, x, y
    # the forces of the sent tau_T at the measured attitude (0 with every dob_wn = 0)
    u_app: np.ndarray = field(default_factory=lambda: np.zeros(6))


class _View:
    """Non-data descriptor: the field as a view of the output buffer, made once, then a plain
    instance attribute."""

    def __init__(self, name: str, start: int, stop: int):
        self.name, self.start, self.stop = name, start, stop

    def __get__(self, obj, cls=None):
        if obj is None:
            return self
        v = obj.__dict__[self.name] = obj._array()[self.start:self.stop]
        return v


class _TauT:
    def __get__(self, obj, cls=None):
        if obj is None:
            return self
        v = obj.__dict__["tau_T"] = float(obj._ob[K.O_TAU])
        return v


class _KernelOutput(ControlOutput):
    """A ControlOutput over the kernels' buffers ob (floats) and ev (event flags)."""

    for _name, _off in _VIEWS:
        locals()[_name] = _View(_name, _off, _off + 6)
    fuzzy_S = _View("fuzzy_S", K.O_S, K.O_S + 3)
    for _name, _off, _len in _FLIGHT_VIEWS:
        locals()[_name] = _View(_name, _off, _off + _len)
    tau_T = _TauT()
    del _name, _off, _len

    def __init__(self, t: float, ob, ev) -> None:  # noqa: D107 - not the dataclass __init__
        self.t = t
        self._ob = ob
        self._ev = ev
        self.events = ev if _JIT else np.array(ev, dtype=bool)

    def _array(self) -> np.ndarray:
        if _JIT:
            return self._ob
        a = self.__dict__.get("_arr")
        if a is None:
            a = self._arr = np.array(self._ob)
        return a


def _sample(eta, eta_dot, ref, ref_dot) -> tuple:
    if len(eta) != 6 or len(eta_dot) != 6 or len(ref) != 4 or len(ref_dot) != 4:
        raise ValueError(f"the sample needs 6 eta, 6 eta_dot, 4 ref (psi_d, z_d, x_d, y_d) and 4 ref_dot "
                         f"values; got {len(eta)}, {len(eta_dot)}, {len(ref)} and {len(ref_dot)}")
    return (*eta, *eta_dot, *ref, *ref_dot)


class Controller:
    """State (X, u_a, transmission counters) and the evaluate / commit / advance cycle.

    X, u_a and transmissions are NumPy arrays (float, float, int64); assigning one replaces the
    state. Under numba they are the kernels' own buffers, updated in place."""

    def __init__(self, params: ControllerParameters) -> None:
        self.p = params
        self.n = params.n
        self._noise_aware = any(k > 0 for k in params.noise_k)
        self._hold_slope = any(k > 0 for k in params.hold_slope)
        P = K.pack_parameters(params)
        self._Pl = P  # plain list, for the Python-side helpers
        if _JIT:
            self._P = np.array(P)
            self._W = np.zeros((5, N_STATES))
        else:
            self._P = P
            self._W = [[0.0] * N_STATES for _ in range(5)]
        self.X = np.zeros(N_STATES)
        self.A = np.zeros(K.N_AUX)
        self.u_a = np.zeros(6)
        self.transmissions = np.zeros(6, dtype=np.int64)
        self.initialized = False

    # ------------------------------------------------------------------ state
    @property
    def X(self) -> np.ndarray:
        return self._X if _JIT else np.array(self._X)

    @X.setter
    def X(self, value) -> None:
        self._X = _buffer(value, N_STATES, "X")

    @property
    def A(self) -> np.ndarray:
        """Flight-profile constants fixed at the first sample (kernels.py: A_OFF, A_T0)."""
        return self._A if _JIT else np.array(self._A)

    @A.setter
    def A(self, value) -> None:
        self._A = _buffer(value, K.N_AUX, "A")

    @property
    def u_a(self) -> np.ndarray:
        return self._u_a if _JIT else np.array(self._u_a)

    @u_a.setter
    def u_a(self, value) -> None:
        self._u_a = _buffer(value, 6, "u_a")

    @property
    def transmissions(self) -> np.ndarray:
        return self._tx if _JIT else np.array(self._tx, dtype=np.int64)

    @transmissions.setter
    def transmissions(self, value) -> None:
        a = np.array(value, dtype=np.int64)
        if a.shape != (6,):
            raise ValueError(f"transmissions has shape {a.shape}; it needs (6,)")
        self._tx = a if _JIT else a.tolist()

    # ------------------------------------------------------------------ algebra
    def attitude_reference(self, u_pos, psi):
        """End of Sect. 3.2: (tau_T, phi_d, theta_d) from the position inputs (u4, u5, u6)."""
        return _attitude_reference(self._Pl, float(u_pos[0]), float(u_pos[1]), float(u_pos[2]), float(psi))

    def fuzzy_inputs(self, eta_dot):
        """Inputs of the three fuzzy systems: the body rates that f_1..f_3 of eq. (2) depend on."""
        pd, td, sd = eta_dot[0], eta_dot[1], eta_dot[2]
        return np.array([[td, sd], [pd, sd], [pd, td]])

    # ------------------------------------------------------------------ output function
    def evaluate(self, t: float, eta, eta_dot, ref, ref_dot) -> ControlOutput:
        """Output at sample t_k. ref = (psi_d, z_d, x_d, y_d), ref_dot their derivatives.
        Until the first commit the state follows the sample at t0, whatever a master evaluated
        before (filters start at their inputs, so there is no start-up transient)."""
        s = _sample(eta, eta_dot, ref, ref_dot)
        if _JIT:
            ob = np.empty(K.N_OUT)
            ev = np.empty(6, dtype=np.bool_)
            try:
                K.evaluate(self._P, self._X, self._A, self._u_a, self._tx, self.initialized, t, s, ob, ev)
            except TypeError:  # not all floats (ints, a mix): the kernel takes 20 floats
                s = tuple(float(v) for v in s)
                K.evaluate(self._P, self._X, self._A, self._u_a, self._tx, self.initialized, float(t), s, ob, ev)
        else:
            ob = [0.0] * K.N_OUT
            ev = [False] * 6
            K.evaluate(self._P, self._X, self._A, self._u_a, self._tx, self.initialized, t, s, ob, ev)
        return _KernelOutput(t, ob, ev)

    def _native(self, out: ControlOutput):
        """The kernel buffers (ob, ev) of out; packed from its fields if it was built by hand."""
        if type(out) is _KernelOutput:
            return out._ob, out._ev
        buf = np.zeros(K.N_OUT)
        for name, off in _VIEWS:
            buf[off:off + 6] = getattr(out, name)
        buf[K.O_S:K.O_S + 3] = out.fuzzy_S
        buf[K.O_TAU] = out.tau_T
        for name, off, n in _FLIGHT_VIEWS:
            buf[off:off + n] = getattr(out, name)
        ev = np.array(out.events, dtype=np.bool_)
        return (buf, ev) if _JIT else (buf.tolist(), ev.tolist())

    def commit(self, out: ControlOutput) -> None:
        """Latch the transmission at t_k: u_a(t) = beta(t_k) until the next event (16)/(27), or
        with hold_slope > 0 beta(t_k) plus the first-order hold's slope times (t - t_k)."""
        ob, ev = self._native(out)
        K.commit(self._u_a, self._tx, ob, ev)
        if self._hold_slope:  # the first-order hold's value and slope, before the noise estimate moves
            K.commit_hold(self._P, self._A, ob, ev, float(out.t))
        if self._noise_aware:  # the trigger's noise estimate (noise_k), at this sample's beta
            K.commit_noise(self._P, self._A, ob, float(out.t))
        self.initialized = True

    # ------------------------------------------------------------------ state update
    def derivative(self, X, out: ControlOutput):
        """dX/dt over [t_k, t_k + h] with the sample (measurement, reference) held."""
        ob, _ = self._native(out)
        dX = [0.0] * N_STATES
        _derivative(self._Pl, list(map(float, X)), list(map(float, ob)), dX)
        return np.array(dX)

    def advance(self, t: float, h: float, out: ControlOutput) -> None:
        """Integrate the controller state over [t, t + h] (RK4, n_sub sub-steps)."""
        ob, _ = self._native(out)
        K.advance(self._P, self._X, ob, float(h), self._W)

    def step(self, t: float, h: float, eta, eta_dot, ref, ref_dot) -> ControlOutput:
        """evaluate + commit + advance: one sampling period of the controller."""
        out = self.evaluate(t, eta, eta_dot, ref, ref_dot)
        self.commit(out)
        self.advance(t, h, out)
        return out

    # ------------------------------------------------------------------ views
    @property
    def Lambda_hat(self) -> np.ndarray:
        return np.array(self._X[24:30])

    @property
    def Gamma_hat(self) -> np.ndarray:
        return np.array(self._X[30:33])

    @property
    def trigger_s2(self) -> np.ndarray:
        """The trigger's absolute threshold at the next sample, N (N m for psi): s2, or with
        noise_k > 0 noise_k times the noise sd estimated in beta when that is larger."""
        return np.array([self.trigger_s2_of(i) for i in range(6)])

    def trigger_s2_of(self, i: int) -> float:
        """trigger_s2 of channel i = 0..5 alone (what the FMU output s2_eff_{i+1} reads)."""
        return float(_absolute_threshold(self._Pl, self._A, i))

    @property
    def d_hat(self) -> np.ndarray:
        """Disturbance estimates of the observer (flight profile, dob_wn), rad/s^2 and m/s^2."""
        return np.array(self._X[_DH])


def _buffer(value, n: int, name: str):
    """A state vector as the kernels hold it: a float array under numba, a list otherwise."""
    a = np.array(value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} has shape {a.shape}; it needs ({n},)")
    return a if _JIT else a.tolist()
