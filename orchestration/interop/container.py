"""The closed loop of orchestration.study.scenario as ONE co-simulation FMU (an FMU container).

For tools that import one FMU at a time: `fmpy simulate fmus/QuadrotorClosedLoop.fmu` runs the
paper's loop (plant form = channel, internal Sect. 5 reference) with no Python scripting.

Built with fmu-manipulation-toolbox 2.0 (`FMUContainer`): its container binary loads the two
pythonfmu FMUs from its resources and runs them in the host's Python interpreter (an FMU that
needsExecutionTool, as are its parts). fmpy 0.3.32's own container builder (fmpy.container_fmu)
was tried and does not work as shipped (README "One closed-loop FMU").

Coupling inside the container: the toolbox's default "parallel" mode is JACOBI. Each internal
1 ms step sets every embedded input from the outputs read after the previous step, steps both
FMUs from t_k = k h, then reads every output. The controller's commands therefore reach the
plant one step late: the plant integrates [t_k, t_k + h) with the controller output evaluated
at t_k from x(t_{k-1}). That is orchestration.fmi.master's coupling="jacobi". The plant is placed
first in the configuration, so the toolbox initializes it first (its initialization order cuts
the loop before the first FMU). The controller then starts its filters from x(t0), not from
zero inputs. The container's outputs are live reads of the embedded FMUs. The exposed
controller outputs at t_k are therefore the command the plant gets over [t_k, t_k + h), not
the sample the controller latches at t_k.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Mapping, Optional

from ..study.results import atomic_path
from ..study.scenario import CONNECTIONS, PLANT_FORM, STATES, STEP

DEFAULT_DEST = Path("fmus") / "QuadrotorClosedLoop.fmu"
DEFAULT_DEST3 = Path("fmus") / "QuadrotorClosedLoop_fmi3.fmu"  # --fmi 3: the FMI 3.0 pair in an FMI 3.0 container
# controller outputs exposed next to the 12 plant states
CONTROLLER_OUTPUTS = ("tau_T", "tau_phi", "tau_theta", "tau_psi", "u_a_4", "u_a_5", "u_a_6", "phi_d", "theta_d",
                      *(f"n_tx_{i}" for i in range(1, 7)))
COUPLING = "jacobi"  # what the container does, in orchestration.fmi.master's terms


def _start_literal(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def build_closed_loop_fmu(dest: Path | str | None = None, *, fmu_dir: Path | str = "fmus",
                          plant: Optional[Mapping[str, object]] = None,
                          controller: Optional[Mapping[str, object]] = None,
                          step: float = STEP, fmi: int = 2) -> Path:
    """Build (when missing or stale) the two FMUs into fmu_dir, then the container FMU at dest
    (default DEFAULT_DEST, or DEFAULT_DEST3 with fmi = 3).

    plant/controller: extra start values of the embedded FMUs by variable name (on top of
    form = channel and internal_reference = true). step: the container's internal step, s.
    fmi: 2 embeds the FMI 2.0 pair in an FMI 2.0 container, 3 the FMI 3.0 pair in an FMI 3.0 one.
    Outputs: plant.<state> for the 12 states and controller.<name> for CONTROLLER_OUTPUTS.
    """
    from ..fmi.build3 import pair_paths

    try:
        from fmu_manipulation_toolbox.container import FMUContainer
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise RuntimeError("building the container needs fmu-manipulation-toolbox 2.0 "
                           "(pip install 'fmu-manipulation-toolbox==2.0')") from e

    paths = pair_paths(fmu_dir, fmi)  # refuses an fmi other than 2 or 3
    dest = Path(dest) if dest is not None else (DEFAULT_DEST3 if fmi == 3 else DEFAULT_DEST)
    plant_start = {"form": PLANT_FORM, **(plant or {})}
    controller_start = {"internal_reference": True, **(controller or {})}
    files = {name: path.name for name, path in paths.items()}

    stage = Path(tempfile.mkdtemp(prefix="quadfmu_container_"))
    try:
        # FMUContainer reads the FMUs from, and builds inside, one folder: a private copy
        for path in paths.values():
            shutil.copy2(path, stage / path.name)
        box = FMUContainer(dest.stem, stage, fmi_version=fmi)
        box.get_fmu(files["plant"])  # first: initialized first (see the module docstring)
        box.get_fmu(files["controller"])
        for conn in CONNECTIONS:
            (sc, sv), (dc, dv) = conn.src.split(".", 1), conn.dst.split(".", 1)
            box.add_link(files[sc], sv, files[dc], dv)
        for name, value in plant_start.items():
            box.add_start_value(files["plant"], name, _start_literal(value))
        for name, value in controller_start.items():
            box.add_start_value(files["controller"], name, _start_literal(value))
        for s in STATES:
            box.add_output(files["plant"], s, f"plant.{s}")
        for o in CONTROLLER_OUTPUTS:
            box.add_output(files["controller"], o, f"controller.{o}")
        out_name = f"{dest.stem}.fmu"
        box.make_fmu(out_name, step_size=step)  # parallel (Jacobi), mono-thread
        with atomic_path(dest) as tmp:  # the stage may be on another file system: copy, then rename
            shutil.copyfile(stage / out_name, tmp)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return dest


def cmd_build_container(args) -> int:
    from ..fmi.fmubuild import validate

    path = build_closed_loop_fmu(args.dest, fmu_dir=args.fmu_dir, fmi=int(args.fmi))
    problems = validate(path)
    print(f"{path}: {'valid' if not problems else 'INVALID'} (coupling inside: {COUPLING})")
    for p in problems:
        print(f"  - {p}")
    return 1 if problems else 0


def register(subparsers) -> None:
    """Add `quadfmu build-container [--dest PATH] [--fmi 2|3]` (uses the global --fmu-dir)."""
    c = subparsers.add_parser("build-container",
                              help="one closed-loop FMU (plant + controller, Jacobi) that fmpy simulate can run")
    c.add_argument("--dest", default=None,
                   help=f"output FMU (default: {DEFAULT_DEST}, or {DEFAULT_DEST3} with --fmi 3)")
    c.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="FMI version of the container and the pair it embeds (default 2)")
    c.set_defaults(func=cmd_build_container)
