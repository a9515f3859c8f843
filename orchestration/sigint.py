"""A Ctrl-C that is never lost.

Python's default SIGINT handler raises KeyboardInterrupt in whatever Python code runs next. When
that code was called back from C, through a ctypes callback (llvmlite's object-cache hook while
numba loads the kernels, fmpy's logger), ctypes prints the exception and drops it, and the
command ran on to its end with exit 0 (seen in CI: a Ctrl-C 0.6 s after the start). The console
script installs `handler` instead. It raises the same KeyboardInterrupt and also records it, so
that the command stops at the next point where it can: before a run or a campaign starts
(`raise_if_pending`, from master.deferred_sigint and campaign.runner.SigintGuard), or when it
ends (orchestration.cli.main). Standard library only: it is installed before anything is imported.

While a module is being imported the handler only records the Ctrl-C. Raised there, the
KeyboardInterrupt can land inside an extension module's initialisation: matplotlib's ft2font
(pybind11) turned it into "ImportError: initialization failed", and the half-built module then
aborted the interpreter at exit ("PyThreadState_Get: the function must be called with the GIL
held", exit -6; seen in CI, a Ctrl-C while `quadfmu campaign` imported its report module). The
import finishes and the command stops at its next check, as for a dropped Ctrl-C.
"""
from __future__ import annotations

import signal
import sys

_pending = False  # a SIGINT came that no one has acted on yet


def _importing(frame) -> bool:
    """Whether frame runs under an import (importlib's bootstrap is on the stack)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def handler(signum, frame):
    global _pending
    _pending = True
    if _importing(frame):
        return  # recorded: acted on at the next check (module docstring)
    raise KeyboardInterrupt


def _unraisable(unraisable) -> None:
    if isinstance(unraisable.exc_value, KeyboardInterrupt):
        return  # the Ctrl-C that a callback or __del__ dropped: recorded, acted on later
    sys.__unraisablehook__(unraisable)


def _terminate(signum, frame):
    """SIGTERM does what a Ctrl-C does at this moment (whichever SIGINT handler is in place: this
    module's, or a run's that stops after the current step), so that temporary files, worker
    processes and FMU instances are cleaned up as on Ctrl-C and the command exits with 130."""
    h = signal.getsignal(signal.SIGINT)
    if callable(h):
        h(signal.SIGINT, frame)
    else:  # SIGINT ignored or default: terminate as if this handler were not there
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.raise_signal(signal.SIGTERM)


def install() -> None:
    """Use `handler` for SIGINT where Python's default handler is in place (not when ignored),
    keep the KeyboardInterrupt that C code drops from printing a traceback, and let SIGTERM
    (where it has its default action) take the Ctrl-C path."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, handler)
        sys.unraisablehook = _unraisable
    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)


def is_default(h) -> bool:
    """Python's default handler, or `handler` (which acts the same and records)."""
    return h is signal.default_int_handler or h is handler


def take_pending() -> bool:
    """Whether a SIGINT came that no one acted on; it is acted on from now."""
    global _pending
    was, _pending = _pending, False
    return was


def raise_if_pending() -> None:
    if take_pending():
        raise KeyboardInterrupt
