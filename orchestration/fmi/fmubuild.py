"""Build, post-process, validate and staleness-check pythonfmu FMUs.

Generic: knows nothing about the quadrotor. An FMU is described by
  * an adapter "package.module:ClassName" (a pythonfmu Fmi2Slave subclass with
    a class attribute VARIABLES = [fmu_common.Var, ...]),
  * the package directories to bundle (e.g. [plant_fmu, fmu_common]).

Why the extra work on top of pythonfmu's FmuBuilder:
  * Isolation: under fmpy all pythonfmu FMUs share the master's interpreter
    and sys.modules, so build_fmu generates a per-model shim script
    <model_name>.py that imports the bundled packages privately (see
    _SHIM_TEMPLATE).
  * Reuse: pythonfmu 0.7's loader leaves the shim in sys.modules and its folder
    on sys.path, and runs the shim's source again on every fmi2Instantiate; the
    shim undoes that and imports the bundled packages once per process and build,
    so plain fmpy can instantiate and simulate the FMUs any number of times in one
    process (orchestration/fmi/reuse.py measures it).
  * Validity: pythonfmu writes no units, no InitialUnknowns and no output
    dependencies, so fmpy.validation rejects its modelDescription.xml as is.
    _postprocess() rewrites it from the Var table.
  * Staleness: a hash of the bundled sources is stored in
    resources/source_hash.txt so callers can rebuild only when needed.
"""
from __future__ import annotations

import hashlib
import importlib
import shutil
import sys
import tempfile
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence, Tuple, Union

import pythonfmu
from pythonfmu import FmuBuilder

PathLike = Union[str, Path]

# Bump when the post-processing or the shim changes: it is part of the source
# hash, so existing FMUs then count as stale.
BUILD_FORMAT = "fmubuild-6"
GENERATION_TOOL = f"PythonFMU {pythonfmu.__version__} + quadfmu orchestration/fmi/fmubuild.py ({BUILD_FORMAT})"
HASH_ARCNAME = "resources/source_hash.txt"

# Files never bundled (caches, editor droppings).
_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo", ".pytest_cache", "*~", ".*.swp")

# The release at interpreter exit of both shims (fmubuild3 too), compiled into the registry module.
# A host may have loaded the binary under another spelling of its path (fmu-manipulation-toolbox's
# container: ".../resources//00/binaries/..."), and a dlopen(RTLD_NOLOAD) by our spelling then
# misses it (glibc matches the name, then tries the file, which fmpy has deleted by then): the
# loader's own name is looked up among the loaded objects (dl_iterate_phdr).
EXIT_GUARD = '''
def loaded_name(path):
    import ctypes, os

    class Info(ctypes.Structure):  # the head of struct dl_phdr_info
        _fields_ = [("addr", ctypes.c_void_p), ("name", ctypes.c_char_p)]

    want, found = os.path.realpath(path), []

    def visit(info, size, data):
        name = info.contents.name
        if name and os.path.realpath(os.fsdecode(name)) == want:
            found.append(os.fsdecode(name))
        return 0

    ctypes.CDLL(None).dl_iterate_phdr(ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(Info), ctypes.c_size_t,
                                                       ctypes.c_void_p)(visit), None)
    return found[0] if found else None


def release_py_states(paths):
    import ctypes, os
    for path in sorted(paths):
        name = loaded_name(path)
        if name is None:
            continue  # unloaded already: its destructors ran in the safe order
        ctypes.CDLL(name, mode=os.RTLD_NOLOAD | os.RTLD_NOW).finalizePythonInterpreter()
'''

