"""FMI 2.0 co-simulation adapter of the event-triggered controller over controller_fmu.core.

Sampled-data semantics with direct feedthrough, so a Gauss-Seidel master has no hidden delay:
- outputs at the current communication point t_k are computed from the inputs at t_k
  (Controller.evaluate) when they are read after the inputs were set;
- fmi2DoStep(t_k, h) latches that sample's transmission (the event at t_k) and integrates the
  controller's internal dynamics over [t_k, t_k + h].
The held values u_a (and tau_T) are therefore the actuator commands for [t_k, t_k + h).

FMU state (fmi2Get/SetFMUstate, fmi2(De)SerializeFMUstate, fmu_common/state.py): the parameters
the core was built with, its X, u_a, transmission counters and initialized flag, the cached
output of the current sample, the adapter time and failure flag, plus every parameter and input.
"""
from __future__ import annotations

import dataclasses
import math
from operator import attrgetter

import numpy as np
from pythonfmu import Fmi2Slave

from fmu_common.errors import INITIALIZATION, STEP, FmiGuard, check_finite_inputs
from fmu_common.state import FmuStateMixin, array_to_plain, dataclass_from_plain, dataclass_to_plain
from fmu_common.tables import collect, parameter_vars
from fmu_common.variables import FastRealAccess, Var, register_variables

from . import kernels as K
from .core import N_STATES, ControlOutput, Controller
from .parameters import ControllerParameters
from .reference import paper_reference

CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
ATTITUDE = CHANNELS[:3]
_FORCE = ("N", "N", "N.m", "N", "N", "N")
_POS = ("rad", "rad", "rad", "m", "m", "m")
_VEL = ("rad/s", "rad/s", "rad/s", "m/s", "m/s", "m/s")
_RATE = ("1/s",) * 6

