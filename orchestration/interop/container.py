"""The closed loop of orchestration.study.scenario as ONE co-simulation FMU (an FMU container).

For tools that import one FMU at a time: `fmpy simulate fmus/QuadrotorClosedLoop.fmu` runs the
paper's loop (plant form = channel, internal Sect. 5 reference) with no Python scripting, and
`fmus/QuadrotorClosedLoop_flight.fmu` (`quadfmu build-container --profile flight`) the flight
profile on the physical vehicle, with the start values of orchestration.study.profiles.

Built with fmu-manipulation-toolbox 2.0 (`FMUContainer`): its container binary loads the two
pythonfmu FMUs from its resources and runs them in the host's Python interpreter (an FMU that
needsExecutionTool, as are its parts). fmpy 0.3.32's own container builder (fmpy.container_fmu)
was tried and does not work as shipped (README "One closed-loop FMU").

Coupling inside the container: the toolbox's default "parallel" mode is JACOBI. Each internal
step (the profile's h: 1 ms paper, 5 ms the rotor profiles) sets every embedded input from the
outputs read after the previous step, steps both FMUs from t_k = k h, then reads every output.
The controller's commands therefore reach the plant one step late: the plant integrates
[t_k, t_k + h) with the controller output evaluated at t_k from x(t_{k-1}). That is
orchestration.fmi.master's coupling="jacobi". The plant is placed first in the configuration, so
the toolbox initializes it first (its initialization order cuts the loop before the first FMU).
The controller then starts its filters from x(t0), not from zero inputs. The container's outputs
are live reads of the embedded FMUs. The exposed controller outputs at t_k are therefore the
command the plant gets over [t_k, t_k + h), not the sample the controller latches at t_k.
"""
from __future__ import annotations

import logging
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

from ..fmi.fmubuild import rewrite_zip
from ..study.scenario import CONNECTIONS, STATES, Scenario
from ..fmi.master import check_step
from .bindings import bind, default_archive, read_variables, scenario_parameters

# controller outputs exposed next to the 12 plant states
CONTROLLER_OUTPUTS = ("tau_T", "tau_phi", "tau_theta", "tau_psi", "u_a_4", "u_a_5", "u_a_6", "phi_d", "theta_d",
                      *(f"n_tx_{i}" for i in range(1, 7)))
# and, on a rotor plant (actuation = "rotors"), the rotor thrusts and whether the mixer saturated
ROTOR_OUTPUTS = ("f_1", "f_2", "f_3", "f_4", "mixer_saturated")
# the controller's reference inputs: unconnected, the controller makes the reference itself
REFERENCE_INPUTS = tuple(f"{n}{d}" for d in ("", "_dot") for n in ("psi_d", "z_d", "x_d", "y_d"))
COUPLING = "jacobi"  # what the container does, in orchestration.fmi.master's terms
# the one embedded parameter not exposed: the container has no reference inputs of its own
HIDDEN = ("controller", "internal_reference")


@contextmanager
def _expected_warnings_to_debug():
    """The toolbox warns of every embedded output that the container does not expose (all but
    the ones above, by design) and of the plant -> controller -> plant loop (cut as the module
    docstring says), and logs as errors the controller's reference inputs, which no link drives
    because the controller makes the reference itself (internal_reference). Those become debug
    messages (`quadfmu -v`) while the container is built; any other message passes as it is."""
    toolbox, ours = logging.getLogger("fmu_manipulation_toolbox"), logging.getLogger("quadfmu.container")
    reference_inputs = tuple(f"/{name}' is not connected" for name in REFERENCE_INPUTS)

    def demote(record: logging.LogRecord) -> bool:
        msg = record.getMessage()
        if ((record.levelno == logging.WARNING
             and ((msg.startswith("Output '") and msg.endswith("' is not connected")) or msg.startswith("Loop of links")))
                or (record.levelno == logging.ERROR and msg.startswith("Input '") and msg.endswith(reference_inputs))):
            ours.debug("fmu-manipulation-toolbox: %s", msg)
            return False
        return True

    toolbox.addFilter(demote)
    try:
        yield
    finally:
        toolbox.removeFilter(demote)


