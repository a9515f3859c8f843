"""Core tier tests of the plant's rotor-level actuation (actuation = "rotors", issue 8).

No FMI. Expected values are written from plant_fmu/README.md ("Rotors"): rotor j sits at distance
a, at angle (45 deg for "x", 0 deg for "plus") + 90 deg (j - 1) counter-clockwise from the body
x axis, with reaction yaw moment s_j k_m f_j, s = (+1, -1, +1, -1); the body wrench is
T = sum f_j, a tau_phi = sum y_j f_j, a tau_theta = -sum x_j f_j, tau_psi = k_m sum s_j f_j.
"""
from __future__ import annotations

import json
import math
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_common import ssv
from fmu_common.tables import replace_flat
from plant_fmu import vehicles
from plant_fmu.adapter import QuadrotorPlantAdapter
from plant_fmu.dynamics import Plant
from plant_fmu.parameters import PlantParameters
from plant_fmu.vehicles import make

ROOT = Path(__file__).resolve().parents[1]
ONES = (1.0,) * 6
ZEROS = (0.0,) * 6
SPIN = (1.0, -1.0, 1.0, -1.0)
H = 1e-3


def rotor_plant(**kw) -> PlantParameters:
    """The physical vehicle 'paper_x' (m = 2 kg, a = 0.2 m, f_max = 8.55 N, k_m = 0.016 m), channel
    faults and disturbances off; kw overrides."""
    base = dict(actuation="rotors", form="rigid_body", rho=ONES, b_amp=ZEROS, d_scale=0.0,
                eta0=(0.0, 0.0, math.pi / 4, 1.0, 1.0, 0.0), f_max=8.55, k_m=0.016)
    base.update(kw)
    return PlantParameters(**base)


def positions(layout: str, a: float):
    first = 45.0 if layout == "x" else 0.0
    return [(a * math.cos(math.radians(first + 90.0 * j)), a * math.sin(math.radians(first + 90.0 * j)))
            for j in range(4)]


def wrench(f, layout="x", a=0.2, k_m=0.016):
    """(T, tau_phi [N], tau_theta [N], tau_psi [N m]) of rotor thrusts f, from the README."""
    pos = positions(layout, a)
    return (sum(f), sum(y * fj for (_, y), fj in zip(pos, f)) / a,
            -sum(x * fj for (x, _), fj in zip(pos, f)) / a, k_m * sum(s * fj for s, fj in zip(SPIN, f)))


def close(a, b, tol=1e-12):
    return all(abs(x - y) <= tol * max(1.0, abs(y)) for x, y in zip(a, b))


# ----------------------------------------------------------------------------- the mixer
@pytest.mark.parametrize("layout", ["x", "plus"])
def test_mixer_reproduces_the_wrench_when_unsaturated(layout):
    """Commands inside the rotors' reach: the thrusts produce exactly the commanded wrench, each
    is in [0, f_max], and the mixer reports no saturation."""
    plant = Plant(rotor_plant(layout=layout))
    rng = random.Random(8)
    n_checked = 0
    for _ in range(300):
        cmd = (rng.uniform(8, 26), rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-0.1, 0.1))
        c, sat = plant.mix(cmd[0], cmd[1:])
        if not all(0.0 < f < 8.55 for f in c):
            assert sat  # outside the reach: reported
            continue
        n_checked += 1
        assert not sat
        assert close(wrench(c, layout), cmd), (cmd, c)
    assert n_checked > 150  # most random commands were inside the reach


def test_a_rotor_commanded_exactly_to_its_limit_counts_as_saturated():
    """A command that needs no reduction but puts a rotor at f_max (what a controller that
    saturates its own commands sends) is reported: that rotor has no authority left. Just
    inside, it is not."""
    plant = Plant(rotor_plant())
    at_limit = wrench([8.55, 4.0, 4.0, 4.0])
    c, sat = plant.mix(at_limit[0], at_limit[1:])
    assert close(c, [8.55, 4.0, 4.0, 4.0]) and sat
    inside = wrench([8.5, 4.0, 4.0, 4.0])
    assert not plant.mix(inside[0], inside[1:])[1]


