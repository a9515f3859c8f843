"""FMU state: fmi2GetFMUstate / SetFMUstate / (De)SerializeFMUstate of both FMUs, in the closed loop.

The loop is the scenario's (orchestration.study.scenario.CONNECTIONS, Gauss-Seidel, controller first,
external Sect. 5 reference), driven by hand through FmuInstance so that the states can be taken
in the middle of a communication point: after the inputs of t_k were set and the outputs read
(so the controller's cached output and the plant's u_f cache are part of what must round-trip).
"""
from __future__ import annotations

import signal
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy import read_model_description

from orchestration.fmi.build import CONTROLLER, PLANT, fmu_path
from orchestration.fmi.fmuinstance import FmuError, FmuInstance
from orchestration.study.scenario import CONNECTIONS, Scenario, reference_inputs

pytestmark = pytest.mark.fmu
H = 0.001
N_BEFORE = 250  # steps before the snapshot (events have happened, the filters are moving)
K = 200  # steps replayed after it
# an early bias fault on two channels, so the fault signals are live in the replayed window
PLANT_PARAMS = {**Scenario().plant_parameters(), "b_onset_1": 0.1, "b_onset_4": 0.2}
CONTROLLER_PARAMS = {"mu_1": 0.4}
# with measurement noise (Gauss-Markov, so the state carries the noise generator and the last draw)
NOISY_PARAMS = {**PLANT_PARAMS, **{f"sd_eta_{i}": 3e-4 for i in range(1, 7)},
                **{f"sd_eta_dot_{i}": 1e-3 for i in range(1, 7)}, "noise_tc": 0.02, "noise_seed": 5}
# and the noise-aware trigger on, quick enough that its estimate lifts bands before the snapshot
# (on roll, pitch, yaw: the paper's gains pass this noise at about 100 times s2 into beta), and
# the first-order hold on every channel (its latched values and slopes are FMU state too)
NOISY_CONTROLLER = {**CONTROLLER_PARAMS, **{f"noise_k_{i}": 2.0 for i in range(1, 4)}, "noise_tau": 0.01,
                    **{f"hold_slope_{i}": 1.0 for i in range(1, 7)}}


class Loop:
    """controller -> plant Gauss-Seidel loop of the scenario, step by step."""

    def __init__(self, fmu_dir, tag: str, *, initialize: bool = True, plant_params=PLANT_PARAMS,
                 controller_params=CONTROLLER_PARAMS):
        self.c = FmuInstance(fmu_path(CONTROLLER, fmu_dir), f"controller_{tag}")
        self.p = FmuInstance(fmu_path(PLANT, fmu_dir), f"plant_{tag}")
        self.k = 0
        self.controller_params = controller_params
        for inst, params in ((self.c, controller_params), (self.p, plant_params)):
            inst.instantiate()
            inst.setup(0.0, 10.0)
            inst.enter_init()
            if initialize:  # otherwise the instance keeps its defaults (e.g. form = rigid_body)
                inst.set_parameters(params)
            inst.exit_init()
        self.wires = {"controller": ([], []), "plant": ([], [])}
        for conn in CONNECTIONS:
            src, dst = conn.src.split(".", 1), conn.dst.split(".", 1)
            self.wires[dst[0]][0].append(dst[1])
            self.wires[dst[0]][1].append(src[1])
        ref_keys = [k.split(".", 1)[1] for k in reference_inputs(0.0)]
        self.ref_keys = ref_keys
        self.outputs = {
            name: [(v.name, v.type) for v in inst.model_description.modelVariables if v.causality == "output"]
            for name, inst in (("controller", self.c), ("plant", self.p))}

    def inst(self, name):
        return self.c if name == "controller" else self.p

    def communicate(self):
        """Set the inputs at t_k (controller first, then plant from the controller's outputs)."""
        t = self.k * H
        ref = reference_inputs(t)
        dst, src = self.wires["controller"]
        self.c.set(dst + self.ref_keys, self.p.get(src) + [ref[f"controller.{n}"] for n in self.ref_keys])
        dst, src = self.wires["plant"]
        self.p.set(dst, self.c.get(src))

    def read(self) -> bytes:
        """Every output of both FMUs at t_k, packed (bitwise comparison)."""
        parts = []
        for name, outs in self.outputs.items():
            inst = self.inst(name)
            reals = [n for n, t in outs if t == "Real"]
            parts.append(struct.pack(f"{len(reals)}d", *inst.get(reals)))
            for n, t in outs:
                if t != "Real":
                    parts.append(struct.pack("q", int(inst.get_value(n))))
        return b"".join(parts)

    def step(self, n: int) -> list[bytes]:
        rows = []
        for _ in range(n):
            t = self.k * H
            self.c.do_step(t, H)
            self.p.do_step(t, H)
            self.k += 1
            self.communicate()
            rows.append(self.read())
        return rows

    def close(self):
        self.c.close()
        self.p.close()