# The shim code both templates share (fmubuild3.py too). It is inserted as it is (not through
# str.format), indented to where the template puts it, and uses the shim's _sys, _os, _HERE,
# _PACKAGES, _ADAPTER_MODULE, _ADAPTER_CLASS, _REGISTRY and _EXIT_GUARD.
SHIM_COMMON = r'''
def _is_bundled(name):
    return name.partition(".")[0] in _PACKAGES


def _registry():
    """The registry in sys.modules: the entries by (model name, source hash), and the exit guard."""
    registry = _sys.modules.get(_REGISTRY)
    if registry is None:
        import types
        registry = types.ModuleType(_REGISTRY, "FMU entry classes and their private modules by "
                                    "(model name, source hash): orchestration/fmi/fmubuild.py")
        registry.entries = {}
        _sys.modules[_REGISTRY] = registry
    return registry


def _private_import():
    """Import the adapter with the bundled packages resolved from _HERE only, then put the host's
    sys.modules and sys.path back as they were. Returns the adapter class and the private modules."""
    import importlib
    import importlib.abc
    import importlib.machinery

    class _BundleFinder(importlib.abc.MetaPathFinder):
        """Ahead of every other finder (setuptools' editable-install finders sit on sys.meta_path
        before PathFinder)."""

        def find_spec(self, fullname, path=None, target=None):
            if not _is_bundled(fullname):
                return None
            parts = fullname.split(".")
            spec = importlib.machinery.PathFinder.find_spec(fullname, [_os.path.join(_HERE, *parts[:-1])])
            if spec is None:
                raise ModuleNotFoundError(f"{fullname} is not bundled in {_HERE}", name=fullname)
            return spec

    saved_modules = {k: v for k, v in _sys.modules.items() if _is_bundled(k)}
    saved_path = list(_sys.path)
    finder = _BundleFinder()
    for k in saved_modules:
        del _sys.modules[k]
    _sys.path.insert(0, _HERE)
    _sys.meta_path.insert(0, finder)
    try:
        module = importlib.import_module(_ADAPTER_MODULE)
        origin = _os.path.abspath(module.__file__)
        if not origin.startswith(_HERE + _os.sep):
            raise ImportError(f"{_ADAPTER_MODULE} was loaded from {origin}, not from {_HERE}")
        adapter = getattr(module, _ADAPTER_CLASS)
        private = {k: v for k, v in _sys.modules.items() if _is_bundled(k)}
    finally:
        _sys.meta_path.remove(finder)
        for k in [k for k in _sys.modules if _is_bundled(k)]:
            del _sys.modules[k]
        _sys.modules.update(saved_modules)
        _sys.path[:] = saved_path
        for k in [k for k in _sys.path_importer_cache
                  if isinstance(k, str) and (k == _HERE or k.startswith(_HERE + _os.sep))]:
            del _sys.path_importer_cache[k]
    return adapter, private


def _forget_loader_traces(module_name, namespace):
    """Undo what the loader leaves in the host: this module in sys.modules (the next instance,
    perhaps of another build of this FMU, imports afresh) and this folder on sys.path. Only when
    the loader imported this module (namespace is its dict): FmuBuilder runs the file at build
    time without it and removes its folder itself. Returns whether it did."""
    module = _sys.modules.get(module_name)
    if getattr(module, "__dict__", None) is not namespace:
        return False
    del _sys.modules[module_name]
    for i, entry in enumerate(_sys.path):
        if isinstance(entry, str) and _os.path.normpath(entry) == _HERE:
            del _sys.path[i]
            break
    _sys.path_importer_cache.pop(_HERE, None)
    return True


def _guard_exit(binary):
    """pythonfmu 0.7 and pythonfmu3 keep their PyState in a static shared_ptr that two destructors
    release: a C++ static destructor and the library's __attribute__((destructor))
    (PySlaveInstance.cpp, finalizePythonInterpreter). At dlclose they run in a safe order. But
    when the process exits with the library still loaded (an instance never freed), exit() runs
    the static destructor first and the other one then writes into the freed block (valgrind:
    "invalid read of size 4 in finalizePythonInterpreter, 8 bytes inside a block of size 128
    free'd by __run_exit_handlers"): a corrupted heap and, at times, SIGABRT at exit. Releasing
    the binary's PyState while Python shuts down leaves both destructors nothing to do. Only in a
    Python host on Linux: where pythonfmu started the interpreter itself, its PyState thread runs
    Py_Finalize (and with it this) from inside dlclose, and a dlopen there would deadlock."""
    if not _sys.platform.startswith("linux") or not getattr(_sys, "orig_argv", None):
        return
    registry = _registry()
    paths = getattr(registry, "exit_guard_paths", None)
    if paths is None:
        import atexit
        paths = registry.exit_guard_paths = set()
        # compiled into the registry, not this module: a function of this module would keep its
        # namespace alive
        exec(_EXIT_GUARD, registry.__dict__)
        atexit.register(registry.release_py_states, paths)
    paths.add(_os.path.realpath(binary))
'''


