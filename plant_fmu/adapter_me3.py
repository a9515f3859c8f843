"""FMI 3.0 Model Exchange adapter of the quadrotor plant (pythonfmu3): the host integrates it.

The same variables as the co-simulation plant (plant_fmu.adapter's table, plus `time`), and:
- continuous states: the 12 states phi .. y_dot of eqs. (1)-(3), the outputs of the same names;
  their derivatives der(phi) .. der(y_dot) are Plant.derivative at the host's time, for the
  inputs as the host last set them, after the physical limits (Plant.saturate);
- time events: the fault onsets t_rho_i and b_onset_i (rho and b jump there), announced through
  fmi3UpdateDiscreteStates' nextEventTime so that the host's integrator stops at each;
- outputs u_f_i and b_i at the host's time and state, as in co-simulation.
With actuation = "rotors" (the physical vehicle): four more continuous states, the motor thrusts
s_1..s_4 [N] with der(s_j) = (c_j - s_j)/tau_motor until t_stuck_j, 0 from then on (kernels.
derivative_rotors, the co-simulation plant's code); c_j is the mixer (kernels.mix) applied to the
inputs the host holds; the per-rotor onsets t_rho_r_j, t_b_r_j, t_stuck_j are time events too;
f_1..f_4 and mixer_saturated as in co-simulation. pythonfmu3 fixes the number of continuous states
at build time, so s_1..s_4 are states for "channel" too, held at 0 with zero derivative.
The measured outputs phi_m .. y_dot_m are the states (measurement noise, sd_eta_i / sd_eta_dot_i
> 0, is refused at fmi3ExitInitializationMode). Refused there too: tau_motor = 0 with a stuck motor (without lag the
co-simulation plant samples the command at its sub-steps up to t_stuck; no continuous state does
that). No FMU state: pythonfmu3 would need the host's time in it, and the co-simulation plant has it.
"""
from __future__ import annotations

import math
import types

from pythonfmu3 import Float64, Fmi3SlaveBase, Fmi3UpdateDiscreteStatesResult, ModelExchange
from pythonfmu3.unit import Unit
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Variability

from fmu_common.fmi3 import Fmi3Access, Fmi3Guard, register_variables3, share_behaviour
from fmu_common.variables import Var

from . import adapter as fmi2
from .dynamics import Plant
from .parameters import N_ROTORS, PlantParameters

MOTORS = tuple(f"s_{j}" for j in range(1, N_ROTORS + 1))
MOTOR_VARIABLES = tuple(Var(n, "output", "continuous", "N", f"motor thrust of rotor {j} (actuation 'rotors': the "
                            "first-order lag state, frozen from t_stuck; 'channel': 0, zero derivative)")
                        for j, n in enumerate(MOTORS, 1))
STATES = fmi2.STATE_NAMES + MOTORS
_UNITS = {**{v.name: v.unit for v in fmi2.OUTPUTS}, **{n: "N" for n in MOTORS}}
_DER_UNIT = {"rad": "rad/s", "m": "m/s", "rad/s": "rad/s2", "m/s": "m/s2", "N": "N/s"}
DERIVATIVES = tuple((f"der({s})", s) for s in STATES)
_N_RIGID = len(fmi2.STATE_NAMES)
_EVENT_TOL = 1e-12  # s: an onset within this of the current time has been handled


def _init(self, **kwargs):
    super(QuadrotorPlantME3, self).__init__(**kwargs)
    self.time = 0.0
    self._plant = Plant(PlantParameters())
    self._stale = True
    self._publish_state()  # first, as in the FMI 2.0 __init__: the state outputs read the block
    register_variables3(self, self.VARIABLES, on_input_set=self._mark_stale, time=lambda: self.time)
    names = {v.name: vr for vr, v in self.vars.items()}
    for i, (der, state) in enumerate(DERIVATIVES):
        sv = Float64(der, causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                     initial=Fmi3Initial.calculated, derivative=names[state], unit=_DER_UNIT[_UNITS[state]],
                     description=f"time derivative of the state {state}, "
                                 + ("the motor lag (0 for actuation 'channel')" if state in MOTORS else "eqs. (1)-(3)"),
                     getter=lambda i=i: self.get_continuous_state_derivatives()[i])
        self.register_variable(sv)
        sv.setter = None
    self.register_units([Unit("N/s", kg=1, m=1, s=-3)])  # der(s_j); not a unit of the co-simulation table