@pytest.fixture(params=[(PLANT_PARAMS, CONTROLLER_PARAMS), (NOISY_PARAMS, NOISY_CONTROLLER)], ids=["exact", "noise"])
def loop(fmu_dir, request):
    lp = Loop(fmu_dir, "a", plant_params=request.param[0], controller_params=request.param[1])
    try:
        lp.communicate()
        lp.read()
        lp.step(N_BEFORE)
        yield lp
    finally:  # also when the loop failed, so the next test can take the instance names
        lp.close()


@pytest.mark.parametrize("spec", [PLANT, CONTROLLER], ids=lambda s: s.model_name)
def test_capability_flags_declared(fmu_dir, spec):
    cs = read_model_description(str(fmu_path(spec, fmu_dir))).coSimulation
    assert cs.canGetAndSetFMUstate is True
    assert cs.canSerializeFMUstate is True


def test_get_set_state_replays_bitwise(loop):
    if "noise_k_1" in loop.controller_params:  # the estimate the state must carry is live
        s2 = np.array(loop.c.get([f"s2_{i}" for i in range(1, 7)]))
        assert np.any(np.array(loop.c.get([f"s2_eff_{i}" for i in range(1, 7)])) > s2)
    states = (loop.c.get_state(), loop.p.get_state())
    k0, at_snapshot = loop.k, loop.read()
    first = loop.step(K)
    assert first[-1] != at_snapshot  # the loop moved
    for _ in range(2):  # a state stays valid after it was set
        loop.c.set_state(states[0])
        loop.p.set_state(states[1])
        loop.k = k0
        assert loop.read() == at_snapshot  # outputs of t_k before any new input
        assert loop.step(K) == first
    for st in states:
        st.owner.free_state(st)
    assert loop.c._states == [] and loop.p._states == []


def test_serialized_state_restores_in_fresh_instances(loop, fmu_dir):
    states = (loop.c.get_state(), loop.p.get_state())
    blobs = (loop.c.serialize_state(states[0]), loop.p.serialize_state(states[1]))
    assert blobs[0].startswith(b"{") and len(blobs[1]) > 1000
    # serialization is deterministic (pythonfmu calls it twice: size, then bytes)
    assert loop.c.serialize_state(states[0]) == blobs[0]
    k0, at_snapshot = loop.k, loop.read()
    first = loop.step(K)

    # Same instances, through the bytes
    restored = (loop.c.deserialize_state(blobs[0]), loop.p.deserialize_state(blobs[1]))
    loop.c.set_state(restored[0])
    loop.p.set_state(restored[1])
    loop.k = k0
    assert loop.step(K) == first

    # Fresh instances left at their defaults (plant form = rigid_body, mu_1 = 0.5): the state
    # brings the parameters, the cores and the caches
    fresh = Loop(fmu_dir, "fresh", initialize=False)
    try:
        fresh.c.set_state(fresh.c.deserialize_state(blobs[0]))
        fresh.p.set_state(fresh.p.deserialize_state(blobs[1]))
        fresh.k = k0
        assert fresh.read() == at_snapshot
        assert fresh.p.get_value("form") == b"channel" and fresh.c.get_value("mu_1") == 0.4
        assert fresh.step(K) == first
    finally:
        fresh.close()


def test_foreign_or_corrupt_state_is_refused_without_harm(loop):
    """fmi2SetFMUstate of a state that is not this FMU's returns fmi2Fatal (pythonfmu 0.7 has no
    fmi2Error, fmu_common/errors.py) with the reason, leaves the slave as it was, and the refusal
    sticks: the next fmi2DoStep refuses, naming it."""
    plant_blob = loop.p.serialize_state(loop.p.get_state())
    before = loop.read()
    with pytest.raises(FmuError, match="a state of 'quadfmu.QuadrotorPlant'") as foreign:
        loop.c.set_state(loop.c.deserialize_state(plant_blob))
    with pytest.raises(FmuError, match="DeSerializeFMUstate: JSONDecodeError") as corrupt:
        loop.p.set_state(loop.p.deserialize_state(b"\x00not json"))
    assert foreign.value.status == corrupt.value.status == 4
    assert loop.read() == before  # nothing changed (read although FMI allows no call after fatal)
    for inst in (loop.c, loop.p):
        with pytest.raises(FmuError, match="fmi2DoStep after an earlier refusal .*fmi2SetFMUstate"):
            inst.do_step(loop.k * H, H)
    with pytest.raises(ValueError, match="does not belong"):
        loop.c.set_state(loop.p.get_state())


# --------------------------------------------------------------------------------------------
# The closed loop as one container FMU (orchestration/interop/container.py): it runs under plain
# fmpy.simulate_fmu and reproduces the master's Jacobi loop.