def shim_common(indent: str = "") -> str:
    """SHIM_COMMON indented for a template's {common}."""
    return textwrap.indent(SHIM_COMMON.strip("\n"), indent)


_SHIM_TEMPLATE = r"""# Generated by orchestration/fmi/fmubuild.py for model {model_name!r} -- do not edit.
#
# Why this shim exists: under fmpy, every pythonfmu FMU runs inside the
# master's own Python interpreter and shares its sys.modules. Two FMUs that
# bundle a package of the same name would otherwise share whichever copy was
# imported first, and a package that is also installed in the host would
# silently shadow the bundled one. So the adapter is imported *privately*:
# the bundled packages are resolved only from this FMU's resources folder
# (a meta-path finder placed first, plus the folder first on sys.path), and
# afterwards the host's sys.modules / sys.path are put back exactly as they were.
#
# How pythonfmu 0.7's fmi2Instantiate loads this file (PySlaveInstance.cpp, findClass):
#   1. it inserts <unzipdir>/resources at sys.path[0], and never removes it;
#   2. it imports this file by module name; a module of that name already in
#      sys.modules is reused, even one whose folder has been deleted since;
#   3. it runs this file's source a second time, with the module's dict as globals
#      and a fresh dict as locals, and takes from the module the class that, in those
#      locals, reaches Fmi2Slave deepest. On the way it leaks a list of the MRO of
#      every class bound in those locals, and it drops one reference to the module's
#      dict that it never took.
# So the second run (locals() is not globals()) only binds the entry class that is
# already there and undoes what the loader leaves behind: the sys.path entry, this
# module in sys.modules (the next instance, perhaps of another copy of this FMU,
# imports afresh) and the missing reference (given back with Py_IncRef).
#
# The private import is done once per process and FMU build: the entry class and
# the privately imported modules are kept in sys.modules[_REGISTRY] under
# (model name, source hash), so instances share them, two builds never do, and
# nothing grows with the number of instances.
#
# Consequence for bundled code: do all imports at module top level. An import
# executed later (inside a function, at do_step time) would be resolved
# against the host's sys.modules, not against this FMU's resources. And read no
# file next to the bundled modules after import: their folder may be gone.
import os as _os
import sys as _sys

_MODEL = {model_name!r}
_KEY = (_MODEL, {source_hash!r})
_REGISTRY = {registry!r}
_HERE = _os.path.dirname(_os.path.abspath(__file__))

if locals() is globals():  # imported: by fmi2Instantiate (step 2) or by FmuBuilder at build time
    _PACKAGES = {packages!r}
    _ADAPTER_MODULE = {adapter_module!r}
    _ADAPTER_CLASS = {adapter_class!r}
    _GIVE_BACK_GLOBALS_REF = {give_back_ref!r}  # built with pythonfmu {pythonfmu_version}: see step 3

{common}

    def _after_find_class(namespace):
        '''Step 3: undo what fmi2Instantiate leaves behind (see the top of this file).'''
        if _GIVE_BACK_GLOBALS_REF:
            import ctypes
            ctypes.pythonapi.Py_IncRef(ctypes.py_object(namespace))
        _forget_loader_traces(_MODEL, namespace)

    _EXIT_GUARD = '''{exit_guard}'''

    _entry = _registry().entries.get(_KEY)
    if _entry is None:
        _Adapter, _private = _private_import()

        class {model_name}(_Adapter):
            '''FMU entry point for {model_name!r}; the behaviour is all in {adapter!s}.'''

        _registry().entries[_KEY] = ({model_name}, _private)
        del _Adapter, _private
    else:
        {model_name} = _entry[0]
    del _entry
    if _GIVE_BACK_GLOBALS_REF:  # the pythonfmu 0.7 binary
        _guard_exit(_os.path.join(_os.path.dirname(_HERE), "binaries", "linux64", _MODEL + ".so"))
else:  # step 3: pythonfmu's findClass; globals() is this module's dict
    _after_find_class(globals())
    {model_name} = globals()[_MODEL]
"""

