"""A foreign plant for the controller: the rigid body of eq. (1), coded here from the paper, with
the rotors, faults and disturbances of the physical vehicle and scenario (docs/FLIGHT.md,
issue 8). Written independently of plant_fmu/ (it imports nothing from it) so that a test can
check the controller FMU flies a model that nobody tuned it against.

Eq. (1), Euler angles eta = (phi, theta, psi, z, x, y), z up:
  phi''   = theta' psi' (Iy - Iz)/Ix - Jr/Ix theta' varpi_r + M_x/Ix + d_phi
  theta'' = phi' psi' (Iz - Ix)/Iy + Jr/Iy phi' varpi_r + M_y/Iy + d_theta
  psi''   = phi' theta' (Ix - Iy)/Iz + M_z/Iz + d_psi
  z''     = T/m cos(phi) cos(theta) - g + b_z/m + d_z
  x''     = T/m (cos(phi) sin(theta) cos(psi) + sin(phi) sin(psi)) + b_x/m + d_x
  y''     = T/m (cos(phi) sin(theta) sin(psi) - sin(phi) cos(psi)) + b_y/m + d_y
with T, M_x, M_y, M_z from four rotors in X layout (rotor j at 45 + 90 j deg from the body x
axis, arm a, spin +1, -1, +1, -1): T = sum f_j, M_x = sum y_j f_j + a b_phi,
M_y = -sum x_j f_j + a b_theta, M_z = k_m sum s_j f_j + b_psi. The thrust f_j of rotor j is
eff_j times the state of a first-order motor lag (tau_motor) driven by the mixer's command in
[0, f_max]. The controller's commands keep the paper's units: tau_T [N], tau_phi, tau_theta [N]
(moments a*tau), tau_psi [N m].

Mixer (this plant's own, a plain one): rotor commands = B^-1 (tau_T, a tau_phi, a tau_theta,
tau_psi); if one is outside [0, f_max], the yaw moment is scaled down until all fit (or to 0),
then every command is clipped. A sample counts as saturated when some rotor command sits at 0 or
f_max (within 1e-9 N), or the yaw demand had to be scaled.

Plain Python floats (fast enough: a 20 s run at 1 ms internal steps takes a few seconds).
"""
from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field

# Sect. 5 reference (a copy, so the plant side depends on nothing of the controller package)
OMEGA = math.pi / 9.0


def reference(t: float):
    """((psi_d, z_d, x_d, y_d), derivatives) of Sect. 5."""
    s, c = math.sin(OMEGA * t), math.cos(OMEGA * t)
    return (0.0, t / 8.0, s, c), (0.0, 1.0 / 8.0, OMEGA * c, -OMEGA * s)


@dataclass(frozen=True)
class Vehicle:
    """paper_x of docs/FLIGHT.md, with the physical scenario's faults and disturbances."""
    m: float = 2.0  # kg
    g: float = 9.8  # m/s^2
    Ix: float = 0.55  # kg m^2
    Iy: float = 0.51  # kg m^2
    Iz: float = 0.96  # kg m^2
    a: float = 0.2  # m, centre to rotor shaft
    Jr: float = 0.01  # kg m^2
    varpi_r: float = 0.0  # rad/s
    f_max: float = 8.55  # N per rotor
    k_m: float = 0.016  # m, yaw moment per newton of thrust
    tau_motor: float = 0.02  # s (0: no lag)
    eff: tuple = (0.8, 0.8, 0.8, 0.8)  # loss of effectiveness per rotor, from t = 0
    # bias b_i = amp sin(freq t + phase) from the onset (Sect. 5 waveforms), channels
    # (phi [N, tau_phi units], theta [N], psi [N m], z, x, y [N])
    b_amp: tuple = (1.097, 1.097, 0.02484, 1.552, 2.264, 2.264)
    b_freq: tuple = (1.0, 1.0, 2.0, 0.5, 1.0, 2.0)
    b_phase: tuple = (0.0, math.pi / 2, math.pi / 2, math.pi / 2, 0.0, 0.0)
    b_onset: tuple = (8.0, 8.0, 8.0, 10.0, 10.0, 10.0)
    # disturbances d_i = amp sin(pi t / div + phase) (Table 1 waveforms), rad/s^2 and m/s^2
    d_amp: tuple = (0.1995, 0.2152, 0.01294, 0.388, 0.566, 0.566)
    d_div: tuple = (5.0, 6.0, 7.0, 7.0, 8.0, 9.0)
    d_phase: tuple = (0.0, math.pi / 2, 0.0, math.pi / 2, 0.0, 0.0)
    eta0: tuple = (0.0, 0.0, math.pi / 4, 1.0, 1.0, 0.0)
    dt_max: float = 0.001  # s, largest internal RK4 step