@pytest.fixture(scope="module")
def container(fmu_dir, tmp_path_factory):
    pytest.importorskip("fmu_manipulation_toolbox")
    from orchestration.interop.container import build_closed_loop_fmu
    return build_closed_loop_fmu(tmp_path_factory.mktemp("container") / "QuadrotorClosedLoop.fmu", fmu_dir=fmu_dir)


@pytest.fixture(scope="module")
def container_run(container):
    from fmpy import simulate_fmu
    return simulate_fmu(str(container), stop_time=1.0, output_interval=0.001)


def _jacobi_by_hand(fmu_dir, n_steps: int, h: float = H):
    """The container's schedule, replayed through FmuInstance: plant initialized first, then the
    controller with x(t0); each step sets every input from the outputs read after the previous
    step, steps both from t_k = k h, reads every output."""
    from orchestration.study.scenario import STATES
    c = FmuInstance(fmu_path(CONTROLLER, fmu_dir), "controller_jacobi")
    p = FmuInstance(fmu_path(PLANT, fmu_dir), "plant_jacobi")
    to_c = [(x.src.split(".")[1], x.dst.split(".")[1]) for x in CONNECTIONS if x.dst.startswith("controller.")]
    to_p = [(x.src.split(".")[1], x.dst.split(".")[1]) for x in CONNECTIONS if x.dst.startswith("plant.")]
    try:
        for inst, params in ((p, {"form": "channel"}), (c, {"internal_reference": True})):
            inst.instantiate()
            inst.setup(0.0)
            inst.enter_init()
            inst.set_parameters(params)
        p.exit_init()
        c.set([d for _, d in to_c], p.get([s for s, _ in to_c]))
        c.exit_init()
        buf_c, buf_p = p.get([s for s, _ in to_c]), c.get([s for s, _ in to_p])
        rows = [p.get(list(STATES))]
        for k in range(n_steps):
            c.set([d for _, d in to_c], buf_c)
            p.set([d for _, d in to_p], buf_p)
            c.do_step(k * h, h)
            p.do_step(k * h, h)
            buf_c, buf_p = p.get([s for s, _ in to_c]), c.get([s for s, _ in to_p])
            rows.append(p.get(list(STATES)))
        return np.array(rows)
    finally:
        c.close()
        p.close()


def test_container_validates_and_declares_its_interface(container):
    from orchestration.interop.container import CONTROLLER_OUTPUTS
    from orchestration.fmi.fmubuild import validate
    from orchestration.study.scenario import STATES
    assert validate(container) == []
    md = read_model_description(str(container))
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert outputs == {f"plant.{s}" for s in STATES} | {f"controller.{o}" for o in CONTROLLER_OUTPUTS}


def test_container_is_the_jacobi_loop(container_run, fmu_dir):
    from orchestration.study.scenario import STATES, Scenario, run_closed_loop
    got = np.array([container_run[f"plant.{s}"] for s in STATES]).T
    assert len(got) == 1001 and container_run["time"][-1] == pytest.approx(1.0)
    # bitwise: the same FMU calls in the same order with the same doubles
    assert np.array_equal(got, _jacobi_by_hand(fmu_dir, 1000))

    def master(coupling):
        res = run_closed_loop(Scenario(t_stop=1.0, controller={"internal_reference": True}, coupling=coupling),
                              fmu_dir=fmu_dir, build_missing=False)
        return np.array([res[f"plant.{s}"] for s in STATES]).T

    # The master's Jacobi records the controller after setting its inputs, and the controller keeps
    # that sample for t_k although it was computed at its own t_{k-1} + h (1 ulp from k h): the
    # internal reference differs in the last bit now and then (first at 0.482 s), which the loop
    # carries to ~5e-13 over 1 s. 1e-9 leaves room for that, and is 1e6 below the Gauss-Seidel gap.
    assert np.abs(got - master("jacobi")).max() < 1e-9
    assert np.abs(got - master("gauss-seidel")).max() > 1e-3