PARAMETER_DOCS = {
    "R": ("s", "finite-time command filter constant R_i, eq. (4)", CHANNELS),
    "L1": ("1", "command filter gain L_i1, eq. (4)", CHANNELS),
    "L2": ("1", "command filter gain L_i2, eq. (4)", CHANNELS),
    "p1": ("1/s", "virtual-law gain p_i1, eqs. (5), (18)", CHANNELS),
    "p2": ("1/s", "virtual-law gain p_i2, eqs. (11), (22)", CHANNELS),
    "q1": ("1", "fractional-power gain q_i1, eqs. (5), (18)", CHANNELS),
    "q2": ("1", "fractional-power gain q_i2, eqs. (11), (22)", CHANNELS),
    "r1": ("1", "error-compensation gain r_i1, eqs. (6), (19)", CHANNELS),
    "r2": ("1", "error-compensation gain r_i2, eqs. (12), (23)", CHANNELS),
    "n1": (None, "numerator of the fractional power n = n1/n2 (odd), 1/2 < n < 1"),
    "n2": (None, "denominator of the fractional power n = n1/n2 (odd)"),
    "k1": ("1", "adaptation gain k_i1 of Lambda_hat, eqs. (13), (24)", CHANNELS),
    "l1": ("1/s", "leakage l_i1 of Lambda_hat, eqs. (13), (24)", CHANNELS),
    "k2": ("1", "adaptation gain k_i2 of Gamma_hat, eq. (14)", ATTITUDE),
    "l2": ("1/s", "leakage l_i2 of Gamma_hat, eq. (14)", ATTITUDE),
    "h": ("1", "fuzzy bound constant h_i, eqs. (10), (11), (14)", ATTITUDE),
    "mu": ("1", "relative trigger threshold mu_i in (0, 1), eqs. (15)-(16)", CHANNELS),
    "kappa": ("1", "smoothing constant kappa_i of tanh in eq. (15)", CHANNELS),
    "s1": (_FORCE, "robustness term s_i1 > s_i2/(1 - mu_i), eq. (15)", CHANNELS),
    "s2": (_FORCE, "absolute trigger threshold s_i2, eq. (16)", CHANNELS),
    "rho_c": ("1", "actuator effectiveness assumed by the controller in eq. (11)", CHANNELS),
    "fuzzy_centers": ("rad/s", "centre of the Gaussian fuzzy memberships on the body rates"),
    "fuzzy_width": ("rad/s", "width of the Gaussian fuzzy memberships"),
    "m": ("kg", "mass known to the controller"),
    "g": ("m/s2", "gravitational acceleration"),
    "a": ("m", "arm length known to the controller"),
    "Ix": ("kg.m2", "roll inertia known to the controller"),
    "Iy": ("kg.m2", "pitch inertia known to the controller"),
    "Iz": ("kg.m2", "yaw inertia known to the controller"),
    "R_d": ("s", "filter constant of the phi_d/theta_d differentiator (filter of eq. 4)"),
    "L1_d": ("1", "gain L1 of the phi_d/theta_d differentiator"),
    "L2_d": ("1", "gain L2 of the phi_d/theta_d differentiator"),
    "attitude_reference": (None, "phi_d, theta_d, tau_T from 'transmitted' u_a or 'intermediate' beta; 'split': phi_d, theta_d from beta, tau_T from u_a"),
    "thrust_floor": ("1", "if > 0, u_4 + m g is kept >= thrust_floor*m*g in the conversion (0: the paper's formula)"),
    "tilt_max": ("rad", "bound on phi_d and theta_d"),
    "scheme": (None, "'FTCFB' (paper), 'CFB' or 'DSC' baseline"),
    "trigger": (None, "'event' (relative threshold, eq. 16) or 'time' (transmit every step)"),
    "n_sub": (None, "internal RK4 sub-steps per communication step"),
    # flight profile (issue 8); each default switches its mechanism off (controller_fmu/README.md)
    "beta_form": (None, "intermediate law: 'tanh' (eq. 15) or 'linear' (-(1+mu)(alpha2 + s1 tanh(zeta2 s1/kappa)))"),
    "mu_base": (None, "what the relative threshold mu multiplies: 'u_a' (eq. 16) or 'feedback' (u_a less the observer's feed-forward)"),
    "Gamma_max": ("1", "projection bound of Gamma_hat, eq. (14) (inf: none)"),
    "f_max": ("N", "per-rotor thrust limit of the actuator-aware saturation, commanded units (0: off)"),
    "k_m": ("m", "rotor yaw moment per newton of thrust, for the saturation's mixer"),
    "rotor_layout": (None, "rotor layout of the saturation's mixer: 'x' or 'plus'"),
    "thrust_keep": ("1", "share of the collective thrust kept when roll/pitch needs room, [0, 1] (0: roll/pitch first)"),
    "u_max": (_FORCE, "bound of the intermediate law beta before the trigger (0: none)", CHANNELS),
    "aw_gain": ("1", "anti-windup gain on z2 of (u_sat - u_a) and of the u_max clip, in [0, 1] (0: off)"),
    "wn_d": ("rad/s", "natural frequency of the limited command filter on phi_d, theta_d (0: off, eq. 4 differentiator)"),
    "rate_d": ("rad/s", "rate limit of the command filter on phi_d, theta_d (inf: none)"),
    "accel_d": ("rad/s2", "acceleration limit of the command filter on phi_d, theta_d (inf: none)"),
    "t_ramp": ("s", "shaped start: psi, z, x, y references blend from the initial state over t_ramp (0: off)"),
    "dob_wn": ("rad/s", "bandwidth of the disturbance observer whose estimate is fed forward into beta (0: off)", CHANNELS),
    "dob_lead": ("s", "prediction horizon of the fed-forward disturbance estimate, d_hat + dob_lead d_hat'", CHANNELS),
    "dob_ff_wn": ("rad/s", "cutoff of the first-order low-pass on the observer's innovation in the fed-forward (2/wo + dob_lead) d_hat' term (0: off)", CHANNELS),
    "dob_tau": ("s", "actuator time constant in the disturbance observer's model (0: no lag)"),
    "noise_k": ("1", "noise-aware trigger: the absolute threshold is at least noise_k times the noise sd estimated in beta (0: off, s2 as given)", CHANNELS),
    "noise_tau": ("s", "time constant of the noise-aware trigger's running estimate of the noise sd in beta"),
    "hold_slope": ("1", "first-order hold: between events the input extrapolates the last value with hold_slope times the secant of the last two transmitted values, in [0, 1] (0: zero-order hold)", CHANNELS),
    "u_switch": (_FORCE, "switching threshold: the trigger's relative band and eq. (15)'s inflation count |u| only up to u_switch (0: off)", CHANNELS),
    "band_share": ("1", "share of mu the trigger's relative band uses, in [0, 1]; eq. (15)'s inflation keeps 1 + mu (1: eqs. 16/27)", CHANNELS),
}

