"""Reuse of FMUs in one process: many plain ``fmpy.simulate_fmu`` calls and instantiate/free cycles.

What an ordinary Python script does in a loop, with nothing of ours around it (no FmuInstance, no
pythonfmu_host_hygiene), each kind of run in a fresh interpreter so that one cannot hide or
cause another's growth:

* ``simulate_fmu``: ``fmpy.simulate_fmu(path, stop_time=0.01, output_interval=0.001)`` -- fmpy
  extracts the FMU into a new temporary folder, loads its binary, runs 10 steps, frees the
  instance, unloads the binary and deletes the folder, every call;
* ``cycle``: one extracted folder; per cycle an ``fmpy.fmi2.FMU2Slave`` that instantiates,
  sets up, initializes, does 10 steps of 1 ms, terminates and frees the instance (which also
  unloads the binary), as a master that runs many cases does.

Reported per run kind and FMU:
* ``rss_per_1000``: growth of the resident set size per 1000 runs in MB, the least-squares
  slope of RSS sampled after ``warmup`` runs (the first runs fill allocator arenas and caches
  once, they are not growth per run);
* ``sys_path_growth`` / ``sys_modules_growth``: entries added to sys.path / sys.modules after
  the warm-up (the first run imports fmpy's simulation modules once);
* ``binaries_mapped``: copies of the FMU's shared library still mapped at the end (Linux);
* ``folders_left``: extracted folders left in the process's own temporary folder at the end;
* ``outcome``: ``ok``, ``signal SIGSEGV`` (the process died), or ``error: <message>``.

``quadfmu bench-reuse`` prints this as a table; tests/test_reuse.py checks a smaller count.
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional, Sequence

KINDS = ("simulate_fmu", "cycle")
STOP_TIME = 0.01  # s: 10 communication steps of H per run
H = 0.001  # s
_RESULT_TAG = "REUSE-RESULT "
_DONE_TAG = "REUSE-DONE "
MIN_RUNS = 12  # a warm-up of 10 runs, then at least 2 for a slope

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReuseResult:
    fmu: str  # model identifier
    kind: str  # one of KINDS
    runs: int  # runs asked for
    completed: Optional[int]  # runs done; None when the process died before reporting
    warmup: int
    ms_per_run: Optional[float]
    rss_start_mb: Optional[float]  # RSS after the warm-up
    rss_end_mb: Optional[float]
    rss_per_1000: Optional[float]  # MB per 1000 runs (slope after the warm-up)
    sys_path_growth: Optional[int]
    sys_modules_growth: Optional[int]
    binaries_mapped: Optional[int]
    folders_left: Optional[int]
    outcome: str  # "ok", "signal SIGSEGV", "error: ..."

    @property
    def ok(self) -> bool:
        return self.outcome == "ok"


def _count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} = {value!r} is outside the valid range: an integer >= {minimum}")
    return value


def default_warmup(runs: int) -> int:
    """Runs left out of the slope: 10 % of them, at least 10 (capped so that 10 remain)."""
    return max(0, min(max(10, runs // 10), runs - 10))


def measure(fmu_path, kind: str, runs: int, *, warmup: Optional[int] = None,
            timeout: Optional[float] = None) -> ReuseResult:
    """`runs` runs of `kind` (see KINDS) of one FMU in a fresh interpreter; never raises for
    what happens inside it (a crash or an FMU error becomes the result's outcome)."""
    path = Path(fmu_path)
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r} is not one of {', '.join(KINDS)}")
    _count(runs, "runs", 2)
    warmup = default_warmup(runs) if warmup is None else warmup
    if isinstance(warmup, bool) or not isinstance(warmup, int) or not 0 <= warmup <= runs - 2:
        raise ValueError(f"warmup = {warmup!r} is outside the valid range 0..{runs - 2} (runs = {runs})")
    if not path.is_file():
        raise FileNotFoundError(f"fmu_path {str(path)!r}: no such FMU file")
    from fmpy import read_model_description
    mid = read_model_description(str(path)).coSimulation.modelIdentifier
    # -X faulthandler: a child killed by a signal prints where (logged below)
    cmd = [sys.executable, "-X", "faulthandler", "-m", __name__, "--worker", kind, str(path.resolve()),
           str(runs), str(warmup)]
    try:
        # the child imports this module from where the parent did, installed or not
        root = str(Path(__file__).resolve().parents[2])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
        with tempfile.TemporaryDirectory(prefix="reuse_") as tmp:  # the child's own, to count what it leaves
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                                  env={**env, "TMPDIR": tmp})
    except subprocess.TimeoutExpired:
        return ReuseResult(mid, kind, runs, None, warmup, *([None] * 8), outcome=f"error: timed out after {timeout:g} s")
    report = next((json.loads(line[len(_RESULT_TAG):]) for line in proc.stdout.splitlines()[::-1]
                   if line.startswith(_RESULT_TAG)), None)
    if proc.returncode < 0:
        outcome = f"signal {signal.Signals(-proc.returncode).name}"
        log.warning("%s %s: the measuring process died by %s; its stderr ends with:\n%s", path.name, kind,
                    outcome, "\n".join(proc.stderr.strip().splitlines()[-40:]) or "(nothing)")
    elif report is None or proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        outcome = f"error: exit {proc.returncode}: {tail}"
    else:
        outcome = "ok"
    if report is None:
        done = [int(line[len(_DONE_TAG):]) for line in proc.stdout.splitlines() if line.startswith(_DONE_TAG)]
        return ReuseResult(mid, kind, runs, done[-1] if done else 0, warmup, *([None] * 8), outcome=outcome)
    return ReuseResult(**{**report, "outcome": outcome})