def _exit_initialization_mode(self):
    for name in ("sd_eta", "sd_eta_dot"):
        for i in range(1, 7):
            v = getattr(self, f"{name}_{i}")
            if v != 0.0:
                raise ValueError(f"parameter {name}_{i} = {v!r} is not supported by the Model Exchange plant "
                                 "(valid: 0; measurement noise is drawn at communication points, which Model "
                                 "Exchange has not: use QuadrotorPlant_fmi3.fmu)")
    if self.actuation == "rotors" and self.tau_motor == 0.0:
        for j in range(1, N_ROTORS + 1):
            t = getattr(self, f"t_stuck_{j}")
            if t < 1e300:
                raise ValueError(f"parameter t_stuck_{j} = {t!r} s with tau_motor = 0 is not supported by the Model "
                                 f"Exchange plant (valid: t_stuck_{j} = 1e300, never, or tau_motor > 0; "
                                 "use QuadrotorPlant_fmi3.fmu)")
    _cs_exit(self)  # with rotors: the motors start in steady state for the first command (start_rotors)
    self._motors_follow = False  # the integrator owns the motor states from here (no first step)
    self._plant.t = self.time
    self._stale = True


def get_continuous_states(self):
    pl = self._plant
    return pl.x + (pl.s if pl.rotors else [0.0] * N_ROTORS)


def set_continuous_states(self, values):
    values = list(values)
    self._plant.x = values[:_N_RIGID]
    if self._plant.rotors:
        self._plant.s = values[_N_RIGID:]
    self._publish_state()
    self._stale = True


def get_continuous_state_derivatives(self):
    pl = self._plant
    T, torques = pl.saturate(self.tau_T, self._torques())
    if pl.rotors:  # Plant.derivative mixes the (saturated) inputs, as a co-simulation step does
        return pl.derivative(self.time, pl.x + pl.s, T, torques, self._virtual())
    return pl.derivative(self.time, pl.x, T, torques, self._virtual()) + [0.0] * N_ROTORS


def get_number_of_continuous_states(self):
    return len(STATES)


def _motor_state(j):
    return property(lambda self: self._plant.s[j] if self._plant.rotors else 0.0)


def set_time(self, time):
    self.time = float(time)
    self._plant.t = self.time
    self._stale = True


def update_discrete_states(self):
    """No discrete state; the next fault onset after the current time, if any."""
    p = self._plant.p
    onsets = (*p.t_rho, *p.b_onset) + ((*p.t_rho_r, *p.t_b_r, *p.t_stuck) if self._plant.rotors else ())
    later = [t for t in onsets
             if t > self.time + _EVENT_TOL * max(1.0, abs(self.time)) and math.isfinite(t) and t < 1e300]
    self._publish_state()  # b may have jumped at an onset
    self._stale = True
    if later:
        return Fmi3UpdateDiscreteStatesResult(nextEventTimeDefined=True, nextEventTime=min(later))
    return Fmi3UpdateDiscreteStatesResult()


def _bias(i):
    return property(lambda self: self._plant.bias(i, self.time))  # b_i at the host's time


_shared = share_behaviour(fmi2.QuadrotorPlantAdapter, skip=("__init__", "do_step", "setup_experiment",
                                                              "_state_snapshot", "_state_restore"))
_cs_exit = _shared.pop("exit_initialization_mode")

QuadrotorPlantME3 = types.new_class(
    "QuadrotorPlantME3", (Fmi3Guard, Fmi3Access, Fmi3SlaveBase, ModelExchange),
    exec_body=lambda ns: ns.update(
        _shared, __init__=_init, exit_initialization_mode=_exit_initialization_mode,
        get_continuous_states=get_continuous_states, set_continuous_states=set_continuous_states,
        get_continuous_state_derivatives=get_continuous_state_derivatives,
        get_number_of_continuous_states=get_number_of_continuous_states, set_time=set_time,
        update_discrete_states=update_discrete_states, DERIVATIVES=DERIVATIVES, __module__=__name__,
        VARIABLES=tuple(fmi2.QuadrotorPlantAdapter.VARIABLES) + MOTOR_VARIABLES,
        **{f"b_{i + 1}": _bias(i) for i in range(len(fmi2.CHANNELS))},
        **{n: _motor_state(j) for j, n in enumerate(MOTORS)},
        __doc__="Quadrotor with actuator faults and disturbances, eqs. (1)-(3), for the host's integrator."))
