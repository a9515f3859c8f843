"""FMI 2.0 co-simulation adapter of the quadrotor plant: maps variables onto plant_fmu.dynamics.

Thin by design: parameters are collected into PlantParameters (which validates them) when the
master leaves initialization mode, and do_step calls Plant.step once. The faulted inputs u_f and
bias values b are outputs with direct feedthrough: they are computed from the current inputs
when read; so are, with actuation = "rotors", the rotor thrusts f_1..f_4 and mixer_saturated.

The measured outputs phi_m .. y_dot_m are the state plus the measurement noise
(plant_fmu/sensors.py; sd_eta_i, sd_eta_dot_i, noise_tc, noise_seed), drawn at each communication
point; with every sd at 0 they are the state.

FMU state (fmi2Get/SetFMUstate, fmi2(De)SerializeFMUstate, fmu_common/state.py): the parameters
the plant was built with, x, t, the motor thrusts s (rotors) and whether they still follow the
command (before the first step), the u_f/b/rotor-output caches and their staleness, the noise
generator and the current noise, the start time and the failure flag, plus every parameter and
input value.
"""
from __future__ import annotations

import math
from operator import attrgetter

from pythonfmu import Fmi2Slave

from fmu_common.errors import STEP, FmiGuard, check_finite_inputs
from fmu_common.state import FmuStateMixin, dataclass_from_plain, dataclass_to_plain
from fmu_common.tables import collect, parameter_vars
from fmu_common.variables import FastRealAccess, Var, register_variables

from .dynamics import Plant
from .parameters import CHANNELS, N_ROTORS, PlantParameters

_FORCE = ("N", "N", "N.m", "N", "N", "N")  # channel input units (eq. 1 scales tau_phi, tau_theta by a)
_ACC = ("rad/s2", "rad/s2", "rad/s2", "m/s2", "m/s2", "m/s2")
_POS = ("rad", "rad", "rad", "m", "m", "m")
_VEL = ("rad/s", "rad/s", "rad/s", "m/s", "m/s", "m/s")
_ROTORS = tuple(f"rotor {j}" for j in range(1, N_ROTORS + 1))