def measure_reuse(fmu_paths: Sequence, *, calls: int = 1000, cycles: int = 2000,
                  timeout: Optional[float] = None) -> list[ReuseResult]:
    """For each FMU: `calls` plain fmpy.simulate_fmu calls, then `cycles` instantiate/free
    cycles, each kind in its own fresh interpreter."""
    _count(calls, "calls", MIN_RUNS)
    _count(cycles, "cycles", MIN_RUNS)
    paths = [Path(p) for p in fmu_paths]
    for p in paths:
        if not p.is_file():
            raise FileNotFoundError(f"fmu_paths: {str(p)!r} is not an FMU file")
    results = []
    for p in paths:
        for kind, n in (("simulate_fmu", calls), ("cycle", cycles)):
            log.info("%s: %d %s runs in a fresh process ...", p.name, n, kind)
            results.append(measure(p, kind, n, timeout=timeout))
    return results


def run_count(text: str) -> int:
    """argparse type for --calls / --cycles: an integer >= MIN_RUNS."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer; valid range {MIN_RUNS}, {MIN_RUNS + 1}, ...") from None
    if value < MIN_RUNS:
        raise argparse.ArgumentTypeError(f"{text!r} is outside the valid range {MIN_RUNS}, {MIN_RUNS + 1}, ... "
                                         "(a warm-up of 10 runs, then enough for a slope)")
    return value


def format_results(results: Sequence[ReuseResult]) -> str:
    from ..study.results import format_table
    rows = [{**asdict(r), "counted": f"{r.completed if r.completed is not None else '?'}/{r.runs}"}
            for r in results]
    return format_table(rows, [
        ("fmu", "FMU"), ("kind", "runs of"), ("counted", "done"), ("ms_per_run", "ms/run", "{:.1f}"),
        ("rss_start_mb", "RSS after warm-up (MB)", "{:.1f}"),
        ("rss_per_1000", "RSS growth per 1000 (MB)", "{:.2f}"),
        ("sys_path_growth", "sys.path +"), ("sys_modules_growth", "sys.modules +"),
        ("binaries_mapped", "binaries mapped"), ("folders_left", "folders left"), ("outcome", "outcome")])


# ------------------------------------------------------------------ the measuring process

def _rss_mb() -> float:
    import psutil  # a dependency of dask.distributed, so installed with quadfmu
    return psutil.Process().memory_info().rss / 2 ** 20


def _binaries_mapped(model_identifier: str) -> Optional[int]:
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if "/binaries/" in line
                     and line.rstrip().endswith(f"/{model_identifier}.so")}
    except OSError:
        return None
    return len(paths)


def _worker(kind: str, path: str, runs: int, warmup: int) -> dict:
    import gc
    import shutil

    import fmpy
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    _rss_mb()  # imports psutil before sys.modules is counted
    md = read_model_description(path)
    mid = md.coSimulation.modelIdentifier
    unzipdir = extract(path) if kind == "cycle" else None

    def simulate(i):
        fmpy.simulate_fmu(path, stop_time=STOP_TIME, output_interval=H)

    def cycle(i):
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=mid, instanceName=f"reuse{i}")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        for k in range(round(STOP_TIME / H)):
            s.doStep(k * H, H)
        s.terminate()
        s.freeInstance()

    run = simulate if kind == "simulate_fmu" else cycle
    every = max(1, (runs - warmup) // 50)
    xs, ys = [], []
    t0 = time.perf_counter()
    t_warm = None
    try:
        for i in range(runs):
            if i >= warmup and (i - warmup) % every == 0:
                if i == warmup:
                    t_warm = time.perf_counter()
                    path0, modules0 = len(sys.path), len(sys.modules)
                gc.collect()
                xs.append(i)
                ys.append(_rss_mb())
            run(i)
            print(f"{_DONE_TAG}{i + 1}", flush=True)  # how far it got, should the process die
        gc.collect()
        xs.append(runs)
        ys.append(_rss_mb())
    finally:
        if unzipdir:
            shutil.rmtree(unzipdir, ignore_errors=True)
    t1 = time.perf_counter()
    slope = float(np.polyfit(xs, ys, 1)[0]) if len(xs) >= 2 else None
    return dict(fmu=mid, kind=kind, runs=runs, completed=runs, warmup=warmup,
                ms_per_run=1e3 * (t1 - (t_warm or t0)) / max(1, runs - warmup),
                rss_start_mb=ys[0], rss_end_mb=ys[-1],
                rss_per_1000=None if slope is None else 1000 * slope,
                sys_path_growth=len(sys.path) - path0, sys_modules_growth=len(sys.modules) - modules0,
                binaries_mapped=_binaries_mapped(mid), folders_left=len(os.listdir(tempfile.gettempdir())))


def _worker_main(argv: Sequence[str]) -> int:
    kind, path, runs, warmup = argv[0], argv[1], int(argv[2]), int(argv[3])
    report = _worker(kind, path, runs, warmup)
    print(_RESULT_TAG + json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "--worker":
        sys.exit(_worker_main(sys.argv[2:]))
    sys.exit("usage: python -m orchestration.fmi.reuse --worker KIND FMU RUNS WARMUP "
             "(internal; use `quadfmu bench-reuse`)")