# Name of the registry of entry classes in sys.modules (one per BUILD_FORMAT; see the shim).
_REGISTRY = "_fmubuild_bundles_" + BUILD_FORMAT.replace("-", "_")
# pythonfmu versions whose binary's findClass drops a reference to the module dict it only
# borrowed (read in its source; tests/test_reuse.py pins the count). For other versions the
# shim gives nothing back.
_FIND_CLASS_DECREFS_GLOBALS = frozenset({"0.7.0"})


# --------------------------------------------------------------------------- build

def build_fmu(*, model_name: str, adapter: str, packages: Sequence[PathLike], dest_dir: PathLike,
              description: str = "",
              default_experiment: Optional[Tuple[float, float, float]] = None,
              table_getter: Optional[Callable[[type], Iterable]] = None,
              author: Optional[str] = None, version: Optional[str] = None,
              can_get_and_set_fmu_state: Optional[bool] = None,
              can_serialize_fmu_state: Optional[bool] = None) -> Path:
    """Build dest_dir/<model_name>.fmu and return its path.

    adapter: "package.module:ClassName", importable from one of `packages`.
    packages: package directories to bundle (each is copied to resources/<name>/).
    default_experiment: (start, stop, step) written to <DefaultExperiment>.
    table_getter: adapter class -> list of Var; default reads `cls.VARIABLES`.
    can_get_and_set_fmu_state, can_serialize_fmu_state: the FMI capability flags; None (default)
    takes them from the adapter class attributes of the same name (set by
    fmu_common.state.FmuStateMixin), False when the class has none. Serializing needs get/set.
    """
    if not model_name.isidentifier():
        raise ValueError(f"model_name {model_name!r} must be a Python identifier "
                         "(it names the shim module, the class and the binary)")
    module_name, _, class_name = adapter.partition(":")
    if not class_name:
        raise ValueError(f"adapter {adapter!r} must look like 'package.module:ClassName'")
    pkg_dirs = [Path(p).resolve() for p in packages]
    pkg_names = tuple(p.name for p in pkg_dirs)
    for p in pkg_dirs:
        if not (p / "__init__.py").is_file():
            raise ValueError(f"{p} is not a package directory (no __init__.py)")
    if module_name.partition(".")[0] not in pkg_names:
        raise ValueError(f"adapter module {module_name!r} is not inside the bundled packages {pkg_names}")
    if model_name in pkg_names:
        raise ValueError("model_name must differ from the bundled package names")
    dest_dir = Path(dest_dir)
    dest_dir.mkdir(parents=True, exist_ok=True)
    dest = dest_dir / f"{model_name}.fmu"

    stage = Path(tempfile.mkdtemp(prefix=f"fmubuild_{model_name}_"))
    raw = stage / "out" / f"{model_name}.fmu"  # pythonfmu's FMU, post-processed into dest below
    # FmuBuilder imports the script by module name (and leaves its folder on
    # sys.path); a cached module of that name would be used instead of ours.
    sys.modules.pop(model_name, None)
    importlib.invalidate_caches()
    try:
        for p in pkg_dirs:
            shutil.copytree(p, stage / p.name, ignore=_IGNORE)
        script = stage / f"{model_name}.py"
        digest = source_hash(pkg_dirs)
        script.write_text(_SHIM_TEMPLATE.format(
            model_name=model_name, packages=pkg_names, adapter=adapter,
            adapter_module=module_name, adapter_class=class_name, source_hash=digest,
            registry=_REGISTRY, pythonfmu_version=pythonfmu.__version__,
            give_back_ref=pythonfmu.__version__ in _FIND_CLASS_DECREFS_GLOBALS, exit_guard=EXIT_GUARD,
            common=shim_common("    ")))
        FmuBuilder.build_FMU(script, dest=raw, project_files=[stage / n for n in pkg_names],
                             canHandleVariableCommunicationStepSize=True,
                             canBeInstantiatedOnlyOncePerProcess=False,
                             needsExecutionTool=True)  # state flags: written by _postprocess
        # The shim module FmuBuilder imported holds the privately imported adapter.
        shim = sys.modules[model_name]
        cls = getattr(shim, model_name)
        table = list(table_getter(cls) if table_getter else cls.VARIABLES)
        if can_get_and_set_fmu_state is None:
            can_get_and_set_fmu_state = bool(getattr(cls, "can_get_and_set_fmu_state", False))
        if can_serialize_fmu_state is None:
            can_serialize_fmu_state = bool(getattr(cls, "can_serialize_fmu_state", False))
        if can_serialize_fmu_state and not can_get_and_set_fmu_state:
            raise ValueError("canSerializeFMUstate needs canGetAndSetFMUstate")
        rewrite_zip(raw, dest, lambda xml: _postprocess(xml, table, description=description,
                                                         default_experiment=default_experiment,
                                                         author=author, version=version,
                                                         state=(can_get_and_set_fmu_state, can_serialize_fmu_state)),
                     extra={HASH_ARCNAME: digest + "\n"})
    finally:
        sys.modules.pop(model_name, None)
        while str(stage) in sys.path:
            sys.path.remove(str(stage))
        shutil.rmtree(stage, ignore_errors=True)
    return dest