PARAMETER_DOCS = {
    "m": ("kg", "mass, Table 1"),
    "g": ("m/s2", "gravitational acceleration, Table 1"),
    "a": ("m", "arm length (centre to propeller shaft), Table 1"),
    "Ix": ("kg.m2", "roll moment of inertia, Table 1"),
    "Iy": ("kg.m2", "pitch moment of inertia, Table 1"),
    "Iz": ("kg.m2", "yaw moment of inertia, Table 1"),
    "Jr": ("kg.m2", "rotor moment of inertia, Table 1"),
    "varpi_r": ("rad/s", "net rotor speed in the gyroscopic term of eq. (1); not given, 0 = symmetric hover"),
    "rho": ("1", "actuator effectiveness rho_i in (0, 1] of u_f = rho*u + b, eqs. (2)-(3)", CHANNELS),
    "t_rho": ("s", "onset time of the loss of effectiveness", CHANNELS),
    "b_amp": (_FORCE, "bias fault amplitude, b = b_amp*sin(b_freq*t + b_phase), Sect. 5", CHANNELS),
    "b_freq": ("rad/s", "bias fault angular frequency", CHANNELS),
    "b_phase": ("rad", "bias fault phase", CHANNELS),
    "b_onset": ("s", "bias fault onset time", CHANNELS),
    "d_scale": ("1", "disturbance scale; 0 switches the Table 1 disturbances off"),
    "d_amp": (_ACC, "disturbance amplitude, d_i = d_scale*d_amp*sin(pi*t/d_div + d_phase); Table 1: 1", CHANNELS),
    "d_div": ("1", "disturbance d_i = d_scale*sin(pi*t/d_div + d_phase), Table 1", CHANNELS),
    "d_phase": ("rad", "disturbance phase (pi/2 for the cosines of Table 1)", CHANNELS),
    "tau_T_min": ("N", "lower thrust limit (rotors cannot pull)"),
    "tau_T_max": ("N", "upper thrust limit (1e300 = none)"),
    "tau_rp_max": ("N", "symmetric limit on tau_phi and tau_theta (1e300 = none)"),
    "tau_psi_max": ("N.m", "symmetric limit on tau_psi (1e300 = none)"),
    "torque_max": (None, "deprecated (N for tau_phi/tau_theta, N m for tau_psi alike): when below 1e300 it "
                         "also bounds all three torques; use tau_rp_max and tau_psi_max"),
    "actuation": (None, "'channel': the commands act as they are; 'rotors': a mixer makes four rotor thrusts "
                        "in [0, f_max] whose wrench drives eq. (1) (form 'rigid_body' only)"),
    "layout": (None, "rotor layout (actuation 'rotors'): 'x' (rotor 1 at +45 deg from body x) or 'plus' "
                     "(rotor 1 on body x); rotors 90 deg apart counter-clockwise, at distance a"),
    "f_max": ("N", "maximum thrust of one rotor (actuation 'rotors')"),
    "k_m": ("m", "rotor yaw moment per newton of thrust, sign alternating +,-,+,- (actuation 'rotors')"),
    "tau_motor": ("s", "first-order motor time constant (actuation 'rotors'; 0 = no lag)"),
    "rho_r": ("1", "rotor effectiveness in [0, 1]: thrust = clip(rho_r*s + b_r, 0, f_max)", _ROTORS),
    "t_rho_r": ("s", "onset of the rotor loss of effectiveness", _ROTORS),
    "t_stuck": ("s", "the rotor's motor thrust is frozen from this time on (1e300 = never)", _ROTORS),
    "b_r": ("N", "rotor thrust bias", _ROTORS),
    "t_b_r": ("s", "onset of the rotor thrust bias", _ROTORS),
    "form": (None, "translation model: 'rigid_body' (eq. 1, force through the attitude) or "
                   "'channel' (eq. 3, driven by the virtual forces u_4..u_6)"),
    "n_sub": (None, "RK4 sub-steps per communication step"),
    "eta0": (_POS, "initial attitude/position, Sect. 5", CHANNELS),
    "eta_dot0": (_VEL, "initial rates", CHANNELS),
    "sd_eta": (_POS, "standard deviation of the measurement noise on phi_m .. y_m (0: exact)", CHANNELS),
    "sd_eta_dot": (_VEL, "standard deviation of the measurement noise on phi_dot_m .. y_dot_m (0: exact)", CHANNELS),
    "noise_tc": ("s", "correlation time of the measurement noise, first-order Gauss-Markov (0: white, a new draw per step)"),
    "noise_seed": (None, "seed of the measurement noise (numpy PCG64)"),
}

INPUTS = [
    Var("tau_T", "input", "continuous", "N", "total thrust command tau_T, eq. (1)", start=19.6),
    Var("tau_phi", "input", "continuous", "N", "roll input tau_phi (eq. 1 multiplies it by a)", start=0.0),
    Var("tau_theta", "input", "continuous", "N", "pitch input tau_theta (eq. 1 multiplies it by a)", start=0.0),
    Var("tau_psi", "input", "continuous", "N.m", "yaw torque tau_psi, eq. (1)", start=0.0),
    Var("u_4", "input", "continuous", "N", "virtual vertical force u_4 (form='channel' only), eq. (3)", start=0.0),
    Var("u_5", "input", "continuous", "N", "virtual x force u_5 (form='channel' only), eq. (3)", start=0.0),
    Var("u_6", "input", "continuous", "N", "virtual y force u_6 (form='channel' only), eq. (3)", start=0.0),
]
_INPUT_NAMES = tuple(v.name for v in INPUTS)
_inputs_of = attrgetter(*_INPUT_NAMES)