_MEAS = CHANNELS + tuple(f"{c}_dot" for c in CHANNELS)
_REF = ("psi_d", "z_d", "x_d", "y_d")
_REF_DOT = tuple(f"{r}_dot" for r in _REF)
INPUTS = (
    [Var(n, "input", "continuous", u, f"measured {n}", start=0.0) for n, u in zip(_MEAS, _POS + _VEL)]
    + [Var(n, "input", "continuous", u, f"reference {n}, Sect. 5", start=0.0)
       for n, u in zip(_REF, ("rad", "m", "m", "m"))]
    + [Var(n, "input", "continuous", u, f"reference derivative {n}", start=0.0)
       for n, u in zip(_REF_DOT, ("rad/s", "m/s", "m/s", "m/s"))]
)
_INPUT_NAMES = tuple(v.name for v in INPUTS)
_inputs_of = attrgetter(*_INPUT_NAMES)  # _MEAS, then _REF, then _REF_DOT
EXTRA_PARAMETERS = [
    Var("internal_reference", "parameter", "fixed", None,
        "true: generate the Sect. 5 reference internally and ignore the reference inputs",
        start=False, type="Boolean"),
]

_FT = _INPUT_NAMES  # direct feedthrough: the sample at t_k determines the outputs at t_k
OUTPUTS = (
    [Var("tau_T", "output", "continuous", "N", "total thrust command (held between events, extrapolated with hold_slope > 0; rotor-feasible with f_max > 0)", depends_on=_FT),
     Var("tau_phi", "output", "continuous", "N", "roll input u_a_1 (held; rotor-feasible with f_max > 0)", depends_on=_FT),
     Var("tau_theta", "output", "continuous", "N", "pitch input u_a_2 (held; rotor-feasible with f_max > 0)", depends_on=_FT),
     Var("tau_psi", "output", "continuous", "N.m", "yaw torque u_a_3 (held; rotor-feasible with f_max > 0)", depends_on=_FT),
     Var("phi_d", "output", "continuous", "rad", "roll reference of the attitude loop (command-filtered with wn_d > 0)", depends_on=_FT),
     Var("theta_d", "output", "continuous", "rad", "pitch reference of the attitude loop (command-filtered with wn_d > 0)", depends_on=_FT),
     Var("phi_d_raw", "output", "continuous", "rad", "desired roll of the position-to-attitude conversion, before any filter", depends_on=_FT),
     Var("theta_d_raw", "output", "continuous", "rad", "desired pitch of the position-to-attitude conversion, before any filter", depends_on=_FT)]
    + [Var(f"u_a_{i}", "output", "continuous", u, f"held channel input u_a of channel {i} ({c}), eq. (26) (extrapolated between events with hold_slope > 0)",
           depends_on=_FT) for i, (c, u) in enumerate(zip(CHANNELS, _FORCE), start=1)]
    + [Var(f"beta_{i}", "output", "continuous", u, f"intermediate law beta of channel {i} ({c}), eq. (15)",
           depends_on=_FT) for i, (c, u) in enumerate(zip(CHANNELS, _FORCE), start=1)]
    + [Var(f"v1_{i}", "output", "continuous", u, f"tracking error eta - eta_d of channel {i} ({c})",
           depends_on=_FT) for i, (c, u) in enumerate(zip(CHANNELS, _POS), start=1)]
    + [Var(f"u_sat_{i}", "output", "continuous", u, f"what the saturation and limits realise of u_a of channel {i} ({c})",
           depends_on=_FT) for i, (c, u) in enumerate(zip(CHANNELS, _FORCE), start=1)]
    + [Var(f"event_{i}", "output", "discrete", None, f"channel {i} ({c}) transmits at this sample",
           type="Boolean", depends_on=_FT) for i, c in enumerate(CHANNELS, start=1)]
    + [Var(f"n_tx_{i}", "output", "discrete", None, f"transmissions of channel {i} ({c}) up to this sample",
           type="Integer", depends_on=_FT) for i, c in enumerate(CHANNELS, start=1)]
    + [Var(f"Lambda_hat_{i}", "output", "continuous", u, f"bias estimate Lambda_hat of channel {i} ({c}), eq. (13)")
       for i, (c, u) in enumerate(zip(CHANNELS, _FORCE), start=1)]
    + [Var(f"Gamma_hat_{i}", "output", "continuous", "1", f"fuzzy weight-norm estimate Gamma_hat of channel {i} ({c}), eq. (14)")
       for i, c in enumerate(ATTITUDE, start=1)]
    + [Var(f"s2_eff_{i}", "output", "continuous", u, f"absolute trigger threshold of channel {i} ({c}) at this sample: s2, or noise_k times the noise sd estimated in beta when larger")
       for i, (c, u) in enumerate(zip(CHANNELS, _FORCE), start=1)]
)