# The PX4 x500 (gz model x500: 2.0 kg body, four 0.016 kg rotors at (+-0.174, +-0.174) m; motor
# constant 8.549e-6 N/(rad/s)^2 at 1000 rad/s, moment constant 0.016, time constant 0.02 s) with
# its physical scenario: biases at 20 % and disturbances at 10 % of what its rotors, all at 0.8,
# can give around hover (docs/FLIGHT.md, "The x500"). Typed here from those numbers, not read
# from plant_fmu/vehicles/x500.ssv.
X500 = Vehicle(m=2.0643077, Ix=0.023890943, Iy=0.023890943, Iz=0.043999954, a=0.24607316, Jr=2.6498582e-05,
               f_max=8.54858, b_amp=(1.00766, 1.00766, 0.0228, 1.42505, 2.33598, 2.33598),
               d_amp=(5.18938, 5.18938, 0.2591, 0.34516, 0.5658, 0.5658))


class RigidBody:
    """State: eta (6), eta_dot (6), motor states f_c (4, commanded-thrust units)."""

    def __init__(self, v: Vehicle = Vehicle(), eta0=None) -> None:
        self.v = v
        eta0 = v.eta0 if eta0 is None else eta0
        # motors start at the hover command (the vehicle starts airborne, as in Sect. 5)
        f_hover = v.m * v.g / sum(v.eff)
        self.x = [float(e) for e in eta0] + [0.0] * 6 + [f_hover] * 4
        d = v.a / math.sqrt(2.0)
        ang = [math.radians(45.0 + 90.0 * j) for j in range(4)]
        self.rx = [v.a * math.cos(t) for t in ang]
        self.ry = [v.a * math.sin(t) for t in ang]
        self.spin = (1.0, -1.0, 1.0, -1.0)
        # B^-1 of the X layout, written out: f_j = T/4 + M_x sgn(y_j)/(4d) - M_y sgn(x_j)/(4d)
        # + M_z s_j/(4 k_m)
        self._inv = [(0.25, math.copysign(1.0, self.ry[j]) / (4 * d), -math.copysign(1.0, self.rx[j]) / (4 * d),
                      self.spin[j] / (4 * v.k_m)) for j in range(4)]
        self.f_cmd = [f_hover] * 4
        self.saturated = False

    # --- mixer
    def mix(self, tau_T: float, tau_phi: float, tau_theta: float, tau_psi: float) -> list[float]:
        v = self.v
        w = (tau_T, v.a * tau_phi, v.a * tau_theta, tau_psi)
        base = [c[0] * w[0] + c[1] * w[1] + c[2] * w[2] for c in self._inv]
        yaw = [c[3] * w[3] for c in self._inv]
        f = [b + y for b, y in zip(base, yaw)]
        scaled = False
        if any(fj < 0.0 or fj > v.f_max for fj in f):
            s = 1.0  # largest yaw share that keeps every rotor in range
            for b, y in zip(base, yaw):
                if y > 0.0:
                    s = min(s, max(0.0, (v.f_max - b) / y))
                elif y < 0.0:
                    s = min(s, max(0.0, -b / y))
            scaled = s < 1.0
            f = [b + s * y for b, y in zip(base, yaw)]
        f = [min(max(fj, 0.0), v.f_max) for fj in f]
        tol = 1e-9
        self.saturated = scaled or any(fj <= tol or fj >= v.f_max - tol for fj in f)
        self.f_cmd = f
        return f

    # --- eq. (1)
    def _bias(self, i: int, t: float) -> float:
        v = self.v
        return v.b_amp[i] * math.sin(v.b_freq[i] * t + v.b_phase[i]) if t >= v.b_onset[i] else 0.0

    def _dist(self, i: int, t: float) -> float:
        v = self.v
        return v.d_amp[i] * math.sin(math.pi * t / v.d_div[i] + v.d_phase[i])

    def deriv(self, t: float, x: list[float]) -> list[float]:
        v = self.v
        phi, th, psi = x[0], x[1], x[2]
        pd, td, sd = x[6], x[7], x[8]
        f = [v.eff[j] * x[12 + j] for j in range(4)]
        T = sum(f)
        Mx = sum(self.ry[j] * f[j] for j in range(4)) + v.a * self._bias(0, t)
        My = -sum(self.rx[j] * f[j] for j in range(4)) + v.a * self._bias(1, t)
        Mz = v.k_m * sum(self.spin[j] * f[j] for j in range(4)) + self._bias(2, t)
        cf, sf, ct, st, cs, ss = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
        dx = x[6:12] + [0.0] * 10
        dx[6] = td * sd * (v.Iy - v.Iz) / v.Ix - v.Jr / v.Ix * td * v.varpi_r + Mx / v.Ix + self._dist(0, t)
        dx[7] = pd * sd * (v.Iz - v.Ix) / v.Iy + v.Jr / v.Iy * pd * v.varpi_r + My / v.Iy + self._dist(1, t)
        dx[8] = pd * td * (v.Ix - v.Iy) / v.Iz + Mz / v.Iz + self._dist(2, t)
        dx[9] = T / v.m * cf * ct - v.g + self._bias(3, t) / v.m + self._dist(3, t)
        dx[10] = T / v.m * (cf * st * cs + sf * ss) + self._bias(4, t) / v.m + self._dist(4, t)
        dx[11] = T / v.m * (cf * st * ss - sf * cs) + self._bias(5, t) / v.m + self._dist(5, t)
        for j in range(4):
            if v.tau_motor > 0.0:
                dx[12 + j] = (self.f_cmd[j] - x[12 + j]) / v.tau_motor
            else:
                dx[12 + j] = 0.0
        return dx

    def step(self, t: float, h: float) -> None:
        """x from t to t + h, rotor commands held (RK4, steps of at most dt_max)."""
        if self.v.tau_motor <= 0.0:
            self.x[12:16] = list(self.f_cmd)
        n = max(1, math.ceil(h / self.v.dt_max - 1e-9))
        dt = h / n
        x = self.x
        for k in range(n):
            tk = t + k * dt
            k1 = self.deriv(tk, x)
            k2 = self.deriv(tk + dt / 2, [a + dt / 2 * b for a, b in zip(x, k1)])
            k3 = self.deriv(tk + dt / 2, [a + dt / 2 * b for a, b in zip(x, k2)])
            k4 = self.deriv(tk + dt, [a + dt * b for a, b in zip(x, k3)])
            x = [a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        self.x = x


# ----------------------------------------------------------------------------- closed loop
CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
TABLE2 = (712, 1636, 367, 271, 246, 260)


@dataclass
class Metrics:
    """The targets of docs/FLIGHT.md, measured on one run."""
    h: float
    t_end: float
    diverged_at: float | None = None
    diverged_channel: str | None = None
    err_after_12: dict = field(default_factory=dict)  # max |error| over [12, t_end] per channel
    raw_att_err_after_12: dict = field(default_factory=dict)  # roll/pitch vs the unfiltered conversion
    sat_fraction: float = math.nan  # samples with the mixer saturated, after 2 s
    transmissions: tuple = ()

    def summary(self) -> str:
        e = self.err_after_12
        div = f"DIVERGED {self.diverged_channel} at {self.diverged_at:.3f} s; " if self.diverged_at is not None else ""
        return (f"{div}h={self.h * 1e3:g}ms err>12s: " + " ".join(f"{k}={v:.4f}" for k, v in e.items())
                + f" sat={self.sat_fraction:.3f} tx={list(self.transmissions)}")

    def meets(self) -> dict:
        e = self.err_after_12
        return {"no_divergence": self.diverged_at is None,
                "errors": bool(e) and all(v < 0.05 for v in e.values()),
                "saturation": self.sat_fraction < 0.05,
                "transmissions": bool(self.transmissions) and all(n <= m for n, m in zip(self.transmissions, TABLE2))}


def _fly(step_controller, h: float, t_end: float, vehicle: Vehicle, eta0) -> Metrics:
    """Shared loop. step_controller(t, eta, eta_dot, ref, ref_dot) -> (tau_T, tau_phi, tau_theta,
    tau_psi, phi_d, theta_d, phi_d_raw, theta_d_raw)."""
    plant = RigidBody(vehicle, eta0)
    met = Metrics(h=h, t_end=t_end)
    n_steps = int(round(t_end / h))
    emax = {c: 0.0 for c in CHANNELS}
    eraw = {c: 0.0 for c in CHANNELS[:2]}
    n_sat = n_after2 = 0
    for k in range(n_steps):
        t = k * h
        x = plant.x
        eta, eta_dot = x[0:6], x[6:12]
        ref, ref_dot = reference(t)
        bad = [c for c, e in zip(CHANNELS, eta) if not math.isfinite(e)]
        if bad or abs(eta[0]) > math.pi / 2 or abs(eta[1]) > math.pi / 2 or \
                any(abs(eta[3 + j] - ref[1 + j]) > 20.0 for j in range(3)):
            met.diverged_at = t
            met.diverged_channel = bad[0] if bad else ("phi" if abs(eta[0]) > math.pi / 2 else
                                                       "theta" if abs(eta[1]) > math.pi / 2 else "position")
            break
        cmd = step_controller(t, eta, eta_dot, ref, ref_dot)
        if not all(math.isfinite(c) for c in cmd[:4]):
            met.diverged_at, met.diverged_channel = t, "command"
            break
        plant.mix(*cmd[:4])
        if t >= 2.0:
            n_after2 += 1
            n_sat += plant.saturated
        if t >= 12.0:
            errs = (eta[0] - cmd[4], eta[1] - cmd[5], eta[2] - ref[0], eta[3] - ref[1], eta[4] - ref[2], eta[5] - ref[3])
            for c, e in zip(CHANNELS, errs):
                emax[c] = max(emax[c], abs(e))
            eraw["phi"] = max(eraw["phi"], abs(eta[0] - cmd[6]))
            eraw["theta"] = max(eraw["theta"], abs(eta[1] - cmd[7]))
        plant.step(t, h)
    if met.diverged_at is None:
        met.err_after_12 = emax
        met.raw_att_err_after_12 = eraw
        met.sat_fraction = n_sat / max(n_after2, 1)
    return met


def fly_core(params, *, h: float = 0.005, t_end: float = 20.0, vehicle: Vehicle = Vehicle(), eta0=None) -> Metrics:
    """Closed loop with controller_fmu.core in-process (for design iterations)."""
    from controller_fmu.core import Controller
    ctl = Controller(params)

    def step(t, eta, eta_dot, ref, ref_dot):
        out = ctl.evaluate(t, eta, eta_dot, ref, ref_dot)
        ctl.commit(out)
        ctl.advance(t, h, out)
        c = out.u_cmd
        return (c[0], c[1], c[2], c[3], out.eta_d[0], out.eta_d[1], out.att_raw[0], out.att_raw[1])

    m = _fly(step, h, t_end, vehicle, eta0)
    m.transmissions = tuple(int(n) for n in ctl.transmissions)
    return m


def set_start_values(fmu, variables: dict, start_values: dict) -> None:
    """Set start values by name on an fmpy FMU2Slave in initialization mode, each with its FMI
    type (variables: name -> fmpy ScalarVariable; a KeyError names an unknown parameter)."""
    for name, value in start_values.items():
        v = variables[name]
        if v.type == "Real":
            fmu.setReal([v.valueReference], [float(value)])
        elif v.type == "Integer":
            fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            fmu.setBoolean([v.valueReference], [bool(value)])
        else:
            fmu.setString([v.valueReference], [str(value)])


@contextmanager
def controller(fmu_path: str, start_values: dict):
    """The controller FMU through fmpy (FMU2Slave), initialized with start_values by name:
    yields (the instance, its variables by name); terminated after a clean exit, then freed and
    its folder removed."""
    import shutil
    import tempfile

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(fmu_path)
    vr = {v.name: v for v in md.modelVariables}
    unzip = extract(fmu_path, tempfile.mkdtemp(prefix="foreign_"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="controller")
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        set_start_values(fmu, vr, start_values)
        fmu.exitInitializationMode()
        yield fmu, vr
        fmu.terminate()
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)


def fly_fmu(fmu_path: str, start_values: dict, *, h: float = 0.005, t_end: float = 20.0,
            vehicle: Vehicle = Vehicle(), eta0=None) -> Metrics:
    """Closed loop with the real controller FMU through fmpy (FMU2Slave); start_values by name."""
    with controller(fmu_path, start_values) as (fmu, vr):
        meas = [vr[n].valueReference for n in CHANNELS + tuple(f"{c}_dot" for c in CHANNELS)
                + ("psi_d", "z_d", "x_d", "y_d", "psi_d_dot", "z_d_dot", "x_d_dot", "y_d_dot")]
        outs = [vr[n].valueReference for n in ("tau_T", "tau_phi", "tau_theta", "tau_psi", "phi_d", "theta_d")]
        raw = [vr[n].valueReference for n in ("phi_d_raw", "theta_d_raw")] if "phi_d_raw" in vr else outs[4:6]
        outs = outs + raw

        def step(t, eta, eta_dot, ref, ref_dot):
            fmu.setReal(meas, list(eta) + list(eta_dot) + list(ref) + list(ref_dot))
            y = fmu.getReal(outs)
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            return y

        m = _fly(step, h, t_end, vehicle, eta0)
        # n_tx_i counts the event of the sample at the current time too, which no step latched yet
        n_tx = fmu.getInteger([vr[f"n_tx_{i}"].valueReference for i in range(1, 7)])
        ev = fmu.getBoolean([vr[f"event_{i}"].valueReference for i in range(1, 7)])
        m.transmissions = tuple(int(n) - int(e) for n, e in zip(n_tx, ev))
    return m
