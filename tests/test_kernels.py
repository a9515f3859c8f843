"""The two backends of the cores' kernels (fmu_common/accel.py) and the numba cache.

- QUADFMU_NO_NUMBA=1 runs the same kernels as plain Python: the core tier of tests/test_golden.py
  passes with it too (1e-9 of scale at every step, identical events);
- the numba cache is found again from a new copy of the kernel files in another folder (what an
  FMU instance sees: a new extraction folder each time), and numba's own locators do not find it
  (the recompilation fmu_common/accel.py removes).
Each case runs in a subprocess, so the environment variables act at import.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str, env: dict, cwd: Path = ROOT, pythonpath: Path | None = None) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if not k.startswith("QUADFMU_")}
    e.update(env)
    if pythonpath is not None:
        e["PYTHONPATH"] = str(pythonpath)
    return subprocess.run([sys.executable, "-c", code], env=e, cwd=cwd, capture_output=True, text=True, timeout=900)


def test_plain_python_backend_matches_golden():
    """With QUADFMU_NO_NUMBA=1 the backend is plain Python and the core golden tests pass."""
    env = {"QUADFMU_NO_NUMBA": "1"}
    probe = _run("import fmu_common.accel as a, controller_fmu.core as c; print(a.BACKEND, type(c.Controller("
                 "c.ControllerParameters())._X).__name__)", env)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.split() == ["python", "list"]
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_golden.py",
                           "-k", "core"], env={**os.environ, **env}, cwd=ROOT, capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    passed = re.search(r"(\d+) passed", done.stdout)
    assert passed and int(passed.group(1)) >= 4, done.stdout[-1000:]  # controller x 2 runs, plant, rigid body


_STATS = """
import json
import fmu_common.accel as A
import plant_fmu.kernels as K
print(json.dumps({"file": K.__file__, "backend": A.BACKEND,
                  "stats": {name: [sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values())]
                            for name, f in (("step", K.step), ("outputs", K.outputs))}}))
"""


def _extraction(tmp: Path, name: str) -> Path:
    """A copy of the bundled packages in a new folder, as an FMU extraction has them."""
    dest = tmp / name
    for pkg in ("plant_fmu", "fmu_common"):
        shutil.copytree(ROOT / pkg, dest / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def _stats(folder: Path, env: dict) -> dict:
    done = _run(_STATS, env, cwd=folder, pythonpath=folder)
    assert done.returncode == 0, done.stderr[-3000:]
    res = json.loads(done.stdout.strip().splitlines()[-1])
    assert Path(res["file"]).resolve().is_relative_to(folder.resolve()), res["file"]
    return res


def test_numba_cache_survives_a_new_extraction_folder(tmp_path):
    pytest.importorskip("numba")
    cache = tmp_path / "cache"
    env = {"QUADFMU_NUMBA_CACHE_DIR": str(cache)}
    first = _stats(_extraction(tmp_path, "x1"), env)
    assert first["backend"] == "numba"
    assert all(hits == 0 and misses == 1 for hits, misses in first["stats"].values()), first  # compiled
    second = _stats(_extraction(tmp_path, "x2"), env)
    assert all(hits == 1 and misses == 0 for hits, misses in second["stats"].values()), second  # loaded
    # the cache is keyed on the kernel file's content: one folder for this plant_fmu/kernels.py
    assert [p.name.split("-")[0] for p in cache.iterdir()] == ["plant_fmu"]
    # numba's own locators key on the folder: a new extraction compiles again
    env_default = {**env, "QUADFMU_NUMBA_DEFAULT_LOCATORS": "1"}
    _stats(_extraction(tmp_path, "y1"), env_default)
    again = _stats(_extraction(tmp_path, "y2"), env_default)
    assert all(hits == 0 and misses == 1 for hits, misses in again["stats"].values()), again
