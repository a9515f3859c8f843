"""Core tier tests of the quadrotor plant (plant_fmu.parameters, plant_fmu.dynamics).

No FMI: the Plant class and PlantParameters are exercised directly. Channel order everywhere is
(phi, theta, psi, z, x, y), state = [eta, eta_dot].
"""
from __future__ import annotations

import math
import re

import pytest

from plant_fmu.dynamics import Plant
from plant_fmu.parameters import PlantParameters

ONES = (1.0,) * 6
ZEROS = (0.0,) * 6


def fault_free(**kw) -> PlantParameters:
    """Faults off (rho = 1, b_amp = 0), disturbances off (d_scale = 0); kw overrides."""
    base = dict(rho=ONES, b_amp=ZEROS, d_scale=0.0)
    base.update(kw)
    return PlantParameters(**base)


def run(plant: Plant, t_end: float, h: float, tau_T, torques, u_virtual=(0.0, 0.0, 0.0)):
    n = int(round(t_end / h))
    for k in range(n):
        plant.step(k * h, h, tau_T, torques, u_virtual)
    return plant.x


# ----------------------------------------------------------------------------- equilibria
def test_hover_equilibrium_rigid_body():
    """rigid_body form, faults and disturbances off, level attitude, tau_T = m*g, zero torques:
    the state (including the non-zero psi = pi/4, z = 1, x = 1 of Sect. 5) stays put for 1 s."""
    p = fault_free(form="rigid_body", eta0=(0.0, 0.0, math.pi / 4, 1.0, 1.0, 0.0))
    plant = Plant(p)
    x0 = list(plant.x)
    x = run(plant, 1.0, 1e-3, p.m * p.g, (0.0, 0.0, 0.0))
    assert max(abs(a - b) for a, b in zip(x, x0)) < 1e-12
    assert max(abs(v) for v in plant.u_f) < 1e-12