def _start_literal(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def build_closed_loop_fmu(dest: Path | str | None = None, *, fmu_dir: Path | str = "fmus",
                          scenario: Optional[Scenario] = None, fmi: int = 2) -> Path:
    """Build (when missing or stale) the two FMUs into fmu_dir, then the container FMU at dest
    (default: default_archive(".fmu", scenario.profile, fmi, fmu_dir), next to the FMUs).

    scenario: the start values of the embedded FMUs (default Scenario(), the paper's loop; an
    orchestration.study.profiles.scenario for another profile), on top of the controller's
    internal_reference = true; its h is the container's internal step. They are checked before
    anything is built (orchestration/interop/bindings.py). fmi: 2 embeds the FMI 2.0 pair in an
    FMI 2.0 container, 3 the FMI 3.0 pair in an FMI 3.0 one. Outputs: plant.<state> for the 12
    states, controller.<name> for CONTROLLER_OUTPUTS and, on a rotor plant, plant.<name> for
    ROTOR_OUTPUTS. Parameters (FMI 2.0): every parameter of both FMUs as plant.<name> and
    controller.<name>, but controller.internal_reference, with these start values; a host's value
    goes to the embedded FMU, which checks it at fmi2ExitInitializationMode.
    """
    from ..fmi.build3 import pair_paths

    try:
        from fmu_manipulation_toolbox.container import FMUContainer
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("building the container needs fmu-manipulation-toolbox 2.0, which the project's "
                          "interop extra installs: pip install '.[interop]' from the checkout, or "
                          "pip install 'fmu-manipulation-toolbox==2.0'") from e

    sc = scenario or Scenario()
    check_step(sc.h)
    paths = pair_paths(fmu_dir, fmi)  # refuses an fmi other than 2 or 3
    dest = Path(dest) if dest is not None else default_archive(".fmu", sc.profile, fmi, fmu_dir)
    params = scenario_parameters(sc)
    variables = {name: read_variables(name, path) for name, path in paths.items()}
    start = {name: bind(name, path, variables[name], params[name]) for name, path in paths.items()}
    files = {name: path.name for name, path in paths.items()}
    # FMI 2.0 only: the toolbox's FMI 3.0 container takes a host's value of an exposed parameter
    # and never passes it on (measured: mu_1 = 2 ran, s2_1 = 0.5 changed nothing)
    exposed = {name: [v for v, mv in variables[name].items()
                      if fmi == 2 and mv.causality == "parameter" and (name, v) != HIDDEN] for name in paths}

    stage = Path(tempfile.mkdtemp(prefix="quadfmu_container_"))
    try:
        # FMUContainer reads the FMUs from, and builds inside, one folder: a private copy
        for path in paths.values():
            shutil.copy2(path, stage / path.name)
        with _expected_warnings_to_debug():
            box = _assemble(FMUContainer(dest.stem, stage, fmi_version=fmi), files, start, exposed, sc)
            box.make_fmu(f"{dest.stem}.fmu", step_size=sc.h)  # parallel (Jacobi), mono-thread
        # next to dest under a temporary name, then renamed (the stage may be on another file system)
        rewrite_zip(stage / f"{dest.stem}.fmu", dest, _plain_string_starts, extra={})
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return dest


def _assemble(box, files: dict, start: dict, exposed: dict, sc: Scenario):
    """The container's configuration: links, start values, the exposed parameters, outputs."""
    box.get_fmu(files["plant"])  # first: initialized first (see the module docstring)
    box.get_fmu(files["controller"])
    for conn in CONNECTIONS:
        (src_comp, src_var), (dst_comp, dst_var) = conn.src.split(".", 1), conn.dst.split(".", 1)
        box.add_link(files[src_comp], src_var, files[dst_comp], dst_var)
    for comp in ("plant", "controller"):
        for name, value in start[comp].items():
            box.add_start_value(files[comp], name, _start_literal(value))
        for name in exposed[comp]:  # a host's start value reaches the embedded FMU, which checks it
            box.add_input(f"{comp}.{name}", files[comp], name)
    for s in STATES + (ROTOR_OUTPUTS if sc.has_rotors else ()):
        box.add_output(files["plant"], s, f"plant.{s}")
    for o in CONTROLLER_OUTPUTS:
        box.add_output(files["controller"], o, f"controller.{o}")
    return box


def _plain_string_starts(xml: bytes) -> bytes:
    """The container's modelDescription with the start of each String parameter as the value
    itself: the toolbox writes it in the form of its own configuration file, after a newline
    ("&#10;rotors"; FMI 3.0: <Start value=...>), which a host would show, and set back, as the
    default."""
    return xml.replace(b'start="&#10;', b'start="').replace(b'<Start value="&#10;', b'<Start value="')


def cmd_build_container(args) -> int:
    from ..fmi.fmubuild import validate
    from ..study.profiles import chosen, scenario
    from ..study.scenario import parse_overrides

    plant, controller = parse_overrides(args.set)
    prof = chosen(args.profile, vehicle=args.vehicle, controller_profile=args.controller_profile)
    sc = scenario(prof, h=args.step, plant=plant, controller=controller)
    path = build_closed_loop_fmu(args.dest, fmu_dir=args.fmu_dir, scenario=sc, fmi=int(args.fmi))
    problems = validate(path)
    print(f"{path}: {'valid' if not problems else 'INVALID'} ({sc.profile} profile, {sc.h:g} s step, "
          f"coupling inside: {COUPLING})")
    for p in problems:
        print(f"  - {p}")
    return 1 if problems else 0


def register(subparsers) -> None:
    """Add `quadfmu build-container [--profile P] [--step H] [--set C.N=V] [--dest PATH] [--fmi 2|3]`
    (uses the global --fmu-dir)."""
    from ..study.profiles import PROFILES
    from ..cli import output_file, own_vehicle_options

    c = subparsers.add_parser("build-container",
                              help="one closed-loop FMU (plant + controller, Jacobi) that fmpy simulate can run")
    c.add_argument("--profile", choices=PROFILES, default=None,
                   help="whose start values the container embeds: the paper's profile on the paper's plant "
                        "(default), the flight profile on the physical vehicle, or an x500 profile on the PX4 "
                        "x500 (orchestration/study/profiles.py)")
    own_vehicle_options(c, base="--profile's, x500 when not given", named="the container is named after its ssv:ParameterSet name")
    c.add_argument("--step", type=float, default=None,
                   help="the container's internal step in s (default: the profile's, 0.001 paper, 0.005 the others)")
    c.add_argument("--set", action="append", default=[], metavar="COMPONENT.NAME=VALUE",
                   help="start value override, e.g. --set plant.rho_r_1=0.7 (repeatable)")
    c.add_argument("--dest", default=None, type=output_file,
                   help=f"output FMU (default {default_archive('[_PROFILE][_fmi3].fmu', folder='FMU_DIR')}, in "
                        "--fmu-dir: the profile's name except for paper, _fmi3 with --fmi 3)")
    c.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="FMI version of the container and the pair it embeds (default 2)")
    c.set_defaults(func=cmd_build_container)