def rewrite_zip(src_path: Path, dest: Path, transform: Callable[[bytes], bytes], extra: dict) -> None:
    """dest: the FMU at src_path with its modelDescription transformed and `extra` members added,
    written under a private temporary name next to dest and renamed when complete, so that an
    interrupted or concurrent build never leaves a partial FMU under dest's name."""
    from ..study.results import atomic_path

    with zipfile.ZipFile(src_path) as src, atomic_path(dest) as tmp, \
            zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if info.filename in extra:
                continue
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = transform(data)
            dst.writestr(info.filename, data)
        for name, text in extra.items():
            dst.writestr(name, text)


# ----------------------------------------------------------------- modelDescription

def _postprocess(xml: bytes, table, *, description, default_experiment, author, version,
                 state: Tuple[bool, bool] = (False, False)) -> bytes:
    root = ET.fromstring(xml)
    by_name = {v.name: v for v in table}
    scalars = root.find("ModelVariables").findall("ScalarVariable")
    index = {sv.get("name"): i + 1 for i, sv in enumerate(scalars)}  # FMI indices are 1-based

    missing = [n for n in index if n not in by_name]
    extra = [n for n in by_name if n not in index]
    if missing or extra:
        raise ValueError(f"VARIABLES table and registered variables differ: "
                         f"registered but not declared {missing}, declared but not registered {extra}")

    root.set("generationTool", GENERATION_TOOL)
    if description:
        root.set("description", description)
    if author:
        root.set("author", author)
    if version:
        root.set("version", version)

    cs = root.find("CoSimulation")
    # Truthful capability flags: steps of any size are fine (the slave gets
    # step_size each call); two instances per process were verified by tests;
    # get/set/serialize state only where the adapter implements it (fmu_common/state.py,
    # tests/test_fmu_state.py).
    cs.set("canHandleVariableCommunicationStepSize", "true")
    cs.set("canBeInstantiatedOnlyOncePerProcess", "false")
    cs.set("canGetAndSetFMUstate", "true" if state[0] else "false")
    cs.set("canSerializeFMUstate", "true" if state[1] else "false")
    cs.set("needsExecutionTool", "true")  # a Python interpreter (the host's)

    # Schema order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories,
    # DefaultExperiment, VendorAnnotations, ModelVariables, ModelStructure.
    for tag in ("UnitDefinitions", "DefaultExperiment"):
        for old in root.findall(tag):
            root.remove(old)
    units = sorted({v.unit for v in table if v.type == "Real" and v.unit})
    # Unit table of the *bundled* fmu_common (the one the Vars were made by).
    base_unit_exponents = type(table[0]).__post_init__.__globals__["base_unit_exponents"] if table else None
    if units:
        ud = ET.Element("UnitDefinitions")
        for u in units:
            exps, factor = base_unit_exponents(u)
            attrib = {k: str(e) for k, e in exps.items() if e}
            if factor != 1.0:
                attrib["factor"] = repr(factor)
            ET.SubElement(ET.SubElement(ud, "Unit", name=u), "BaseUnit", attrib)
        root.insert(list(root).index(cs) + 1, ud)
    if default_experiment is not None:
        start, stop, step = default_experiment
        de = ET.Element("DefaultExperiment", startTime=repr(float(start)),
                        stopTime=repr(float(stop)), stepSize=repr(float(step)))
        root.insert(list(root).index(root.find("ModelVariables")), de)

    for sv in scalars:
        var = by_name[sv.get("name")]
        if var.description:
            sv.set("description", var.description)
        if var.type == "Real" and var.unit:
            sv.find("Real").set("unit", var.unit)

    # ModelStructure, rebuilt: Outputs with direct-feedthrough dependencies,
    # InitialUnknowns = outputs that are calculated (FMI 2.0 section 2.2.8).
    for old in root.findall("ModelStructure"):
        root.remove(old)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in table if v.causality == "output"]
    if outputs:
        on = ET.SubElement(ms, "Outputs")
        for v in sorted(outputs, key=lambda v: index[v.name]):
            deps = []
            for d in v.depends_on or ():
                if d not in by_name or by_name[d].causality != "input":
                    raise ValueError(f"output {v.name!r} depends_on {d!r}, which is not an input")
                deps.append(index[d])
            # empty list = depends on no input (only on internal state)
            ET.SubElement(on, "Unknown", index=str(index[v.name]),
                          dependencies=" ".join(map(str, sorted(deps))))
    initial_unknowns = [v for v in outputs if v.initial in ("calculated", "approx")]
    if initial_unknowns:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for v in sorted(initial_unknowns, key=lambda v: index[v.name]):
            # No `dependencies` attribute: "depends on all knowns" -- always true,
            # and an adapter's initialisation may read any parameter or input.
            ET.SubElement(iu, "Unknown", index=str(index[v.name]))

    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# ------------------------------------------------------------------ hash, validate

