"""Adapter tier: the Fmi2Slave subclasses instantiated in-process, without an FMU or fmpy."""
from __future__ import annotations

import gc
import logging
import math
import re
import sys

import pytest

from controller_fmu.adapter import EventTriggeredControllerAdapter
from fmu_common.errors import ENTRY_POINTS, REFUSAL_LOGGER, FmiRefusal
from plant_fmu.adapter import QuadrotorPlantAdapter


def _set(slave, name, value):
    var = next(v for v in slave.vars.values() if v.name == name)
    var.setter(value)


def _get(slave, name):
    return next(v for v in slave.vars.values() if v.name == name).getter()


def _vr(slave, name):
    return next(v.value_reference for v in slave.vars.values() if v.name == name)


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
    """The adapter refuses by raising FmiRefusal (fmi2Fatal for the host, fmu_common/errors.py)
    with the reason, and every later step refuses, naming the first refusal."""
    with pytest.raises(FmiRefusal, match=pattern):
        call()
    with pytest.raises(FmiRefusal, match="fmi2DoStep after an earlier refusal") as later:
        slave.do_step(0.0, 0.001)
    assert re.search(pattern, str(later.value))


def test_controller_outputs_in_initialization_mode_use_the_parameters_set():
    """A master that propagates initial values reads the controller's outputs before
    fmi2ExitInitializationMode: they are computed with the parameters set so far (m = 3 kg: the
    hover command is 3 g, not the default 2 g), with the defaults while the parameters are not
    valid, and the exit then names the bad one."""
    c = EventTriggeredControllerAdapter(instance_name="ctrl")
    c.enter_initialization_mode()
    assert _get(c, "tau_T") == pytest.approx(2.0 * 9.8, rel=1e-12)
    _set(c, "m", 3.0)
    assert _get(c, "tau_T") == pytest.approx(3.0 * 9.8, rel=1e-12)
    _set(c, "s1_1", 0.1)  # below s2_1/(1 - mu_1)
    assert _get(c, "tau_T") == pytest.approx(2.0 * 9.8, rel=1e-12)
    _refused(c, c.exit_initialization_mode, r"controller parameter s1_1 = 0\.1 is outside the valid range")


def test_plant_adapter_refuses_bad_rho_with_its_name():
    p = QuadrotorPlantAdapter(instance_name="plant")
    _set(p, "rho_2", 1.5)
    _refused(p, p.exit_initialization_mode, r"rho_2 = 1\.5.*\(0, 1\]")


def test_plant_adapter_refuses_non_finite_input_when_it_is_set():
    p = QuadrotorPlantAdapter(instance_name="plant")
    p.exit_initialization_mode()
    before = _get(p, "tau_psi")
    _refused(p, lambda: p.set_real([_vr(p, "tau_psi")], [math.nan]), "input tau_psi = nan is not finite")
    assert _get(p, "tau_psi") == before  # never stored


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
    _refused(c, lambda: c.set_real([_vr(c, "theta_dot")], [math.inf]), "input theta_dot = inf is not finite")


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
    boolean = _vr(c, "event_1")
    with pytest.raises(FmiRefusal, match=f"valueReference {boolean} is 'event_1', of type Boolean, not Real"):
        c.get_real([boolean])
    c = _controller()
    phi = _vr(c, "phi")  # an input: settable in the step phase
    c.set_real([phi], [0.5])
    assert c.get_real([phi]) == [0.5]


def test_fixed_parameter_is_refused_after_initialization():
    """FMI 2.0: a fixed parameter may be set only before fmi2ExitInitializationMode."""
    c = EventTriggeredControllerAdapter(instance_name="ctrl")
    mu_1 = _vr(c, "mu_1")
    c.set_real([mu_1], [0.3])  # instantiated phase: allowed
    c.exit_initialization_mode()
    with pytest.raises(FmiRefusal, match="parameter mu_1 is fixed: it can be set only before "
                                         "fmi2ExitInitializationMode, not in the step phase"):
        c.set_real([mu_1], [0.4])
    assert c.get_real([mu_1]) == [0.3]


@pytest.mark.parametrize("adapter", [QuadrotorPlantAdapter, EventTriggeredControllerAdapter])
def test_every_pythonfmu_entry_point_is_guarded(adapter):
    """Each slave method pythonfmu 0.7 calls on the instance turns an exception into a refusal."""
    for name, call in ENTRY_POINTS.items():
        assert getattr(adapter, name).fmi_call == call, name