def test_mixer_reduces_yaw_first_keeping_thrust_and_roll_pitch():
    """Hover thrust, a feasible roll/pitch moment and far too much yaw: thrust and roll/pitch come
    out exactly, yaw is reduced (same sign) to the largest value the rotors allow, so at least
    one rotor sits at a bound."""
    plant = Plant(rotor_plant())
    cmd = (19.6, 2.0, -1.0, 5.0)
    c, sat = plant.mix(cmd[0], cmd[1:])
    w = wrench(c)
    assert sat
    assert close(w[:3], cmd[:3])
    assert 0.0 < w[3] < cmd[3]
    assert min(min(c), 8.55 - max(c)) < 1e-12  # maximal: one rotor at 0 or f_max
    # and the reduction is the largest: 1 % more yaw would push a rotor past a bound
    more = plant.mix(cmd[0], (cmd[1], cmd[2], w[3] * 1.01))[0]
    assert wrench(more)[3] < w[3] * 1.01 * (1 - 1e-6)


def test_mixer_scales_roll_pitch_keeping_direction_and_thrust():
    """A roll/pitch command beyond the rotors: thrust exact, the (tau_phi, tau_theta) direction
    kept and its size reduced until a rotor reaches a bound. Yaw never takes from roll/pitch: the
    roll/pitch produced is the same with or without a yaw command."""
    plant = Plant(rotor_plant())
    cmd = (19.6, 40.0, 30.0, 0.0)
    c, sat = plant.mix(cmd[0], cmd[1:])
    w = wrench(c)
    assert sat
    assert abs(w[0] - cmd[0]) < 1e-12 and abs(w[3]) < 1e-12
    k = w[1] / cmd[1]
    assert 0.0 < k < 1.0 and abs(w[2] / cmd[2] - k) < 1e-12
    assert min(min(c), 8.55 - max(c)) < 1e-12
    for yaw in (0.05, -0.3, 2.0):
        c_y, sat = plant.mix(cmd[0], (cmd[1], cmd[2], yaw))
        w_y = wrench(c_y)
        assert sat and close(w_y[:3], w[:3])
        assert 0.0 <= w_y[3] / yaw <= 1.0 + 1e-12
        assert all(0.0 <= f <= 8.55 for f in c_y)


@pytest.mark.parametrize("tau_T, expect", [(50.0, 4 * 8.55), (-3.0, 0.0)])
def test_mixer_clips_thrust_to_what_the_rotors_give(tau_T, expect):
    """Total thrust beyond 4 f_max (or below 0): clipped, reported, and then nothing is left for
    the moments."""
    c, sat = Plant(rotor_plant()).mix(tau_T, (1.0, 1.0, 0.1))
    assert sat
    assert close(c, [expect / 4] * 4)


def test_rotor_limits_never_exceeded():
    """Random commands far beyond the reach, per-rotor faults and biases, motor lag, 2 s: every
    thrust produced stays in [0, f_max], and the saturation flag is 0 or 1."""
    plant = Plant(rotor_plant(tau_motor=0.02, rho_r=(0.8, 0.5, 1.0, 0.0), b_r=(3.0, -2.0, 9.0, 0.5),
                              t_b_r=(0.5, 0.5, 0.5, 0.5), eta0=ZEROS))
    rng = random.Random(1)
    seen_sat = set()
    for k in range(2000):
        cmd = (rng.uniform(-50, 80), rng.uniform(-100, 100), rng.uniform(-100, 100), rng.uniform(-10, 10))
        plant.step(k * H, H, cmd[0], cmd[1:])
        assert all(0.0 <= f <= 8.55 for f in plant.f), plant.f
        assert all(0.0 <= s <= 8.55 for s in plant.s), plant.s
        seen_sat.add(plant.mixer_saturated)
    assert seen_sat == {0.0, 1.0} or seen_sat == {1.0}
    assert plant.f[3] == 0.5  # rho_r_4 = 0: only its 0.5 N bias is left


