"""Adapter tier: the Fmi2Slave subclasses instantiated in-process, without an FMU or fmpy."""
from __future__ import annotations

import math
import re

import pytest
from pythonfmu.enums import Fmi2Status

from controller_fmu.adapter import EventTriggeredControllerAdapter
from plant_fmu.adapter import QuadrotorPlantAdapter


def _set(slave, name, value):
    var = next(v for v in slave.vars.values() if v.name == name)
    var.setter(value)


def _get(slave, name):
    return next(v for v in slave.vars.values() if v.name == name).getter()


def test_plant_adapter_hovers_at_trim_thrust():
    """Fault-free, undisturbed plant at tau_T = m g stays where it is (eq. 1 at the trim)."""
    p = QuadrotorPlantAdapter(instance_name="plant")
    for i in range(1, 7):
        _set(p, f"rho_{i}", 1.0)
        _set(p, f"b_amp_{i}", 0.0)
    _set(p, "d_scale", 0.0)
    _set(p, "eta0_3", 0.0)
    _set(p, "tau_T", 2.0 * 9.8)
    p.setup_experiment(0.0, None, None)
    p.exit_initialization_mode()
    for k in range(100):
        assert p.do_step(k * 0.01, 0.01)
    assert _get(p, "z") == pytest.approx(1.0, abs=1e-12)
    assert _get(p, "x") == pytest.approx(1.0, abs=1e-12)
    assert _get(p, "u_f_4") == pytest.approx(0.0, abs=1e-12)


def _refused(slave, call, pattern):
    """The adapter refuses by logging an error and failing every later step (fmu_common/errors.py)."""
    assert call() is False
    last = slave.log_queue[-1]
    assert last.status == Fmi2Status.error
    assert re.search(pattern, last.msg), last.msg
    assert slave.do_step(0.0, 0.001) is False


def test_plant_adapter_refuses_bad_rho_with_its_name():
    p = QuadrotorPlantAdapter(instance_name="plant")
    _set(p, "rho_2", 1.5)
    _refused(p, p.exit_initialization_mode, r"rho_2 = 1\.5.*\(0, 1\]")


def test_plant_adapter_refuses_non_finite_input():
    p = QuadrotorPlantAdapter(instance_name="plant")
    p.exit_initialization_mode()
    _set(p, "tau_psi", math.nan)
    _refused(p, lambda: p.do_step(0.0, 0.001), "tau_psi = nan")


def test_plant_faulted_output_follows_current_input():
    """u_f has direct feedthrough: it changes as soon as the input is set, before any step."""
    p = QuadrotorPlantAdapter(instance_name="plant")
    p.exit_initialization_mode()
    _set(p, "tau_psi", 2.0)
    assert _get(p, "u_f_3") == pytest.approx(0.8 * 2.0)  # rho_3 = 0.8, no bias before 8 s
    _set(p, "tau_psi", -1.0)
    assert _get(p, "u_f_3") == pytest.approx(-0.8)


def _controller(**params):
    c = EventTriggeredControllerAdapter(instance_name="ctrl")
    for k, v in params.items():
        _set(c, k, v)
    c.setup_experiment(0.0, None, None)
    c.exit_initialization_mode()
    for name, v in zip(("phi", "theta", "psi", "z", "x", "y"), (0, 0, math.pi / 4, 1, 1, 0)):
        _set(c, name, v)
    return c


def test_controller_outputs_are_repeatable_until_inputs_change():
    """Reading outputs twice at one sample gives the same values; a new input changes them."""
    c = _controller()
    first = [_get(c, f"u_a_{i}") for i in range(1, 7)]
    again = [_get(c, f"u_a_{i}") for i in range(1, 7)]
    assert first == again
    _set(c, "z", 1.5)
    assert _get(c, "u_a_4") != first[3]


def test_controller_step_latches_first_transmission():
    c = _controller()
    assert [_get(c, f"event_{i}") for i in range(1, 7)] == [True] * 6
    u_before = _get(c, "u_a_4")
    assert c.do_step(0.0, 0.001)
    # n_tx_i counts the latched first transmission plus this sample's event
    assert [_get(c, f"n_tx_{i}") for i in range(1, 7)] == [1 + _get(c, f"event_{i}") for i in range(1, 7)]
    # inputs unchanged and errors barely moved: below the threshold, u_a stays held
    assert _get(c, "event_4") is False
    assert _get(c, "u_a_4") == u_before


def test_controller_refuses_mu_outside_unit_interval():
    c = EventTriggeredControllerAdapter(instance_name="ctrl")
    _set(c, "mu_3", 1.0)
    _refused(c, c.exit_initialization_mode, r"mu_3 = 1\.0.*\(0, 1\)")


def test_controller_refuses_s1_below_bound():
    c = EventTriggeredControllerAdapter(instance_name="ctrl")
    _set(c, "s1_4", 1.5)  # s2_4 = 1, mu = 0.5: needs s1 > 2
    _refused(c, c.exit_initialization_mode, r"s1_4 = 1\.5")


def test_controller_refuses_non_finite_measurement():
    c = _controller()
    _set(c, "theta_dot", math.inf)
    _refused(c, lambda: c.do_step(0.0, 0.001), "theta_dot = inf")


def test_controller_internal_reference_ignores_reference_inputs():
    c = _controller(internal_reference=True)
    base = _get(c, "v1_5")
    _set(c, "x_d", 123.0)
    assert _get(c, "v1_5") == base
    assert base == pytest.approx(1.0 - 0.0)  # x(0) = 1, x_d(0) = sin(0)


def test_fast_real_access_matches_pythonfmu_and_rejects_other_types():
    """FastRealAccess returns what pythonfmu's own get_real would, and refuses a non-Real vr."""
    from pythonfmu import Fmi2Slave

    c = _controller()
    reals = [v.value_reference for v in c.vars.values() if type(v).__name__ == "Real"]
    assert c.get_real(reals) == Fmi2Slave.get_real(c, reals)
    boolean = next(v.value_reference for v in c.vars.values() if v.name == "event_1")
    with pytest.raises(TypeError, match=f"valueReference={boolean}"):
        c.get_real([boolean])
    c.set_real([c.vars[reals[0]].value_reference], [0.5])
    assert c.get_real([reals[0]]) == [0.5]
