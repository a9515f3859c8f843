"""Probe cases of the FMI statuses our FMUs return on bad input, through plain fmpy only.

Each Python case drives one FMU with fmpy.fmi2.FMU2Slave (logging on, fmpy's own logger), makes
one misuse, and exits with the status the FMI call returned. Before it exits it goes on the way
a careless host would (fmi2Terminate, fmi2FreeInstance, a garbage collection and a fresh
instance of the same FMU that runs a step), so a pythonfmu reference-count slip would show as
a signal. The command-line cases are what a user of `fmpy simulate` sees.
What each call returns and why: README "What a host sees on bad input", fmu_common/errors.py.
"""
from probe import Case

CTRL = "{FMU_DIR}/EventTriggeredController.fmu"
PLANT = "{FMU_DIR}/QuadrotorPlant.fmu"

# Run after the PRELUDE of tests/probe.py (FMU_DIR, TMP). `misuse(fmu, vr)` makes the bad call;
# the FMICallException it raises is the status the host got.
HOST = r'''
import gc
import math
from ctypes import byref, c_double
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


def instance(name, model, params=None, initialize=True, exit_init=True):
    path = str(FMU_DIR / f"{model}.fmu")
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, str(TMP / name)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.instantiate(loggingOn=True)
    if initialize:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for k, v in (params or {}).items():
            (fmu.setString if isinstance(v, str) else fmu.setReal)([vr[k]], [v])
        if exit_init:
            fmu.exitInitializationMode()
    return fmu, vr


def ignore(call):
    """Make a call and ignore the status it returns, as a careless host would."""
    try:
        call()
    except FMICallException as e:
        print(f"ignored: {e.function} returned fmi2{STATUS[e.status].capitalize()}", flush=True)


def set_and_free(fmu, state):
    """fmi2SetFMUstate, then fmi2FreeFMUstate of the state whatever the set returned. (The case
    set_state_garbage_left_alive is the host that never frees it: README, "What a host sees on
    bad input".)"""
    try:
        fmu.setFMUstate(state)
    finally:
        fmu.freeFMUstate(state)


def probe(model, misuse, **kwargs):
    fmu, vr = instance("probed", model, **kwargs)
    try:
        misuse(fmu, vr)
    except FMICallException as e:
        got = f"{e.function} returned fmi2{STATUS[e.status].capitalize()}"
    else:
        got = "every call returned fmi2OK"
    print(got, flush=True)
    # a careless host goes on; none of this may crash
    for call in (fmu.terminate, fmu.freeInstance):
        try:
            call()
        except FMICallException as e:
            print(f"then {e.function} returned fmi2{STATUS[e.status].capitalize()}", flush=True)
    gc.collect()
    again, _ = instance("again", model)
    again.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    again.terminate()
    again.freeInstance()
    gc.collect()
    print("no crash after the misuse", flush=True)
    raise SystemExit(got)
'''


def _case(name, what, status, message, model, misuse, **kwargs):
    """`status`: regex of the status line probe() prints; `message`: regex of the FMU's reason
    (fmpy's logger prints it during the call, on stdout; the Python logger on stderr)."""
    call = f"probe({model!r}, {misuse}{''.join(f', {k}={v!r}' for k, v in kwargs.items())})"
    expect = f"(?=.*{status})(?=.*{message})(?=.*no crash after the misuse)"
    return Case(name, what, expect, code=HOST + call, exit_codes=[1])


def _cli(name, what, fmu, start_values, expect):
    return Case(name, what, expect + r".*status 4 \(fatal\)",
                argv=["fmpy", "simulate", fmu, "--stop-time", "0.01", "--output-interval", "0.001",
                      "--output-file", "{TMP}/out.csv", "--start-values", *start_values],
                exit_codes=[1])


FATAL_EXIT = r"fmi2ExitInitializationMode returned fmi2Fatal"