# ----------------------------------------------------------------------------- dynamics
@pytest.mark.parametrize("tau_motor", [0.0, 0.02])
@pytest.mark.parametrize("rho_r", [1.0, 0.8])
def test_hover_trim_equilibrium(tau_motor, rho_r):
    """Level attitude, every rotor at effectiveness rho_r, tau_T = m g / rho_r, zero torques: the
    state (psi = pi/4, z = 1, x = 1) stays put for 1 s and each rotor gives m g / 4."""
    p = rotor_plant(tau_motor=tau_motor, rho_r=(rho_r,) * 4)
    plant = Plant(p)
    tau_T = p.m * p.g / rho_r
    plant.start_rotors(tau_T, (0.0, 0.0, 0.0))
    x0 = plant.x
    for k in range(1000):
        plant.step(k * H, H, tau_T, (0.0, 0.0, 0.0))
    assert max(abs(a - b) for a, b in zip(plant.x, x0)) < 1e-12
    assert close(plant.f, [p.m * p.g / 4] * 4)
    assert plant.mixer_saturated == 0.0


def test_motor_lag_step_response_time_constant():
    """From hover, tau_T steps up by 4 N (1 N per rotor): each motor thrust follows
    s(t) = s0 + 1 N (1 - exp(-t/tau_motor)); at t = tau_motor it has 63.2 % of the step."""
    tau = 0.02
    p = rotor_plant(tau_motor=tau)
    plant = Plant(p)
    s0 = p.m * p.g / 4
    assert close(plant.s, [s0] * 4)  # the motors start in steady state for hover
    n = int(round(tau / H))
    for k in range(3 * n):
        plant.step(k * H, H, p.m * p.g + 4.0, (0.0, 0.0, 0.0))
        t = (k + 1) * H
        want = s0 + 1.0 - math.exp(-t / tau)
        assert all(abs(s - want) < 1e-7 for s in plant.s), (t, plant.s, want)  # RK4, h = tau/20
        assert close(plant.f, plant.s)
        if k + 1 == n:
            assert abs((plant.s[0] - s0) - (1 - math.exp(-1))) < 1e-7
    # without the lag the thrust follows at once
    plant = Plant(rotor_plant(tau_motor=0.0))
    plant.step(0.0, H, p.m * p.g + 4.0, (0.0, 0.0, 0.0))
    assert close(plant.f, [s0 + 1.0] * 4)


@pytest.mark.parametrize("layout", ["x", "plus"])
def test_layouts_give_the_commanded_moments(layout):
    """tau_phi = 1 N at hover: "plus" moves only rotors 2 and 4 (on the body y axis), by +-0.5 N;
    "x" moves all four, by +-sqrt(2)/4 N. Both produce phi_ddot = a tau_phi / Ix (eq. 1), and
    tau_theta = 1 N gives theta_ddot = a / Iy."""
    p = rotor_plant(layout=layout, eta0=ZEROS)
    c, _ = Plant(p).mix(19.6, (1.0, 0.0, 0.0))
    d = [cj - 4.9 for cj in c]
    if layout == "plus":
        assert close(d, [0.0, 0.5, 0.0, -0.5])
    else:
        r = math.sqrt(2) / 4
        assert close(d, [r, r, -r, -r])
    for axis, torques, inertia in ((6, (1.0, 0.0, 0.0), p.Ix), (7, (0.0, 1.0, 0.0), p.Iy)):
        plant = Plant(p)
        plant.start_rotors(19.6, torques)
        dx = plant.derivative(0.0, plant.x + plant.s, 19.6, torques, (0.0, 0.0, 0.0))
        assert abs(dx[axis] - p.a / inertia) < 1e-12
        assert max(abs(v) for i, v in enumerate(dx) if i != axis) < 1e-12


def test_yaw_moment_from_alternating_spin():
    """tau_psi = 0.1 N m: rotors 1, 3 (s = +1) rise and 2, 4 fall by 0.1 / (4 k_m) N; psi_ddot
    = 0.1 / Iz."""
    p = rotor_plant(eta0=ZEROS)
    plant = Plant(p)
    c, sat = plant.mix(19.6, (0.0, 0.0, 0.1))
    dy = 0.1 / (4 * 0.016)
    assert not sat and close(c, [4.9 + dy, 4.9 - dy, 4.9 + dy, 4.9 - dy])
    plant.start_rotors(19.6, (0.0, 0.0, 0.1))
    dx = plant.derivative(0.0, plant.x + plant.s, 19.6, (0.0, 0.0, 0.1), (0.0, 0.0, 0.0))
    assert abs(dx[8] - 0.1 / p.Iz) < 1e-12


