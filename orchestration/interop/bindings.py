"""What an archive of the closed loop carries for each component (the SSP export, the container
FMU): the scenario's start values, typed and checked before anything is written, and the
archive's default name.

A host reads these start values at initialization, long after the archive was written, so a
bad one is refused here: a name the FMU does not have, a value of the wrong type
by the modelDescription (`typed_parameters`), a value out of range by the core's own validation
(`check_core_values`), each naming the value, the parameter and what it accepts.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional

from ..fmi.fmuinstance3 import as_fmi2_scalars
from ..fmi.master import fmu_file_error, typed_parameters
from ..study.scenario import Scenario
from ..study.start_values import check_core_values

ARCHIVE_STEM = "QuadrotorClosedLoop"


def default_archive(suffix: str, profile: str = "paper", fmi: int = 2, folder: Path | str = "fmus") -> Path:
    """folder/QuadrotorClosedLoop[_PROFILE][_fmi3]SUFFIX, folder the one the FMUs are built in: the
    paper profile keeps the plain name, so that archives of different profiles do not overwrite
    each other."""
    tags = ("" if profile == "paper" else f"_{profile}") + ("_fmi3" if fmi == 3 else "")
    return Path(folder) / f"{ARCHIVE_STEM}{tags}{suffix}"


def scenario_parameters(scenario: Optional[Scenario] = None) -> dict[str, dict]:
    """Parameters an archive of the scenario must carry, by component: those of `Scenario`, plus
    internal_reference = true (an archive has no reference source)."""
    sc = scenario or Scenario()
    return {"controller": {"internal_reference": True, **sc.controller}, "plant": sc.plant_parameters()}


def read_variables(name: str, fmu: Path) -> dict:
    """The modelDescription variables of component `name` by name (an FMI 3.0 FMU's as their
    FMI 2.0 scalar counterparts, docs/FMI3.md); a truncated or corrupt file is named."""
    from fmpy import read_model_description

    try:
        md = read_model_description(str(fmu), validate=False)
    except Exception as e:
        raise fmu_file_error(fmu, name, e) from None
    if md.fmiVersion.startswith("3."):
        as_fmi2_scalars(md)
    return {v.name: v for v in md.modelVariables}


def bind(name: str, fmu: Path, variables: Mapping[str, object], params: Mapping[str, object]) -> dict:
    """`params` of component `name` converted to their FMI types and checked: KeyError for a
    name the FMU does not have, ValueError for a wrong type or a value out of range."""
    bound = typed_parameters(name, variables, params)
    for unknown in [p for p in bound if p not in variables]:
        raise KeyError(f"component {name!r} ({fmu.name}) has no variable {unknown!r}")
    if name == "controller" and bound.get("internal_reference") is False:
        raise ValueError("controller.internal_reference = false: the archive has no reference source, so the "
                         "controller must make the reference itself (valid: true, the default)")
    check_core_values(name, bound)
    return bound