CASES = [
    # 1. a refused parameter: fmi2ExitInitializationMode, one case per kind of refusal
    _cli("cli_controller_range", "fmpy simulate, a controller gain outside its range", CTRL,
         ["mu_1", "2"], r"controller parameter mu_1 = 2\.0 is outside the valid range \(0, 1\)"),
    _cli("cli_controller_string", "fmpy simulate, an unknown controller scheme", CTRL,
         ["scheme", "bogus"], r"controller parameter scheme = 'bogus' is outside the valid range"),
    _cli("cli_controller_odd_integer", "fmpy simulate, an even n1", CTRL,
         ["n1", "4"], r"controller parameter n1 = 4 is outside the valid range positive odd integers"),
    _cli("cli_controller_coupled", "fmpy simulate, s1 below s2/(1 - mu)", CTRL,
         ["s1_4", "1.5"], r"controller parameter s1_4 = 1\.5 is outside the valid range \(s2/\(1 - mu\), inf\)"),
    _cli("cli_controller_nan", "fmpy simulate, a NaN gain", CTRL,
         ["R_1", "nan"], r"controller parameter R_1 = nan is outside the valid range: finite numbers"),
    _cli("cli_plant_range", "fmpy simulate, an effectiveness above 1", PLANT,
         ["rho_1", "1.5"], r"plant parameter rho_1 = 1\.5 is outside the valid range \(0, 1\]"),
    _cli("cli_plant_string", "fmpy simulate, an unknown plant form", PLANT,
         ["form", "bogus"], r"plant parameter form = 'bogus' is outside the valid range"),
    _cli("cli_plant_integer", "fmpy simulate, zero RK4 sub-steps", PLANT,
         ["n_sub", "0"], r"plant parameter n_sub = 0 is outside the valid range integers >= 1"),
    _cli("cli_plant_limits", "fmpy simulate, an upper thrust limit at the lower one", PLANT,
         ["tau_T_max", "0"], r"plant parameter tau_T_max = 0\.0 is outside the valid range \(0\.0, inf\]"),
    _case("fixed_parameter_after_init", "fmi2SetReal of a fixed parameter (mu_1) after initialization",
          r"fmi2SetReal returned fmi2Fatal",
          r"parameter mu_1 is fixed: it can be set only before fmi2ExitInitializationMode, not in the step phase",
          "EventTriggeredController", "lambda f, vr: f.setReal([vr['mu_1']], [0.3])"),
    _case("fixed_parameter_after_init_plant", "fmi2SetString of a fixed parameter (form) after initialization",
          r"fmi2SetString returned fmi2Fatal",
          r"parameter form is fixed: it can be set only before fmi2ExitInitializationMode",
          "QuadrotorPlant", "lambda f, vr: f.setString([vr['form']], ['rigid_body'])"),
    _case("exit_init_status", "fmi2ExitInitializationMode with mu_1 = 2, plain FMU2Slave",
          FATAL_EXIT, r"controller parameter mu_1 = 2\.0", "EventTriggeredController",
          "lambda f, vr: f.exitInitializationMode()", params={"mu_1": 2.0}, exit_init=False),
    _case("exit_init_status_string", "fmi2ExitInitializationMode with form = bogus, plain FMU2Slave",
          FATAL_EXIT, r"plant parameter form = 'bogus'", "QuadrotorPlant",
          "lambda f, vr: f.exitInitializationMode()", params={"form": "bogus"}, exit_init=False),
    Case("simulate_fmu_raises", "fmpy.simulate_fmu with a refused parameter raises",
         r"FMICallException: fmi2ExitInitializationMode failed with status 4 \(fatal\)",
         code="from fmpy import simulate_fmu\n"
              "simulate_fmu(str(FMU_DIR / 'EventTriggeredController.fmu'), stop_time=0.01, "
              "output_interval=0.001, start_values={'mu_1': 2.0})\n", exit_codes=[1]),
    # 2. fmi2SetFMUstate with a state that is not this FMU's
    _case("set_state_garbage", "fmi2SetFMUstate with a state deserialized from garbage bytes",
          r"fmi2SetFMUstate returned fmi2Fatal", r"JSONDecodeError", "EventTriggeredController",
          "lambda f, vr: set_and_free(f, f.deSerializeFMUstate(b'garbage'))"),
    _case("set_state_garbage_left_alive", "fmi2SetFMUstate with a garbage state the host never frees, "
          "then a new instance", r"fmi2SetFMUstate returned fmi2Fatal", r"JSONDecodeError",
          "EventTriggeredController", "lambda f, vr: f.setFMUstate(f.deSerializeFMUstate(b'garbage'))"),
    _case("set_state_foreign", "fmi2SetFMUstate with the plant's state in the controller",
          r"fmi2SetFMUstate returned fmi2Fatal", r"a state of 'quadfmu\.QuadrotorPlant', not of "
          r"'quadfmu\.EventTriggeredController'", "EventTriggeredController",
          "lambda f, vr: set_and_free(f, f.deSerializeFMUstate("
          "(lambda p: p.serializeFMUstate(p.getFMUstate()))(instance('plant', 'QuadrotorPlant')[0])))"),
    # 3. fmi2DoStep outside its lifecycle or with a bad step size
    _case("do_step_negative_h", "fmi2DoStep with h = -1e-3",
          r"fmi2DoStep returned fmi2Fatal", r"communicationStepSize = -0\.001 is outside the valid range \(0, inf\)",
          "EventTriggeredController", "lambda f, vr: f.doStep(0.0, -1e-3)"),
    _case("do_step_zero_h", "fmi2DoStep with h = 0",
          r"fmi2DoStep returned fmi2Fatal", r"communicationStepSize = 0\.0 is outside the valid range",
          "QuadrotorPlant", "lambda f, vr: f.doStep(0.0, 0.0)"),
    _case("do_step_nan_h", "fmi2DoStep with h = nan",
          r"fmi2DoStep returned fmi2Fatal", r"communicationStepSize = nan is outside the valid range",
          "EventTriggeredController", "lambda f, vr: f.doStep(0.0, math.nan)"),
    _case("do_step_nan_time", "fmi2DoStep at t = nan",
          r"fmi2DoStep returned fmi2Fatal", r"currentCommunicationPoint = nan is not finite",
          "QuadrotorPlant", "lambda f, vr: f.doStep(math.nan, 1e-3)"),
    _case("do_step_before_init", "fmi2DoStep right after fmi2Instantiate",
          r"fmi2DoStep returned fmi2Fatal", r"fmi2DoStep in the instantiated phase",
          "EventTriggeredController", "lambda f, vr: f.doStep(0.0, 1e-3)", initialize=False),
    _case("do_step_after_terminate", "fmi2DoStep after fmi2Terminate",
          r"fmi2DoStep returned fmi2Fatal", r"fmi2DoStep in the terminated phase",
          "QuadrotorPlant", "lambda f, vr: (f.terminate(), f.doStep(0.0, 1e-3))"),
    _case("exit_init_twice", "fmi2ExitInitializationMode a second time",
          r"fmi2ExitInitializationMode returned fmi2Fatal", r"in the step phase",
          "EventTriggeredController", "lambda f, vr: f.exitInitializationMode()"),
    _case("enter_init_twice", "fmi2EnterInitializationMode a second time",
          r"fmi2EnterInitializationMode returned fmi2Fatal", r"in the initialization phase",
          "QuadrotorPlant", "lambda f, vr: f.enterInitializationMode()", exit_init=False),
    # 4. a non-finite input: refused by fmi2SetReal itself
    _case("nan_input", "fmi2SetReal of NaN into a measured state",
          r"fmi2SetReal returned fmi2Fatal", r"input theta = nan is not finite",
          "EventTriggeredController", "lambda f, vr: f.setReal([vr['theta']], [math.nan])"),
    _case("inf_input", "fmi2SetReal of inf into the thrust input",
          r"fmi2SetReal returned fmi2Fatal", r"input tau_T = inf is not finite",
          "QuadrotorPlant", "lambda f, vr: f.setReal([vr['tau_T']], [math.inf])"),
    _case("step_after_nan_input", "fmi2DoStep after a refused NaN input, ignoring the refusal",
          r"fmi2DoStep returned fmi2Fatal", r"after an earlier refusal \(fmi2SetReal: ValueError: input psi_d = nan",
          "EventTriggeredController",
          "lambda f, vr: (ignore(lambda: f.setReal([vr['psi_d']], [math.nan])), f.doStep(0.0, 1e-3))"),
    # 5. a value reference that names no variable (or one of another type)
    _case("get_real_unknown_vr", "fmi2GetReal with vr = 99999",
          r"fmi2GetReal returned fmi2Fatal", r"valueReference 99999 names no variable of this FMU",
          "EventTriggeredController", "lambda f, vr: f.getReal([99999])"),
    _case("set_real_unknown_vr", "fmi2SetReal with vr = 99999",
          r"fmi2SetReal returned fmi2Fatal", r"valueReference 99999 names no variable of this FMU",
          "QuadrotorPlant", "lambda f, vr: f.setReal([99999], [1.0])"),
    _case("get_boolean_of_a_real", "fmi2GetBoolean of a Real variable",
          r"fmi2GetBoolean returned fmi2Fatal", r"is 'tau_T', of type Real, not Boolean",
          "EventTriggeredController", "lambda f, vr: f.getBoolean([vr['tau_T']])"),
    _case("set_real_of_an_output", "fmi2SetReal of an output",
          r"fmi2SetReal returned fmi2Fatal", r"'z' \(valueReference \d+, causality output\) cannot be set",
          "QuadrotorPlant", "lambda f, vr: f.setReal([vr['z']], [0.0])"),
]