def test_channel_faults_apply_to_the_rotor_wrench():
    """Per-channel rho and b act on the wrench the rotors produce, as eq. (3) on the commands:
    u_f = rho*u + b, so with rho_1 = 0.5 and b_1 = 0.3 N the roll channel sees 0.5*tau_phi + 0.3."""
    p = rotor_plant(rho=(0.5, 1, 1, 1, 1, 1), b_amp=(0.3, 0, 0, 0, 0, 0), b_phase=(math.pi / 2, 0, 0, 0, 0, 0),
                    b_freq=ZEROS, b_onset=ZEROS, eta0=ZEROS)
    plant = Plant(p)
    plant.update_outputs(0.0, 19.6, (2.0, 0.0, 0.0))
    assert abs(plant.u_f[0] - (0.5 * 2.0 + 0.3)) < 1e-12
    assert abs(plant.u_f[3] - 0.0) < 1e-12  # T cos cos - m g at level hover


# ----------------------------------------------------------------------------- per-rotor faults
def test_rotor_loss_of_effectiveness_from_its_onset():
    """rho_r_1 = 0.5 from 0.3 s: thrust 1 is the command before, half the command after; the
    others follow the command."""
    plant = Plant(rotor_plant(rho_r=(0.5, 1, 1, 1), t_rho_r=(0.3, 0, 0, 0)))
    cmd = (19.6, (0.5, 0.2, 0.01))
    c, _ = plant.mix(*cmd)
    for k in range(500):
        plant.step(k * H, H, *cmd)
        t = (k + 1) * H
        want = [c[0] * (0.5 if t >= 0.3 else 1.0)] + c[1:]
        assert close(plant.f, want), (t, plant.f)


@pytest.mark.parametrize("tau_motor", [0.0, 0.02])
def test_stuck_rotor_holds_its_thrust(tau_motor):
    """Rotor 3 stuck from 0.2 s: its thrust stays at the value it had then while the command
    moves on; the other rotors keep following."""
    plant = Plant(rotor_plant(tau_motor=tau_motor, t_stuck=(math.inf, math.inf, 0.2, math.inf)))
    held = None
    for k in range(600):
        t = k * H
        torques = (0.0, 0.0, 0.0) if t < 0.2 else (1.5, -1.0, 0.05)
        plant.step(t, H, 19.6 + 3.0 * (t >= 0.25), torques)
        if abs(t + H - 0.2) < 1e-9:
            held = plant.f[2]
        if t + H > 0.2 + 1e-9:
            assert plant.f[2] == held
    assert abs(held - 4.9) < 1e-12
    c, _ = plant.mix(22.6, (1.5, -1.0, 0.05))
    assert abs(c[2] - held) > 0.5  # the command did move away
    tol = 1e-12 if tau_motor == 0 else 1e-6  # with the lag: settled after 0.35 s = 17 tau
    assert close([plant.f[i] for i in (0, 1, 3)], [c[i] for i in (0, 1, 3)], tol)


def test_rotor_bias_from_its_onset_and_clipped():
    """b_r = (+1, -6, 0, 0) N from 0.1 s: f_1 = c_1 + 1, f_2 = max(c_2 - 6, 0) = 0."""
    plant = Plant(rotor_plant(b_r=(1.0, -6.0, 0.0, 0.0), t_b_r=(0.1, 0.1, 0.1, 0.1)))
    c, _ = plant.mix(19.6, (0.0, 0.0, 0.0))
    plant.update_outputs(0.05, 19.6, (0.0, 0.0, 0.0))
    assert close(plant.f, c)
    plant.update_outputs(0.1, 19.6, (0.0, 0.0, 0.0))
    assert close(plant.f, [c[0] + 1.0, 0.0, c[2], c[3]])