def source_hash(packages: Sequence[PathLike]) -> str:
    """sha256 over the bundled files (names and bytes) and BUILD_FORMAT."""
    h = hashlib.sha256(BUILD_FORMAT.encode())
    for pkg in sorted((Path(p).resolve() for p in packages), key=lambda p: p.name):
        for f in sorted(pkg.rglob("*")):
            rel = f.relative_to(pkg)
            if not f.is_file() or "__pycache__" in rel.parts or f.suffix in (".pyc", ".pyo"):
                continue
            h.update(f"{pkg.name}/{rel.as_posix()}\0".encode())
            h.update(f.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


def stored_hash(fmu_path: PathLike) -> Optional[str]:
    try:
        with zipfile.ZipFile(fmu_path) as z:
            return z.read(HASH_ARCNAME).decode().strip()
    except (FileNotFoundError, KeyError, zipfile.BadZipFile):
        return None


def is_stale(fmu_path: PathLike, packages: Sequence[PathLike]) -> bool:
    """True if the FMU is missing, unreadable, or built from other sources."""
    return stored_hash(fmu_path) != source_hash(packages)


def validate(fmu_path: PathLike) -> list[str]:
    """Problems reported by fmpy.validation.validate_fmu (empty list = valid)."""
    from fmpy.validation import validate_fmu
    return list(validate_fmu(str(fmu_path)))