@pytest.mark.parametrize("call, args, pattern", [
    ("get_real", ([99999],), r"fmi2GetReal: valueReference 99999 names no variable of this FMU \(valid: 0 \.\. \d+\)"),
    ("set_real", ([99999], [1.0]), "fmi2SetReal: valueReference 99999 names no variable"),
    ("get_integer", ([99999],), "fmi2GetInteger: valueReference 99999 names no variable"),
    ("get_boolean", (["tau_T"],), "fmi2GetBoolean: valueReference \\d+ is 'tau_T', of type Real, not Boolean"),
    ("get_string", (["mu_1"],), "fmi2GetString: valueReference \\d+ is 'mu_1', of type Real, not String"),
    ("set_integer", (["n_tx_1"], [3]), r"fmi2SetInteger: 'n_tx_1' \(valueReference \d+, causality output\) cannot be set"),
    ("set_real", (["tau_T"], [1.0]), r"fmi2SetReal: 'tau_T' \(valueReference \d+, causality output\) cannot be set"),
    ("set_boolean", (["event_1"], [True]), "causality output\\) cannot be set"),
    ("set_string", ([99999], ["x"]), "fmi2SetString: valueReference 99999 names no variable"),
])
def test_bad_value_reference_is_refused_with_what_it_is(call, args, pattern):
    c = _controller()
    vrs = [_vr(c, v) if isinstance(v, str) else v for v in args[0]]
    tau_T = _get(c, "tau_T")
    _refused(c, lambda: getattr(c, call)(vrs, *args[1:]), pattern)
    assert _get(c, "tau_T") == tau_T


@pytest.mark.parametrize("t, h, pattern", [
    (0.0, -1e-3, r"communicationStepSize = -0\.001 is outside the valid range \(0, inf\)"),
    (0.0, 0.0, r"communicationStepSize = 0\.0 is outside"),
    (0.0, math.nan, r"communicationStepSize = nan is outside"),
    (0.0, math.inf, r"communicationStepSize = inf is outside"),
    (math.nan, 1e-3, r"currentCommunicationPoint = nan is not finite"),
])
@pytest.mark.parametrize("adapter", [QuadrotorPlantAdapter, EventTriggeredControllerAdapter])
def test_bad_step_is_refused(adapter, t, h, pattern):
    slave = adapter(instance_name="s")
    slave.exit_initialization_mode()
    _refused(slave, lambda: slave.do_step(t, h), pattern)


@pytest.mark.parametrize("adapter", [QuadrotorPlantAdapter, EventTriggeredControllerAdapter])
def test_lifecycle_is_checked(adapter):
    """fmi2DoStep only between fmi2ExitInitializationMode and fmi2Terminate; exit only once."""
    early = adapter(instance_name="s")
    _refused(early, lambda: early.do_step(0.0, 1e-3), "fmi2DoStep in the instantiated phase")
    twice = adapter(instance_name="s")
    twice.enter_initialization_mode()
    twice.exit_initialization_mode()
    assert twice.do_step(0.0, 1e-3) is True
    _refused(twice, twice.exit_initialization_mode, "fmi2ExitInitializationMode in the step phase")
    late = adapter(instance_name="s")
    late.exit_initialization_mode()
    late.terminate()
    _refused(late, lambda: late.do_step(0.0, 1e-3), "fmi2DoStep in the terminated phase")


def test_refused_state_leaves_the_slave_as_it_was():
    c = _controller()
    c.do_step(0.0, 1e-3)
    before = c._get_fmu_state()
    foreign = {**before, "kind": "quadfmu.QuadrotorPlant"}
    with pytest.raises(FmiRefusal, match="a state of 'quadfmu.QuadrotorPlant', not of 'quadfmu.EventTriggeredController'"):
        c._set_fmu_state(foreign)
    after = c._get_fmu_state()
    assert after["internal"] == {**before["internal"], "failure": after["internal"]["failure"]}
    assert after["variables"] == before["variables"]
    # a state taken before the refusal brings the instance back (failure and phase included)
    c._set_fmu_state(before)
    assert c.do_step(1e-3, 1e-3) is True


def test_refusal_gives_back_the_references_pythonfmu_releases(monkeypatch):
    """pythonfmu 0.7 releases the class, the slave and its log queue once per exception
    (fmu_common/errors.py); the refusal adds exactly one reference to each, nothing else."""
    # pytest's log capture keeps references of its own (counted without it: one per refusal)
    monkeypatch.setattr(logging.getLogger(REFUSAL_LOGGER), "disabled", True)
    c = _controller()
    objs = (type(c), c, c.log_queue)
    gc.collect()
    before = [sys.getrefcount(o) for o in objs]
    with pytest.raises(FmiRefusal):
        c.get_real([99999])
    gc.collect()  # the exception's traceback cycle holds the slave until then
    assert [sys.getrefcount(o) for o in objs] == [n + 1 for n in before]
    c.log("queued before the refusal")
    try:
        c.do_step(0.0, -1.0)
    except FmiRefusal as e:  # not pytest.raises: its ExceptionInfo would keep the traceback alive
        text = str(e)
    gc.collect()
    assert [sys.getrefcount(o) for o in objs] == [n + 2 for n in before]
    # what was queued travels in the exception text (pythonfmu's flush would lose the exception)
    assert text.splitlines()[0] == "queued before the refusal" and c.log_queue == []