# The Real outputs at the current sample as indices into the kernels' output buffer (ob of
# controller_fmu/kernels.py): fmi2GetReal picks them from one list made per sample
# (fmu_common/variables.py, FastRealAccess), the same values the properties below return.
REAL_BLOCK = {"tau_T": K.O_CMD, "tau_phi": K.O_CMD + 1, "tau_theta": K.O_CMD + 2, "tau_psi": K.O_CMD + 3,
              "phi_d": K.O_ETAD, "theta_d": K.O_ETAD + 1, "phi_d_raw": K.O_RAW, "theta_d_raw": K.O_RAW + 1,
              **{f"u_sat_{i + 1}": K.O_USAT + i for i in range(6)},
              **{f"u_a_{i + 1}": K.O_UA + i for i in range(6)},
              **{f"beta_{i + 1}": K.O_BETA + i for i in range(6)},
              **{f"v1_{i + 1}": K.O_V1 + i for i in range(6)}}

DEFAULT_EXPERIMENT = (0.0, 20.0, 0.001)  # s: start, stop, step of the paper's scenario (docs/DEPARTURES.md)


class EventTriggeredControllerAdapter(FmiGuard, FmuStateMixin, FastRealAccess, Fmi2Slave):
    """Adaptive finite-time command-filtered backstepping with fuzzy approximation and
    relative-threshold event-triggered transmission, eqs. (4)-(28)."""

    description = "Event-triggered adaptive finite-time fault-tolerant quadrotor controller, eqs. (4)-(28) of Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control (IJFS 2022)"
    VARIABLES = parameter_vars(ControllerParameters(), PARAMETER_DOCS) + EXTRA_PARAMETERS + INPUTS + OUTPUTS
    STATE_KIND = "quadfmu.EventTriggeredController"
    REAL_BLOCK = REAL_BLOCK

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._time = 0.0
        self._core = Controller(ControllerParameters())
        self._out = None
        register_variables(self, self.VARIABLES, on_input_set=self._mark_dirty)

    def _mark_dirty(self, _name=None) -> None:
        self._out = None

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._time = start_time

    # FMU state (fmu_common/state.py)
    def _state_snapshot(self) -> dict:
        c = self._core
        return {"params": dataclass_to_plain(c.p), "X": array_to_plain(c.X), "A": array_to_plain(c.A),
                "u_a": array_to_plain(c.u_a),
                "transmissions": array_to_plain(c.transmissions), "initialized": bool(c.initialized),
                "time": float(self._time), "out": _output_to_plain(self._out),
                "failure": self._failure, "phase": self._phase}

    def _state_restore(self, s: dict):
        core = Controller(dataclass_from_plain(ControllerParameters, s["params"]))
        X, u_a, tx = (_array(s[k]) for k in ("X", "u_a", "transmissions"))
        if X.shape != (N_STATES,) or u_a.shape != (6,) or tx.shape != (6,):
            raise ValueError("controller state arrays have the wrong shape")
        core.X, core.u_a, core.transmissions = X, u_a, tx
        if "A" in s:
            A = _array(s["A"])
            if A.shape != (K.N_AUX,):
                raise ValueError("controller state arrays have the wrong shape")
            core.A = A
        core.initialized = bool(s["initialized"])
        out = _output_from_plain(s["out"])

        def install():
            self._core = core
            self._time = float(s["time"])
            self._out = out
            self._failure = s["failure"]
            self._phase = s.get("phase", STEP)
        return install

    def exit_initialization_mode(self):
        params = _collect_parameters(self)  # raises ValueError naming the parameter
        self._core = Controller(params)
        self._out = None

    def _sample(self, t: float):
        u = _inputs_of(self)
        if self.internal_reference:
            ref, ref_dot = paper_reference(t)
        else:
            ref, ref_dot = u[12:16], u[16:20]
        return u[:6], u[6:12], ref, ref_dot

    def _real_block(self):
        out = self.output()
        if out is not self.__dict__.get("_block_of"):
            ob = getattr(out, "_ob", None)  # a _KernelOutput; a ControlOutput of a restored state is packed
            if ob is None:
                ob = self._core._native(out)[0]
            self._block = ob.tolist() if isinstance(ob, np.ndarray) else [float(v) for v in ob]
            self._block_of = out
        return self._block

    def output(self):
        """The control output at the current communication point (cached until an input changes).
        In initialization mode it is computed with the parameters set so far, so a master that
        propagates initial values hands the plant the first command it will get (the plant FMU
        starts its motors in steady state for it); with parameters not yet valid, with the
        defaults (fmi2ExitInitializationMode then names the bad one)."""
        out = self._out
        if self._phase == INITIALIZATION and self._parameters_changed():
            out = None
        if out is None:
            eta, eta_dot, ref, ref_dot = self._sample(self._time)
            out = self._out = self._core.evaluate(self._time, eta, eta_dot, ref, ref_dot)
        return out

    def _parameters_changed(self) -> bool:
        """In initialization mode: rebuild the core if a parameter changed since the last output
        (a parameter set does not clear the output cache; the values are compared instead)."""
        key = tuple(getattr(self, v.attr) for v in _PARAMETERS)
        if key == self.__dict__.get("_init_key"):
            return False
        self._init_key = key
        try:
            self._core = Controller(_collect_parameters(self))
        except ValueError:
            self._core = Controller(ControllerParameters())
        return True

    def do_step(self, current_time, step_size):
        # the setters refuse a non-finite input already; this covers inputs restored with a state
        # (a finite sum: every input is finite; else name the first)
        if not math.isfinite(sum(_inputs_of(self))):
            check_finite_inputs(self, _INPUT_NAMES, current_time)
        # the cached output was computed at self._time with the current inputs; the master's
        # t_k = t0 + k*h and our t + h may differ in the last bit, which is no new sample
        if self._out is None or abs(self._out.t - current_time) > 1e-9 * max(1.0, abs(current_time)):
            self._time = current_time
            self._out = None
        out = self.output()
        self._core.commit(out)
        self._core.advance(current_time, step_size, out)
        self._time = current_time + step_size
        self._out = None
        return True