STATE_NAMES = CHANNELS + tuple(f"{c}_dot" for c in CHANNELS)
MEASURED_NAMES = tuple(f"{n}_m" for n in STATE_NAMES)
OUTPUTS = (
    [Var(n, "output", "continuous", u, f"state {n}") for n, u in zip(STATE_NAMES, _POS + _VEL)]
    + [Var(m, "output", "continuous", u, f"measured {n}: the state plus the measurement noise (the state with sd 0)")
       for m, n, u in zip(MEASURED_NAMES, STATE_NAMES, _POS + _VEL)]
    + [Var(f"u_f_{i}", "output", "continuous", u, f"faulted input u_f = rho*u + b applied to channel {i} ({c})",
           depends_on=_INPUT_NAMES)
       for i, (c, u) in enumerate(zip(CHANNELS, _FORCE), start=1)]
    + [Var(f"b_{i}", "output", "continuous", u, f"bias fault value of channel {i} ({c})")
       for i, (c, u) in enumerate(zip(CHANNELS, _FORCE), start=1)]
    + [Var(f"f_{j}", "output", "continuous", "N", f"thrust rotor {j} produces (actuation 'rotors'; else 0)",
           depends_on=_INPUT_NAMES[:4]) for j in range(1, N_ROTORS + 1)]
    + [Var("mixer_saturated", "output", "discrete", "1", "1 when the mixer had to reduce the commanded "
           "wrench (thrust, roll/pitch or yaw) to keep every rotor in [0, f_max], or a rotor command is at 0 "
           "or f_max, else 0", depends_on=_INPUT_NAMES[:4])]
)

_B_NAMES = tuple(f"b_{i}" for i in range(1, len(CHANNELS) + 1))
# fmi2GetReal of these picks from one list made per step (fmu_common/variables.py, FastRealAccess)
REAL_BLOCK = {n: i for i, n in enumerate(STATE_NAMES + _B_NAMES + MEASURED_NAMES)}

DEFAULT_EXPERIMENT = (0.0, 20.0, 0.001)  # s: start, stop, step of the paper's scenario (docs/DEPARTURES.md)


