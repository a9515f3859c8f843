"""fmi2GetFMUstate / SetFMUstate / (De)SerializeFMUstate for pythonfmu 0.7 slaves.

How pythonfmu 0.7's C++ layer calls a slave (PySlaveInstance.cpp):
- fmi2GetFMUstate: ``slave._get_fmu_state()``; the returned Python object *is* the FMU state
  (the C side keeps a reference; fmi2FreeFMUstate drops it);
- fmi2SetFMUstate: ``slave._set_fmu_state(state)`` with that same object, as often as the host
  likes, so restoring must never alias or mutate it;
- fmi2SerializedFMUstateSize / fmi2SerializeFMUstate: ``SlaveClass._fmu_state_to_bytes(state)``
  on the *class* (a staticmethod), once for the size and once more for the bytes, so it must be
  deterministic;
- fmi2DeSerializeFMUstate: ``SlaveClass._fmu_state_from_bytes(bytes)``.
What a host sees on a bad state: fmi2GetFMUstate and fmi2SetFMUstate are entry points of
fmu_common.errors.FmiGuard (a mixin every adapter with this one must also have), so a refused
state raises and the host gets fmi2Fatal with the reason, and the slave is left unchanged (the
state is checked and the restored objects are built before anything is installed). The two
class-level calls (the (de)serialization) have no instance whose references pythonfmu's
exception handler would release and FmiGuard could give back, so they never raise: bytes that
are no state of ours deserialize to an "error" state, which fmi2SetFMUstate then refuses.

A state is a plain JSON-safe dict (so serialization is json and exact: floats are written with
repr, which round-trips every double; NaN and inf use Python's json extension):
    {"format": STATE_FORMAT, "kind": <adapter kind>, "variables": {attr: value, ...},
     "internal": <the adapter's _state_snapshot()>}
`variables` holds every registered variable that is a plain instance attribute (parameters,
inputs, published outputs); outputs computed by properties are derived from `internal`.

Stdlib + pythonfmu only: this file is bundled inside the FMUs.
"""
from __future__ import annotations

import dataclasses
import json

STATE_FORMAT = "quadfmu-fmustate-1"


class FmuStateMixin:
    """Mixin for an Fmi2Slave with a VARIABLES table. The adapter defines

    - ``STATE_KIND``: a string naming the adapter (a state of another kind is refused);
    - ``_state_snapshot() -> dict``: its internal state, JSON-safe and *copied*;
    - ``_state_restore(internal: dict) -> callable``: validates and builds the restored objects
      without touching the slave, and returns a function that installs them (so a refused state
      leaves the slave unchanged).
    """

    STATE_KIND = "?"
    # read by orchestration/fmi/fmubuild.py to write the capability flags
    can_get_and_set_fmu_state = True
    can_serialize_fmu_state = True

    def _state_variables(self) -> dict:
        d = self.__dict__
        return {v.attr: d[v.attr] for v in self.VARIABLES if v.attr in d}

    def _get_fmu_state(self):
        return {"format": STATE_FORMAT, "kind": self.STATE_KIND,
                "variables": _plain(self._state_variables()),
                "internal": _plain(self._state_snapshot())}

    def _set_fmu_state(self, state):
        problem = _check(state, self.STATE_KIND)
        if problem is None:
            variables = state["variables"]
            known = {v.attr for v in self.VARIABLES}
            unknown = sorted(set(variables) - known)
            if unknown:
                problem = f"the state has variables this FMU does not know: {', '.join(unknown[:5])}"
        if problem is not None:
            raise ValueError(f"fmi2SetFMUstate refused the state: {problem}")
        install = self._state_restore(_plain(state["internal"]))  # copies; raises if malformed
        for attr, value in variables.items():
            setattr(self, attr, value)  # not through the setters: no dirty-marking
        install()

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        try:
            return json.dumps(state, separators=(",", ":"), allow_nan=True).encode("utf-8")
        except Exception as e:  # noqa: BLE001
            return json.dumps({"format": STATE_FORMAT, "error": f"fmi2SerializeFMUstate: {type(e).__name__}: {e}"}
                              ).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        try:
            state = json.loads(bytes(data).decode("utf-8"))
            if not isinstance(state, dict):
                raise ValueError("not a JSON object")
            return state
        except Exception as e:  # noqa: BLE001 - the error surfaces in fmi2SetFMUstate
            return {"format": STATE_FORMAT, "error": f"fmi2DeSerializeFMUstate: {type(e).__name__}: {e}"}


def _check(state, kind):
    if not isinstance(state, dict):
        return f"not a state of this FMU ({type(state).__name__})"
    if "error" in state:
        return state["error"]
    if state.get("format") != STATE_FORMAT:
        return f"format {state.get('format')!r}, expected {STATE_FORMAT!r}"
    if state.get("kind") != kind:
        return f"a state of {state.get('kind')!r}, not of {kind!r}"
    if not isinstance(state.get("variables"), dict) or not isinstance(state.get("internal"), dict):
        return "malformed (variables/internal missing)"
    return None


def _plain(obj):
    """A deep copy made of dict/list/str/int/float/bool/None (tuples become lists)."""
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return float(obj)
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    raise TypeError(f"{type(obj).__name__} is not a plain state value")


# ------------------------------------------------------------------ helpers for adapters

def dataclass_to_plain(obj) -> dict:
    """A frozen parameter dataclass as a JSON-safe dict (tuple fields as lists)."""
    return _plain({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})


def dataclass_from_plain(cls, data: dict):
    """Inverse of dataclass_to_plain: list values go back to tuples (validation runs again)."""
    names = {f.name for f in dataclasses.fields(cls)}
    if set(data) != names:
        raise ValueError(f"{cls.__name__} fields differ: missing {sorted(names - set(data))}, "
                         f"unknown {sorted(set(data) - names)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def array_to_plain(a) -> dict:
    """A NumPy array (duck-typed, no NumPy import here) as {"dtype", "shape", "data"}."""
    return {"dtype": str(a.dtype), "shape": list(a.shape), "data": a.ravel().tolist()}


def float_or_none(v):
    return None if v is None else float(v)