def _host(fmu, body: str) -> subprocess.CompletedProcess:
    """A plain fmpy host in its own process (a crash is its signal): instantiates and initializes
    `fmu`, then runs `body` with `s` the FMU2Slave and `vr` its value references by name."""
    code = textwrap.dedent(f"""
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description({str(fmu)!r})
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract({str(fmu)!r}),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
        vr = {{v.name: v.valueReference for v in md.modelVariables}}
        s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
        print("ready", flush=True)
    """) + textwrap.dedent(body)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_container_parameters_reach_the_embedded_fmus(flight_container, fmu_dir):
    """Every parameter of both FMUs is a container parameter (plant.NAME, controller.NAME; not
    controller.internal_reference), with the profile's start values, Strings as the value itself
    (the toolbox writes "&#10;rotors"). A host's value goes to the embedded FMU: a valid one
    changes the run, one out of range is refused at fmi2ExitInitializationMode with the FMU's
    reason, where it was ignored before the parameters were exposed."""
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException
    from orchestration.study.profiles import scenario
    md = read_model_description(str(flight_container))
    starts = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
    own = {f"{comp}.{v.name}" for comp, spec in (("plant", PLANT), ("controller", CONTROLLER))
           for v in read_model_description(str(fmu_path(spec, fmu_dir))).modelVariables if v.causality == "parameter"}
    assert set(starts) == own - {"controller.internal_reference"}
    sc = scenario("flight")
    assert starts["plant.actuation"] == "rotors" and starts["controller.attitude_reference"] == "split"
    assert float(starts["controller.s2_1"]) == sc.controller["s2_1"]
    assert float(starts["plant.rho_r_1"]) == sc.plant_parameters()["rho_r_1"]
    base = simulate_fmu(str(flight_container), stop_time=0.5)
    other = simulate_fmu(str(flight_container), stop_time=0.5, start_values={"controller.s2_1": 0.5})
    assert np.abs(other["plant.phi"] - base["plant.phi"]).max() > 1e-6
    with pytest.raises(FMICallException) as e:
        simulate_fmu(str(flight_container), stop_time=0.5, start_values={"controller.mu_1": 2.0})
    assert e.value.function == "fmi2ExitInitializationMode" and e.value.status == 3  # fmi2Error


def test_container_limits_of_the_toolbox_binary(container):
    """README, "What the container does not check": fmu-manipulation-toolbox 2.0's container binary
    (not our code) dies on a value reference it does not have, and takes h = 0 as a step. Pinned,
    so that a toolbox that checks them is noticed and the README updated."""
    r = _host(container, """
        s.getReal([99999])
        print("returned", flush=True)
    """)
    assert "ready" in r.stdout and "returned" not in r.stdout
    assert r.returncode == -signal.SIGSEGV, (r.returncode, r.stderr[-500:])
    r = _host(container, """
        z = vr["plant.z"]
        before = s.getReal([z])
        s.doStep(0.0, 0.0)  # fmpy raises on any status but OK
        print("ok", s.getReal([z]) == before, flush=True)
    """)
    assert r.returncode == 0 and "ok True" in r.stdout, (r.returncode, r.stderr[-500:])


@pytest.fixture(scope="module")
def flight_container(fmu_dir, tmp_path_factory):
    pytest.importorskip("fmu_manipulation_toolbox")
    from orchestration.cli import main
    dest = tmp_path_factory.mktemp("flight_container") / "QuadrotorClosedLoop_flight.fmu"
    assert main(["--fmu-dir", str(fmu_dir), "build-container", "--profile", "flight", "--dest", str(dest)]) == 0
    return dest


def test_flight_container_is_the_jacobi_loop_and_flies(flight_container, fmu_dir):
    """`build-container --profile flight`: the flight profile on the physical vehicle as one FMU,
    stepped at the profile's 5 ms, with the rotor thrusts and the mixer's saturation flag among
    its outputs. Its plant follows our master's Jacobi run of the same profile to 1e-9 over the
    first second (the loop is chaotic, so only the start is compared digit by digit), and under
    plain fmpy over 20 s it meets issue 8's nominal targets: position and yaw within 0.05 after
    12 s, the mixer saturated under 5 % of the time after 2 s."""
    from fmpy import simulate_fmu

    from controller_fmu.reference import paper_reference
    from orchestration.interop.container import ROTOR_OUTPUTS
    from orchestration.study.profiles import scenario
    from orchestration.study.scenario import STATES, run_closed_loop

    md = read_model_description(str(flight_container))
    assert float(md.defaultExperiment.stepSize) == 0.005
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert {f"plant.{o}" for o in ROTOR_OUTPUTS} <= outputs
    run = simulate_fmu(str(flight_container), stop_time=20.0, output_interval=0.005)
    t = run["time"]
    assert len(t) == 4001 and t[-1] == pytest.approx(20.0)

    got = np.array([run[f"plant.{s}"] for s in STATES]).T[:201]
    res = run_closed_loop(scenario("flight", t_stop=1.0, controller={"internal_reference": True}, coupling="jacobi"),
                          fmu_dir=fmu_dir, build_missing=False)
    want = np.array([res[f"plant.{s}"] for s in STATES]).T
    assert want.shape == got.shape and np.abs(got - want).max() < 1e-9

    ref = np.array([paper_reference(tk)[0] for tk in t])  # psi_d, z_d, x_d, y_d
    late = t >= 12.0
    errors = {c: np.abs(run[f"plant.{c}"][late] - ref[late, k]).max() for k, c in enumerate(("psi", "z", "x", "y"))}
    assert max(errors.values()) < 0.05, errors
    assert run["plant.mixer_saturated"][t > 2.0].mean() < 0.05