def _array(d: dict) -> np.ndarray:
    return np.array(d["data"], dtype=np.dtype(d["dtype"])).reshape(d["shape"])


def _output_to_plain(out):
    if out is None:
        return None
    return {f.name: (array_to_plain(v) if isinstance(v, np.ndarray) else float(v))
            for f in dataclasses.fields(out) for v in (getattr(out, f.name),)}


def _output_from_plain(d):
    if d is None:
        return None
    return ControlOutput(**{k: (_array(v) if isinstance(v, dict) else float(v)) for k, v in d.items()})


_PARAMETERS = [v for v in EventTriggeredControllerAdapter.VARIABLES if v.causality == "parameter"]


def _collect_parameters(slave) -> ControllerParameters:
    return collect(ControllerParameters, slave, PARAMETER_DOCS)


# Outputs at the current sample, each one function of the cached ControlOutput (fmi2GetReal
# calls these once per variable, so they are kept to one call each).
_GETTERS = {
    "tau_T": lambda self: self.output().u_cmd[0],
    "tau_phi": lambda self: self.output().u_cmd[1],
    "tau_theta": lambda self: self.output().u_cmd[2],
    "tau_psi": lambda self: self.output().u_cmd[3],
    "phi_d": lambda self: self.output().eta_d[0],
    "theta_d": lambda self: self.output().eta_d[1],
    "phi_d_raw": lambda self: self.output().att_raw[0],
    "theta_d_raw": lambda self: self.output().att_raw[1],
}
for _i in range(6):
    _GETTERS[f"u_a_{_i + 1}"] = lambda self, i=_i: self.output().u_a[i]
    _GETTERS[f"beta_{_i + 1}"] = lambda self, i=_i: self.output().beta[i]
    _GETTERS[f"v1_{_i + 1}"] = lambda self, i=_i: self.output().v1[i]
    _GETTERS[f"u_sat_{_i + 1}"] = lambda self, i=_i: self.output().u_sat[i]
    _GETTERS[f"event_{_i + 1}"] = lambda self, i=_i: bool(self.output().events[i])
    _GETTERS[f"n_tx_{_i + 1}"] = lambda self, i=_i: int(self._core.transmissions[i] + self.output().events[i])
for _name, _fn in _GETTERS.items():
    setattr(EventTriggeredControllerAdapter, _name, property(_fn))
for _i in range(6):
    setattr(EventTriggeredControllerAdapter, f"Lambda_hat_{_i + 1}", property(lambda self, i=_i: self._core.Lambda_hat[i]))
for _i in range(3):
    setattr(EventTriggeredControllerAdapter, f"Gamma_hat_{_i + 1}", property(lambda self, i=_i: self._core.Gamma_hat[i]))
for _i in range(6):
    setattr(EventTriggeredControllerAdapter, f"s2_eff_{_i + 1}", property(lambda self, i=_i: self._core.trigger_s2_of(i)))