def test_hover_equilibrium_channel():
    """channel form, faults and disturbances off, u_4 = u_5 = u_6 = 0 and zero torques (the
    thrust argument is ignored in this form): the state is unchanged after 1 s."""
    p = fault_free(form="channel")
    plant = Plant(p)
    x0 = list(plant.x)
    x = run(plant, 1.0, 1e-3, 123.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert max(abs(a - b) for a, b in zip(x, x0)) < 1e-12


@pytest.mark.parametrize("tau_T", [0.0, -7.0])
def test_free_fall_rigid_body(tau_T):
    """Zero thrust (and a negative command, which the rotors cannot produce and which the plant
    clips to tau_T_min = 0): z(t) = z0 - g t^2/2, z_dot = -g t, other channels at rest."""
    p = fault_free(form="rigid_body", eta0=(0.0, 0.0, 0.3, 5.0, 1.0, -2.0))
    plant = Plant(p)
    t_end = 1.0
    x = run(plant, t_end, 1e-2, tau_T, (0.0, 0.0, 0.0))
    assert x[3] == pytest.approx(5.0 - 0.5 * p.g * t_end ** 2, abs=1e-10)
    assert x[9] == pytest.approx(-p.g * t_end, abs=1e-10)
    assert x[4] == pytest.approx(1.0, abs=1e-12) and x[5] == pytest.approx(-2.0, abs=1e-12)
    assert plant.u_f[3] == pytest.approx(-p.m * p.g)  # u_4 = tau_T*cos*cos - m g with tau_T = 0


# ----------------------------------------------------------------------------- integration
def _rk4_case(h: float):
    p = fault_free(form="rigid_body", d_scale=1.0, varpi_r=30.0,
                   eta0=(0.2, -0.1, 0.5, 1.0, 0.0, 0.0), eta_dot0=(1.0, -0.8, 1.5, 0.3, 0.2, -0.1))
    plant = Plant(p)
    return run(plant, 1.0, h, 1.3 * p.m * p.g, (0.4, -0.3, 0.2))


def test_rk4_fourth_order_convergence():
    """Rotating, accelerating rigid-body case (body rates, gyroscopic term, torques, thrust,
    time-varying disturbances): the global error at t = 1 s against an h = 1e-3 reference drops
    by ~2^4 = 16 each time h halves (0.1 -> 0.05 -> 0.025)."""
    ref = _rk4_case(1e-3)
    errs = [max(abs(a - b) for a, b in zip(_rk4_case(h), ref)) for h in (0.1, 0.05, 0.025)]
    assert errs[0] > 1e-8  # the case is not trivially exact
    for coarse, fine in zip(errs, errs[1:]):
        assert 12.0 < coarse / fine < 20.0, errs


def test_n_sub_equals_smaller_steps():
    """n_sub sub-steps of one communication step h are the same as n_sub steps of h/n_sub."""
    kw = dict(form="rigid_body", d_scale=1.0, eta_dot0=(1.0, -0.5, 0.7, 0.0, 0.0, 0.0))
    a = Plant(fault_free(n_sub=4, **kw))
    a.step(0.0, 0.04, 25.0, (0.1, 0.2, -0.1))
    b = Plant(fault_free(n_sub=1, **kw))
    for k in range(4):
        b.step(0.01 * k, 0.01, 25.0, (0.1, 0.2, -0.1))
    assert max(abs(u - v) for u, v in zip(a.x, b.x)) < 1e-13


# ----------------------------------------------------------------------------- faults
def test_loss_of_effectiveness_halves_yaw_acceleration():
    """rho_3 = 0.5 (no bias, no disturbance, zero body rates so f_3 = 0): the yaw acceleration
    produced by tau_psi is half the nominal tau_psi/Iz; other channels are unaffected."""
    tau_psi = 0.9
    nominal = Plant(fault_free(form="channel"))
    faulty = Plant(fault_free(form="channel", rho=(1.0, 1.0, 0.5, 1.0, 1.0, 1.0)))
    inputs = (0.0, [0.3, -0.2, tau_psi], (0.4, 0.1, -0.2))
    dn = nominal.derivative(0.5, nominal.x, *inputs)
    df = faulty.derivative(0.5, faulty.x, *inputs)
    assert dn[8] == pytest.approx(tau_psi / nominal.p.Iz, rel=1e-14)
    assert df[8] == pytest.approx(0.5 * dn[8], rel=1e-14)
    for j in (6, 7, 9, 10, 11):
        assert df[j] == pytest.approx(dn[j], rel=1e-14)


def test_loss_of_effectiveness_onset():
    """rho_i applies from t_rho_i on; before it the channel is nominal."""
    plant = Plant(fault_free(rho=(1.0, 1.0, 0.5, 1.0, 1.0, 1.0), t_rho=(0, 0, 2.0, 0, 0, 0)))
    assert plant.rho_at(2, 1.999) == 1.0
    assert plant.rho_at(2, 2.0) == 0.5


def test_bias_onset_and_waveform():
    """b_i(t) = 0 before b_onset_i and b_amp*sin(b_freq t + b_phase) after; the reported b and
    u_f = rho*u + b follow it (rho = 0.8, u = channel commands, channel form)."""
    p = PlantParameters(form="channel", d_scale=0.0)  # paper faults: rho = 0.8, Sect. 5 biases
    plant = Plant(p)
    torques, u_virt = (0.5, -0.4, 0.3), (1.0, -2.0, 0.7)
    u = list(torques) + list(u_virt)
    h = 0.05
    seen_before = seen_after = 0
    for k in range(int(round(12.0 / h))):
        plant.step(k * h, h, 0.0, torques, u_virt)
        t = plant.t
        for i in range(6):
            if t < p.b_onset[i]:
                expected = 0.0
                seen_before += 1
            else:
                expected = p.b_amp[i] * math.sin(p.b_freq[i] * t + p.b_phase[i])
                seen_after += 1
            assert plant.b[i] == pytest.approx(expected, abs=1e-12)
            assert plant.u_f[i] == pytest.approx(p.rho[i] * u[i] + expected, abs=1e-12)
    assert seen_before > 0 and seen_after > 0
    # Sect. 5 waveforms: b1 = 5 sin t, b2 = 3 cos t, b3 = 4 cos 2t (t >= 8);
    # b4 = 5 cos 0.5t, b5 = 4 sin t, b6 = 3 sin 2t (t >= 10)
    t = 11.3
    paper = (5 * math.sin(t), 3 * math.cos(t), 4 * math.cos(2 * t),
             5 * math.cos(0.5 * t), 4 * math.sin(t), 3 * math.sin(2 * t))
    for i in range(6):
        assert plant.bias(i, t) == pytest.approx(paper[i], abs=1e-12)
        assert plant.bias(i, 7.99) == 0.0


def _nominal_rigid_body_step(p: PlantParameters, x, h, tau_T, tq):
    """Independent RK4 of eq. (1) of the paper, written from the paper text (no faults, no d)."""
    def f(x):
        phi, th, psi = x[0], x[1], x[2]
        pd, td, sd = x[6], x[7], x[8]
        acc = [
            p.a / p.Ix * tq[0] + (p.Iy - p.Iz) / p.Ix * td * sd + p.Jr / p.Ix * p.varpi_r * td,
            p.a / p.Iy * tq[1] + (p.Iz - p.Ix) / p.Iy * pd * sd - p.Jr / p.Iy * p.varpi_r * pd,
            1.0 / p.Iz * tq[2] + (p.Ix - p.Iy) / p.Iz * pd * td,
            tau_T / p.m * math.cos(phi) * math.cos(th) - p.g,
            tau_T / p.m * (math.cos(phi) * math.sin(th) * math.cos(psi) + math.sin(phi) * math.sin(psi)),
            tau_T / p.m * (math.cos(phi) * math.sin(th) * math.sin(psi) - math.sin(phi) * math.cos(psi)),
        ]
        return list(x[6:]) + acc

    k1 = f(x)
    k2 = f([a + 0.5 * h * b for a, b in zip(x, k1)])
    k3 = f([a + 0.5 * h * b for a, b in zip(x, k2)])
    k4 = f([a + h * b for a, b in zip(x, k3)])
    return [a + h / 6.0 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


def _inputs(t):
    return 21.0 + 3.0 * math.sin(2 * t), (0.3 * math.cos(t), -0.2 * math.sin(3 * t), 0.1)


def test_fault_free_plant_matches_nominal_model_and_faults_change_it():
    """With rho = 1, b_amp = 0, d_scale = 0 the rigid-body plant driven by time-varying inputs
    reproduces an independent implementation of eq. (1) (same RK4) to rounding; with the paper's
    faults (rho = 0.8, biases from t = 0) the trajectory departs from it."""
    h, n = 0.01, 300
    eta0 = (0.05, -0.02, math.pi / 4, 1.0, 1.0, 0.0)
    eta_dot0 = (0.2, 0.1, -0.3, 0.0, 0.1, 0.0)
    kw = dict(form="rigid_body", varpi_r=20.0, eta0=eta0, eta_dot0=eta_dot0)
    p = fault_free(**kw)
    plant = Plant(p)
    faulty = Plant(PlantParameters(d_scale=0.0, b_onset=ZEROS, **kw))
    x_ref = list(eta0) + list(eta_dot0)
    worst = worst_faulty = 0.0
    for k in range(n):
        t = k * h
        tau_T, tq = _inputs(t)
        plant.step(t, h, tau_T, tq)
        faulty.step(t, h, tau_T, tq)
        x_ref = _nominal_rigid_body_step(p, x_ref, h, tau_T, tq)
        worst = max(worst, max(abs(a - b) for a, b in zip(plant.x, x_ref)))
        worst_faulty = max(worst_faulty, max(abs(a - b) for a, b in zip(faulty.x, x_ref)))
    assert worst < 1e-12
    assert worst_faulty > 1e-2


@pytest.mark.parametrize("form", ["channel", "rigid_body"])
def test_accelerations_eqs_1_to_3_with_faults(form):
    """The accelerations written from plant_fmu/README.md, at a state with non-zero attitude,
    body rates and rotor speed, after every fault onset, with disturbances on:
    eta_ddot_i = g_i u_f,i + f_i + d_i, u_f,i = rho_i u_i + b_i(t); rigid_body takes u_4..u_6
    from tau_T through the real attitude, eq. (3). rho_6 starts later (t_rho_6 = 50 s), so that
    channel is nominal. Every parameter differs from its default, so a swapped one shows."""
    p = PlantParameters(form=form, m=2.3, g=9.7, a=0.22, Ix=0.57, Iy=0.49, Iz=1.02, Jr=0.02, varpi_r=15.0,
                        rho=(0.8, 0.7, 0.6, 0.9, 0.75, 0.65), t_rho=(0, 0, 0, 0, 0, 50.0),
                        b_amp=(5.0, 3.0, 4.0, 5.0, 4.0, 3.0), b_freq=(1.0, 1.1, 2.0, 0.5, 1.3, 2.0),
                        b_phase=(0.0, 0.3, 0.2, 0.1, 0.0, 0.4), b_onset=(8.0, 8.0, 8.0, 10.0, 10.0, 10.0),
                        d_scale=0.7)
    t = 11.3
    x = [0.2, -0.15, 0.9, 1.2, -0.4, 0.3, 0.6, -0.5, 0.8, 0.1, -0.2, 0.3]
    T, tq, u_virtual = 25.0, [0.4, -0.3, 0.2], (1.5, -0.8, 0.6)
    phi, th, psi = x[0], x[1], x[2]
    pd, td, sd = x[6], x[7], x[8]
    if form == "channel":
        u = [*tq, *u_virtual]
    else:
        u = [*tq,
             T * math.cos(phi) * math.cos(th) - p.m * p.g,
             T * (math.cos(phi) * math.sin(th) * math.cos(psi) + math.sin(phi) * math.sin(psi)),
             T * (math.cos(phi) * math.sin(th) * math.sin(psi) - math.sin(phi) * math.cos(psi))]
    rho = [p.rho[i] if t >= p.t_rho[i] else 1.0 for i in range(6)]
    b = [p.b_amp[i] * math.sin(p.b_freq[i] * t + p.b_phase[i]) for i in range(6)]
    u_f = [rho[i] * u[i] + b[i] for i in range(6)]
    g = (p.a / p.Ix, p.a / p.Iy, 1 / p.Iz, 1 / p.m, 1 / p.m, 1 / p.m)
    f = ((p.Iy - p.Iz) / p.Ix * td * sd + p.Jr / p.Ix * p.varpi_r * td,
         (p.Iz - p.Ix) / p.Iy * pd * sd - p.Jr / p.Iy * p.varpi_r * pd,
         (p.Ix - p.Iy) / p.Iz * pd * td, 0.0, 0.0, 0.0)
    d = [p.d_scale * math.sin(math.pi * t / p.d_div[i] + p.d_phase[i]) for i in range(6)]
    want = x[6:] + [g[i] * u_f[i] + f[i] + d[i] for i in range(6)]
    plant = Plant(p)
    assert plant.derivative(t, x, T, tq, u_virtual) == pytest.approx(want, rel=1e-13, abs=1e-15)
    plant.x = list(x)
    plant.update_outputs(t, T, tq, u_virtual)
    assert plant.u_f == pytest.approx(u_f, rel=1e-13, abs=1e-15)
    assert plant.b == pytest.approx(b, rel=1e-13, abs=1e-15)
    assert rho[5] == 1.0 and all(abs(v) > 1e-3 for v in f[:3] + tuple(b))


# ----------------------------------------------------------------------------- disturbances
def test_disturbance_values_table1():
    """d_i of Table 1: d1 = sin(pi t/5), d2 = cos(pi t/6), d3 = sin(pi t/7), d4 = cos(pi t/7),
    d5 = sin(pi t/8), d6 = sin(pi t/9); d_scale = 0 switches them off."""
    plant = Plant(PlantParameters())
    for t in (0.0, 0.7, 3.3, 12.0):
        table = (math.sin(math.pi * t / 5), math.cos(math.pi * t / 6), math.sin(math.pi * t / 7),
                 math.cos(math.pi * t / 7), math.sin(math.pi * t / 8), math.sin(math.pi * t / 9))
        for i in range(6):
            assert plant.disturbance(i, t) == pytest.approx(table[i], abs=1e-14)
    off = Plant(PlantParameters(d_scale=0.0))
    assert all(off.disturbance(i, 3.3) == 0.0 for i in range(6))


def test_disturbance_enters_as_acceleration():
    """Faults off, zero inputs, channel form, only disturbances. At zero body rates (f_i = 0)
    every acceleration equals d_i(t) of Table 1 (phi'' = sin(pi t/5), ...). Integrated over 2 s,
    the uncoupled position channels give x_dot(t) = (8/pi)(1 - cos(pi t/8)),
    x(t) = (8/pi)(t - (8/pi) sin(pi t/8)) and, for the cosine d_4, z_dot(t) = (7/pi) sin(pi t/7)."""
    p = fault_free(form="channel", d_scale=1.0, eta0=ZEROS)
    plant = Plant(p)
    for t in (0.4, 1.7, 5.0):
        acc = plant.derivative(t, [0.0] * 12, 0.0, [0.0, 0.0, 0.0], (0.0, 0.0, 0.0))[6:]
        table = (math.sin(math.pi * t / 5), math.cos(math.pi * t / 6), math.sin(math.pi * t / 7),
                 math.cos(math.pi * t / 7), math.sin(math.pi * t / 8), math.sin(math.pi * t / 9))
        assert acc == pytest.approx(table, abs=1e-14)
    t = 2.0
    x = run(plant, t, 1e-2, 0.0, (0.0, 0.0, 0.0))
    c = 8.0 / math.pi
    assert x[10] == pytest.approx(c * (1 - math.cos(math.pi * t / 8)), abs=1e-10)
    assert x[4] == pytest.approx(c * (t - c * math.sin(math.pi * t / 8)), abs=1e-10)
    assert x[9] == pytest.approx(7.0 / math.pi * math.sin(math.pi * t / 7), abs=1e-10)
    assert x[6] > 0.0  # roll rate driven by d_1 > 0 on (0, 2]


# ----------------------------------------------------------------------------- validation
def _raises_naming(name: str, value, **kw):
    with pytest.raises(ValueError) as info:
        PlantParameters(**kw)
    msg = str(info.value)
    assert name in msg, msg
    assert repr(value) in msg, msg
    return msg


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5])
def test_validation_rho_range(bad):
    """rho_i must lie in (0, 1]: 0, -0.1 and 1.5 are rejected with 'rho_2' and the value."""
    msg = _raises_naming("rho_2", bad, rho=(0.8, bad, 0.8, 0.8, 0.8, 0.8))
    assert re.search(r"rho_2 = " + re.escape(repr(bad)), msg)


def test_validation_rho_upper_bound_inclusive():
    """rho_i = 1 (no fault) is allowed."""
    PlantParameters(rho=ONES)


@pytest.mark.parametrize("name,value", [("m", -2.0), ("m", 0.0), ("Ix", math.inf), ("Ix", math.nan),
                                        ("n_sub", 0), ("form", "quaternion"), ("d_scale", -1.0)])
def test_validation_scalars(name, value):
    """Negative/zero mass, non-finite Ix, n_sub = 0, an unknown form, a negative d_scale:
    ValueError naming the parameter and the offending value."""
    _raises_naming(name, value, **{name: value})


def test_validation_tuple_length():
    """A per-channel tuple needs six entries."""
    with pytest.raises(ValueError, match="eta0"):
        PlantParameters(eta0=(0.0, 0.0, 0.0))
