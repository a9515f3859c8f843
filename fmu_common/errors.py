"""Report a refused parameter or input as an FMI error without raising into pythonfmu.

Why not raise: pythonfmu 0.7's C++ layer handles a Python exception by releasing the slave's
Python objects (cleanPyObject in handle_py_exception) and then releases them again in the
instance destructor, so fmi2FreeInstance after any exception corrupts reference counts and the
host crashes later, in garbage collection (seen here as a segfault in the next FMU load).
So the adapters catch the errors they can foresee, log them with status error (the host sees
the message), remember the failure, and make every later fmi2DoStep return fmi2Discard.
"""
from __future__ import annotations

import functools
import math

from pythonfmu.enums import Fmi2Status

EXPECTED = (ValueError, ArithmeticError)


def guarded(method):
    """Decorate exit_initialization_mode / do_step of a slave with a `_failure` attribute."""

    @functools.wraps(method)
    def wrapper(self, *args):
        if getattr(self, "_failure", None) is not None:
            return False
        try:
            result = method(self, *args)
        except EXPECTED as e:
            self._failure = f"{type(e).__name__}: {e}"
            self.log(self._failure, Fmi2Status.error)
            return False
        return True if result is None else result

    return wrapper


def check_finite_inputs(slave, names, t: float) -> None:
    """ValueError naming the first input that is nan or inf (called from a guarded do_step)."""
    for name in names:
        v = getattr(slave, name)
        if not math.isfinite(v):
            raise ValueError(f"input {name} = {v!r} at t = {t:g} s is not finite")