# ----------------------------------------------------------------------------- parameters
def test_disturbance_amplitude_per_channel():
    """d_i = d_scale * d_amp_i * sin(pi t / d_div_i + d_phase_i)."""
    amp = (0.1995, 0.2152, 0.01294, 0.388, 0.566, 0.566)
    p = PlantParameters(d_scale=2.0, d_amp=amp)
    plant = Plant(p)
    for i in range(6):
        want = 2.0 * amp[i] * math.sin(math.pi * 1.3 / p.d_div[i] + p.d_phase[i])
        assert abs(plant.disturbance(i, 1.3) - want) < 1e-15


def test_torque_limits_in_their_units():
    """tau_rp_max [N] bounds tau_phi, tau_theta; tau_psi_max [N m] bounds tau_psi; the deprecated
    torque_max bounds all three on top."""
    plant = Plant(PlantParameters(tau_rp_max=3.0, tau_psi_max=0.5))
    assert plant.saturate(19.6, (5.0, -4.0, 2.0))[1] == [3.0, -3.0, 0.5]
    plant = Plant(PlantParameters(tau_rp_max=3.0, tau_psi_max=0.5, torque_max=0.2))
    assert plant.saturate(19.6, (5.0, -4.0, 2.0))[1] == [0.2, -0.2, 0.2]


def test_torque_max_is_a_deprecated_alias(caplog):
    """A finite torque_max logs a deprecation warning naming the replacements; the default not."""
    with caplog.at_level("WARNING", logger="plant_fmu.parameters"):
        PlantParameters()
        assert not caplog.records
        PlantParameters(torque_max=2.0)
    assert len(caplog.records) == 1
    assert "torque_max is deprecated" in caplog.text and "tau_rp_max [N] and tau_psi_max [N m]" in caplog.text


@pytest.mark.parametrize("kw, match", [
    (dict(actuation="rotors", form="channel"), r"form = 'channel' cannot be combined with actuation = 'rotors'"),
    (dict(actuation="motors"), r"actuation = 'motors' is outside the valid range \('channel', 'rotors'\)"),
    (dict(layout="h"), r"layout = 'h' is outside the valid range \('x', 'plus'\)"),
    (dict(f_max=0.0), r"f_max = 0\.0 is outside the valid range \(0, inf\)"),
    (dict(k_m=-0.01), r"k_m = -0\.01 is outside"),
    (dict(tau_motor=-1.0), r"tau_motor = -1\.0 is outside the valid range \[0, inf\)"),
    (dict(rho_r=(1.0, 1.2, 1.0, 1.0)), r"rho_r_2 = 1\.2 is outside the valid range \[0, 1\]"),
    (dict(rho_r=(1.0,) * 6), r"rho_r has 6 entries; it needs 4"),
    (dict(t_stuck=(math.nan,) * 4), r"t_stuck_1 = nan is outside"),
    (dict(b_r=(math.inf, 0, 0, 0)), r"b_r_1 = inf is outside the valid range: finite numbers"),
    (dict(d_amp=(1, 1, -1, 1, 1, 1)), r"d_amp_3 = -1(\.0)? is outside the valid range \[0, inf\)"),
    (dict(tau_rp_max=0.0), r"tau_rp_max = 0\.0 is outside the valid range \(0, inf\]"),
    (dict(tau_psi_max=-1.0), r"tau_psi_max = -1\.0 is outside"),
])
def test_rotor_parameters_validated(kw, match):
    with pytest.raises(ValueError, match=match):
        PlantParameters(**kw)


def test_channel_actuation_has_no_rotor_state():
    """The default (actuation = "channel"): 12 states, rotor outputs 0, as before issue 8."""
    plant = Plant(PlantParameters())
    assert len(plant._x) == 12 and plant.s == []
    plant.step(0.0, H, 19.6, (1.0, 0.0, 0.0))
    assert plant.f == [0.0] * 4 and plant.mixer_saturated == 0.0


_BACKEND_RUN = """
import json, math
import fmu_common.accel as A
from plant_fmu.dynamics import Plant
from plant_fmu.parameters import PlantParameters
p = PlantParameters(actuation="rotors", tau_motor=0.02, rho_r=(0.8, 0.8, 0.6, 0.8), t_stuck=(math.inf, 0.3, math.inf, math.inf),
                    b_r=(0.2, 0, 0, -0.1), t_b_r=(0.1, 0, 0, 0.2), layout="plus")
pl = Plant(p)
out = []
for k in range(500):
    t = k * 1e-3
    pl.step(t, 1e-3, 24.0 + 3 * math.sin(7 * t), (4 * math.sin(5 * t), 3 * math.cos(3 * t), 0.3 * math.sin(t)))
    out.append(pl.x + pl.s + pl.f + [pl.mixer_saturated] + pl.u_f)
print(json.dumps({"backend": A.BACKEND, "out": out}))
"""


