"""Optional numba compilation of the cores' scalar kernels, with a cache that survives FMU extraction.

The kernels (controller_fmu/kernels.py, plant_fmu/kernels.py) are plain Python on floats and
flat sequences: the one source of the mathematics. When numba imports, the entry points are
compiled with ``cache=True`` and run as machine code; otherwise (numba missing or broken, or
QUADFMU_NO_NUMBA=1) the very same functions run as plain Python.

Why a cache locator of our own: an FMU is extracted into a new temporary folder for every
instance, and numba's locators key the cache on the source file's folder (``__pycache__`` next
to it, or a per-user folder named after its path), so every instance recompiled (seconds).
_KernelCacheLocator, tried first for our kernel modules only, keys the cache on the content of
the kernel file instead: <cache root>/<package>-<sha256 of the file>-numba<version>/. The root is
QUADFMU_NUMBA_CACHE_DIR if set, else the per-user cache folder (~/.cache/quadfmu/numba on
Linux). numba's index also checks the source hash, the Python and numba versions and the CPU,
so a stale or foreign entry is recompiled, never loaded. A root that cannot be written falls
back to numba's own locators.

Bundled inside both FMUs: standard library only, numba when the host has it.
"""
from __future__ import annotations

import hashlib
import logging
import os
from types import FunctionType

log = logging.getLogger(__name__)

DISABLE_ENV = "QUADFMU_NO_NUMBA"  # "1": run the kernels as plain Python
CACHE_ENV = "QUADFMU_NUMBA_CACHE_DIR"  # cache root instead of the per-user cache folder
# "1": leave numba's own locators alone (for `quadfmu bench`: what an FMU paid without ours)
DEFAULT_LOCATORS_ENV = "QUADFMU_NUMBA_DEFAULT_LOCATORS"
KERNEL_MODULES = ("controller_fmu.kernels", "plant_fmu.kernels")

numba = None
if os.environ.get(DISABLE_ENV, "").strip() not in ("", "0"):
    log.info("%s is set: the kernels run as plain Python", DISABLE_ENV)
else:
    try:
        import numba
        from numba.core import caching as _caching
        from numba.misc.appdirs import AppDirs as _AppDirs  # what numba uses for its user-wide cache
    except Exception as e:  # not installed, or installed against an incompatible NumPy
        numba = None
        log.info("numba unavailable (%s): the kernels run as plain Python", e)

BACKEND = "numba" if numba is not None else "python"


def cache_root() -> str:
    root = os.environ.get(CACHE_ENV)
    if root:
        return root
    return os.path.join(_AppDirs(appname="quadfmu", appauthor=False).user_cache_dir, "numba")


if numba is not None:
    class _KernelCacheLocator(_caching._CacheLocator):
        """Cache of a kernel function keyed on its file's content, not on its path."""

        quadfmu_kernel_locator = True

        def __init__(self, py_func, py_file):
            with open(py_file, "rb") as f:
                self._digest = hashlib.sha256(f.read()).hexdigest()
            self._lineno = py_func.__code__.co_firstlineno
            package = os.path.basename(os.path.dirname(os.path.abspath(py_file)))
            self._cache_path = os.path.join(cache_root(), f"{package}-{self._digest[:20]}-numba{numba.__version__}")

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            return self._digest

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            if py_func.__module__ not in KERNEL_MODULES or not os.path.isfile(py_file):
                return None
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError as e:
                log.warning("numba cache %s is not writable (%s); using numba's default cache", self._cache_path, e)
                return None
            return self

    # Every FMU instance imports its own copy of this module: keep exactly one of our locators,
    # first in numba's list (the list object is the one CacheImpl reads at each decoration).
    _locators = _caching.CacheImpl._locator_classes
    _locators[:] = [c for c in _locators if not getattr(c, "quadfmu_kernel_locator", False)]
    if os.environ.get(DEFAULT_LOCATORS_ENV, "").strip() in ("", "0"):
        _locators.insert(0, _KernelCacheLocator)


def helper(fn):
    """A kernel called only from other kernels: compiled as part of them (no cache of its own)."""
    if numba is None:
        return fn
    return numba.njit(error_model="numpy")(fn)


def entry(signature):
    """A kernel called from Python: compiled at import for `signature` (or loaded from the
    cache). error_model="numpy": a division by zero gives inf/nan as in NumPy, never an
    exception inside an FMU call."""
    def wrap(fn):
        if numba is None:
            return fn
        return numba.njit(signature, cache=True, error_model="numpy")(fn)
    return wrap


def python_function(fn):
    """The plain-Python function of a kernel, for calls from Python outside the hot path (with
    Python floats and lists, which compiled kernels do not take). Under numba this is a copy
    whose globals are a plain-Python namespace of the kernel module, so the kernels it calls
    are plain Python too."""
    f = getattr(fn, "py_func", None)
    if f is None:
        return fn
    ns = f.__globals__
    plain = ns.get("_python_namespace")
    if plain is None:
        plain = dict(ns)
        for name, obj in ns.items():
            g = getattr(obj, "py_func", obj)
            if isinstance(g, FunctionType) and g.__module__ == ns["__name__"]:
                plain[name] = FunctionType(g.__code__, plain, g.__name__, g.__defaults__, g.__closure__)
        ns["_python_namespace"] = plain
    return plain[f.__name__]


def types():
    """numba.types, for the entry signatures (None without numba)."""
    return None if numba is None else numba.types
