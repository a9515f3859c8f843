"""SSP 1.0 parameter-value files (.ssv): the profiles and vehicle sets that tools can load.

An .ssv file is one ``ssv:ParameterSet`` of named, typed values (SSP 1.0, "System Structure
Parameter Values"). The names here are the FMU's variable names (``mu_1``, ``f_max``, ...), so a
file loads unchanged into any SSP-aware tool, into ``quadfmu simulate --profile``, or into
``fmpy simulate --start-values``. The source of each value goes into an ``ssc:Annotation`` of
type ``org.quadfmu.source`` on its parameter.

Standard library only: bundled into both FMUs.
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping, Optional, Union

SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SOURCE_ANNOTATION = "org.quadfmu.source"
_TYPES = ("Real", "Integer", "Boolean", "String")
Value = Union[float, int, bool, str]

ET.register_namespace("ssv", SSV)
ET.register_namespace("ssc", SSC)


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _parse(typ: str, text: Optional[str], where: str) -> Value:
    if text is None:
        raise ValueError(f"{where}: ssv:{typ} has no value attribute")
    try:
        if typ == "Real":
            return float(text)
        if typ == "Integer":
            return int(text)
        if typ == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return text in ("true", "1")
    except ValueError:
        raise ValueError(f"{where}: {text!r} is not a valid ssv:{typ} value") from None
    return text


def read(path: Union[str, os.PathLike]) -> dict[str, Value]:
    """The parameters of an .ssv file, by name, in file order, with Python types (Real -> float,
    Integer -> int, Boolean -> bool, String -> str). Raises ValueError naming the file and the
    parameter on anything malformed."""
    path = os.fspath(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{path}: not a parameter-value file ({e})") from None
    if root.tag != _q(SSV, "ParameterSet"):
        raise ValueError(f"{path}: root element is {root.tag!r}, not ssv:ParameterSet")
    out: dict[str, Value] = {}
    for p in root.iter(_q(SSV, "Parameter")):
        name = p.get("name")
        if not name:
            raise ValueError(f"{path}: an ssv:Parameter has no name")
        if name in out:
            raise ValueError(f"{path}: parameter {name!r} is given twice")
        typed = [c for c in p if c.tag in {_q(SSV, t) for t in _TYPES}]
        if len(typed) != 1:
            raise ValueError(f"{path}: parameter {name!r} needs exactly one of ssv:{', ssv:'.join(_TYPES)}")
        out[name] = _parse(typed[0].tag.split("}")[1], typed[0].get("value"), f"{path}: parameter {name!r}")
    return out


def _typed(name: str, value: Value) -> tuple[str, str]:
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, int):
        return "Integer", str(value)
    if isinstance(value, float):
        if math.isnan(value):
            raise ValueError(f"parameter {name!r} = nan cannot be written to an .ssv file")
        return "Real", repr(value)
    if isinstance(value, str):
        return "String", value
    raise TypeError(f"parameter {name!r} = {value!r}: an .ssv value is a float, int, bool or str")


def write(path: Union[str, os.PathLike], parameters: Mapping[str, Value], *, name: str,
          sources: Optional[Mapping[str, str]] = None, description: str = "") -> None:
    """Write `parameters` as one ssv:ParameterSet named `name`; sources[name] is the source of a
    value (kept as an annotation). Written to a temporary file and renamed."""
    root = ET.Element(_q(SSV, "ParameterSet"), {"version": "1.0", "name": name})
    if description:
        root.set("description", description)
    plist = ET.SubElement(root, _q(SSV, "Parameters"))
    for pname, value in parameters.items():
        typ, text = _typed(pname, value)
        p = ET.SubElement(plist, _q(SSV, "Parameter"), {"name": pname})
        ET.SubElement(p, _q(SSV, typ), {"value": text})
        src = (sources or {}).get(pname)
        if src:
            ann = ET.SubElement(ET.SubElement(p, _q(SSV, "Annotations")), _q(SSC, "Annotation"),
                                {"type": SOURCE_ANNOTATION})
            ann.text = src
    ET.indent(root)
    path = os.fspath(path)
    tmp = f"{path}.partial"
    with open(tmp, "wb") as f:
        f.write(ET.tostring(root, encoding="UTF-8", xml_declaration=True))
    os.replace(tmp, path)


def set_name(path: Union[str, os.PathLike]) -> str:
    """The name of an .ssv file's ssv:ParameterSet (its file stem if it has none)."""
    return ET.parse(os.fspath(path)).getroot().get("name") or Path(path).stem


def sources(path: Union[str, os.PathLike]) -> dict[str, str]:
    """The source annotation of each parameter that has one."""
    root = ET.parse(os.fspath(path)).getroot()
    out = {}
    for p in root.iter(_q(SSV, "Parameter")):
        for a in p.iter(_q(SSC, "Annotation")):
            if a.get("type") == SOURCE_ANNOTATION and a.text:
                out[p.get("name")] = a.text.strip()
    return out


class Folder:
    """The .ssv files of one folder, by name (the controller's profiles, the plant's vehicles)."""

    def __init__(self, folder: Union[str, os.PathLike], kind: str):
        self.folder, self.kind = Path(folder), kind

    def names(self) -> tuple[str, ...]:
        """The sets shipped in the folder, sorted."""
        return tuple(sorted(p.stem for p in self.folder.glob("*.ssv")))

    def path(self, name: str) -> Path:
        """The file of set `name`, or `name` itself when it is the path of an .ssv file (a set of
        the user's own); ValueError naming the valid names if it is neither."""
        valid = self.names()
        if name in valid:
            return self.folder / f"{name}.ssv"
        if str(name).endswith(".ssv"):
            if not Path(name).is_file():
                raise ValueError(f"{self.kind} {name!r}: no such file")
            return Path(name)
        raise ValueError(f"{self.kind} {name!r} is not one of {', '.join(valid)}, nor the path of an .ssv file")

    def load(self, name: str) -> dict[str, Value]:
        """FMU start values of set `name`: {variable name: value}."""
        return read(self.path(name))

    def sources(self, name: str) -> dict[str, str]:
        """Where each value of set `name` comes from."""
        return sources(self.path(name))