def test_plain_python_and_numba_rotor_kernels_agree():
    """The same rotor run (faults, lag, saturation, "plus") with QUADFMU_NO_NUMBA=1 and without:
    every value within 1e-12 of scale, at every step."""
    pytest.importorskip("numba")
    res = {}
    for flag in ("1", "0"):
        env = {k: v for k, v in os.environ.items() if not k.startswith("QUADFMU_")}
        env["QUADFMU_NO_NUMBA"] = flag
        done = subprocess.run([sys.executable, "-c", _BACKEND_RUN], env=env, cwd=ROOT, capture_output=True,
                              text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
        r = json.loads(done.stdout.strip().splitlines()[-1])
        res[r["backend"]] = r["out"]
    assert set(res) == {"python", "numba"}
    sats = [row[-7] for row in res["python"]]
    assert 0 < sum(sats) < len(sats)  # both saturated and free steps were compared
    for a, b in zip(res["python"], res["numba"]):
        assert close(a, b, 1e-12), (a, b)


# ----------------------------------------------------------------------------- vehicles
def test_vehicle_names_and_unknown_name():
    assert vehicles.names() == ("paper_x", "x500")
    with pytest.raises(ValueError, match=r"vehicle 'x600' is not one of paper_x, x500"):
        vehicles.load("x600")


@pytest.mark.parametrize("name", ["paper_x", "x500"])
def test_vehicle_files_are_fmu_start_values_with_sources(name):
    """Every name is a parameter of QuadrotorPlant.fmu; every value has a source; the set builds
    valid PlantParameters with rotors; the file says what plant_fmu/vehicles/make.py writes."""
    values = vehicles.load(name)
    table = {v.name: v for v in QuadrotorPlantAdapter.VARIABLES}
    assert set(values) <= set(table), set(values) - set(table)
    assert all(table[n].causality == "parameter" for n in values)
    assert set(vehicles.sources(name)) == set(values)
    p = replace_flat(PlantParameters(), values)
    assert p.actuation == "rotors" and p.form == "rigid_body" and p.tau_motor > 0
    _, want, want_src = make.vehicles()[name]
    assert values == want and ssv.sources(vehicles.path(name)) == want_src


def test_paper_x_is_the_physical_vehicle():
    """The numbers of the shared spec of issue 8 (Table 1 body, x500-class rotors)."""
    v = vehicles.load("paper_x")
    assert v == {"m": 2.0, "g": 9.8, "a": 0.2, "Ix": 0.55, "Iy": 0.51, "Iz": 0.96, "Jr": 0.01, "varpi_r": 0.0,
                 "form": "rigid_body", "actuation": "rotors", "layout": "x", "f_max": 8.55, "k_m": 0.016,
                 "tau_motor": 0.02}
    # the roll authority of the spec: 4 x 1.94 N x a/sqrt(2) with every rotor at 0.8 around hover
    p = replace_flat(PlantParameters(), v)
    assert abs(4 * (0.8 * p.f_max - p.m * p.g / 4) * p.rotor_geometry[0][1] - 1.097) < 1e-3


def test_x500_from_px4_numbers():
    """f_max = motorConstant x maxRotVelocity^2; arm sqrt(2) x 0.174 m; mass = base + 4 rotors."""
    v = vehicles.load("x500")
    assert abs(v["f_max"] - 8.54858e-06 * 1000.0 ** 2) < 1e-12
    assert abs(v["a"] - 0.174 * math.sqrt(2)) < 1e-12
    assert abs(v["m"] - (2.0 + 4 * 0.016076923076923075)) < 1e-12
    assert 0.0216 < v["Ix"] == v["Iy"] < 0.025 and 0.04 < v["Iz"] < 0.045