class QuadrotorPlantAdapter(FmiGuard, FmuStateMixin, FastRealAccess, Fmi2Slave):
    """Quadrotor with actuator faults (loss of effectiveness, bias) and disturbances, eqs. (1)-(3)."""

    description = "Quadrotor UAV with actuator faults and disturbances, eqs. (1)-(3) of Fuzzy Approximation-Based Adaptive Finite-Time Tracking Control (IJFS 2022)"
    VARIABLES = parameter_vars(PlantParameters(), PARAMETER_DOCS) + INPUTS + OUTPUTS
    STATE_KIND = "quadfmu.QuadrotorPlant"
    REAL_BLOCK = REAL_BLOCK
    # what the state and bias outputs read until _publish_state runs: a registration that reads
    # every variable before it (fmu_common.fmi3, for the FMI 3.0 classes that share this one's
    # behaviour) finds them defined; a tuple, so nothing can write into this shared default
    _block = (0.0,) * len(REAL_BLOCK)
    # with rotors, until the first step the motors stay in steady state for the current command:
    # a master sets the first command after fmi2ExitInitializationMode (Gauss-Seidel) or not at all
    # in initialization mode, and the vehicle should not start from the command's start value
    _motors_follow = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._plant = Plant(PlantParameters())
        self._stale = True
        self._publish_state()  # first: the state outputs read the block (register_variables reads them)
        register_variables(self, self.VARIABLES, on_input_set=self._mark_stale)

    # outputs with direct feedthrough are properties read by the registered getters
    def _faulted(self, i: int) -> float:
        if self._stale:  # recomputed once per change of inputs or state, not per variable
            if self._motors_follow:
                self._plant.start_rotors(self.tau_T, self._torques())
            self._plant.update_outputs(self._plant.t, self.tau_T, self._torques(), self._virtual())
            self._stale = False
        return self._plant.u_f[i]

    def _rotor(self, j: int) -> float:
        if self._stale:
            self._faulted(0)
        return float(self._plant._r[j])

    def _mark_stale(self, _name=None) -> None:
        self._stale = True

    def _torques(self):
        return (self.tau_phi, self.tau_theta, self.tau_psi)

    def _virtual(self):
        return (self.u_4, self.u_5, self.u_6)

    def _publish_state(self, x=None) -> None:
        # x: the fresh list Plant.step returned (it is taken over), else read from the plant.
        # The state and bias outputs are properties on this one list (set below the class): two
        # dict updates of 18 attributes per step cost a third of the adapter's own time.
        pl = self._plant
        x = pl.x if x is None else x
        m = x[:] if pl.sensor is None else pl.measure(x)  # a copy: x grows below
        x += pl.b
        x += m
        self._block = x  # the values of REAL_BLOCK, in its order

    def _real_block(self):
        return self._block

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._start_time = start_time

    # FMU state (fmu_common/state.py); the published state outputs are restored from x
    def _state_snapshot(self) -> dict:
        pl = self._plant
        return {"params": dataclass_to_plain(pl.p), "x": list(pl.x), "t": pl.t, "s": pl.s,
                "u_f": list(pl.u_f), "b": list(pl.b), "r": pl.r, "stale": self._stale,
                "motors_follow": self._motors_follow,
                "noise": None if pl.sensor is None else pl.sensor.state(),
                "start_time": getattr(self, "_start_time", None),
                "failure": self._failure, "phase": self._phase}

    def _state_restore(self, s: dict):
        plant = Plant(dataclass_from_plain(PlantParameters, s["params"]))
        n = len(STATE_NAMES)
        n_s = N_ROTORS if plant.rotors else 0
        if (len(s["x"]) != n or len(s["u_f"]) != len(CHANNELS) or len(s["b"]) != len(CHANNELS)
                or len(s.get("s", ())) != n_s or len(s.get("r", ())) != N_ROTORS + 1):
            raise ValueError("plant state vectors have the wrong length")
        plant.x = [float(v) for v in s["x"]]
        if n_s:
            plant.s = [float(v) for v in s["s"]]
        plant.r = [float(v) for v in s["r"]]
        plant.t = float(s["t"])
        plant.u_f = [float(v) for v in s["u_f"]]
        plant.b = [float(v) for v in s["b"]]
        if (plant.sensor is None) != (s.get("noise") is None):
            raise ValueError("plant state: its measurement noise state does not match its parameters")
        if plant.sensor is not None:
            plant.sensor.restore(s["noise"])

        def install():
            self._plant = plant
            self._stale = bool(s["stale"])
            self._motors_follow = bool(s.get("motors_follow", False))
            if s["start_time"] is None:
                self.__dict__.pop("_start_time", None)
            else:
                self._start_time = float(s["start_time"])
            self._failure = s["failure"]
            self._phase = s.get("phase", STEP)
            self._publish_state()
        return install

    def exit_initialization_mode(self):
        params = collect(PlantParameters, self, PARAMETER_DOCS)  # raises ValueError naming the parameter
        self._plant = Plant(params)
        self._plant.t = getattr(self, "_start_time", 0.0)
        if self._plant.rotors:  # the motors start in steady state for the first command
            self._plant.start_rotors(self.tau_T, self._torques())
        self._motors_follow = self._plant.rotors
        # u_f and b at t0 for the current inputs; later input changes mark them stale
        self._plant.update_outputs(self._plant.t, self.tau_T, self._torques(), self._virtual())
        self._stale = False
        self._publish_state()

    def do_step(self, current_time, step_size):
        u = _inputs_of(self)
        if not math.isfinite(sum(u)):  # a finite sum: every input is finite; else name the first
            check_finite_inputs(self, _INPUT_NAMES, current_time)
        if self._motors_follow:  # the first step: from steady state for its command
            self._plant.start_rotors(u[0], u[1:4])
            self._motors_follow = False
        x = self._plant.step(current_time, step_size, u[0], u[1:4], u[4:7])
        if not math.isfinite(sum(x)):
            for name, v in zip(STATE_NAMES, x):
                if not math.isfinite(v):
                    raise ArithmeticError(f"plant state {name} became {v!r} in the step from t = {current_time:g} s")
        self._publish_state(x)  # Plant.step left u_f and b at t + h for the current inputs
        self._stale = False
        return True


# the state and bias outputs read the block (_publish_state); the setter only takes a state saved
# by a build that kept them as attributes (fmu_common/state.py sets its variables, then the
# restore publishes the block again)
for _name, _k in REAL_BLOCK.items():
    setattr(QuadrotorPlantAdapter, _name, property(lambda self, k=_k: self._block[k],
                                                   lambda self, v, k=_k: self._block.__setitem__(k, v)))
for _i in range(6):
    setattr(QuadrotorPlantAdapter, f"u_f_{_i + 1}", property(lambda self, i=_i: self._faulted(i)))
for _j in range(N_ROTORS):
    setattr(QuadrotorPlantAdapter, f"f_{_j + 1}", property(lambda self, j=_j: self._rotor(j)))
QuadrotorPlantAdapter.mixer_saturated = property(lambda self: self._rotor(N_ROTORS))
