"""Fault campaigns: every case of a spec co-simulated through the real FMUs on dask.distributed.

- By default on an embedded LocalCluster of worker processes on loopback, one thread each (the
  FMUs run in the worker's interpreter); with `scheduler="tcp://HOST:PORT"` on an existing
  cluster. The FMU files travel to the workers as bytes with each task, so workers need no
  shared file system.
- Nothing is lost: each finished case is appended to `results.jsonl` (flushed and fsynced) as it
  arrives; a rerun skips the case ids already there, as long as they were run by FMUs built
  from the same code (each row carries `fmu_version`, from the FMUs' source hashes).
- A case whose worker dies every time it runs it is recorded as "failed" (dask's KilledWorker)
  and the campaign goes on; a worker killed once is replaced by the nanny and its case
  rescheduled.

Outcome of a case: "converged" (ran to the end with the yaw and position errors after
convergence within their bands), "bounded" (ran to the end, outside a band), "diverged" (a limit
of the scenario was crossed: time and channel recorded), "fmu_error" (an FMU refused or failed:
its message recorded), "failed" (the worker crashed or the case raised).
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Optional

from .spec import Case, CampaignSpec

RESULTS = "results.jsonl"
BANDS = {"psi": 0.05, "z": 0.1, "x": 0.1, "y": 0.1}  # rad, m: the aims of the paper scenario
CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
_FMU_CACHE: dict[str, str] = {}  # per worker process: hash of the FMU bytes -> folder


def _materialise(blobs: dict[str, bytes]) -> str:
    """Write the scattered FMU files once per worker process; returns the folder."""
    key = hashlib.sha1(b"".join(blobs[k] for k in sorted(blobs))).hexdigest()[:16]
    folder = _FMU_CACHE.get(key)
    if folder is None or not Path(folder).exists():
        folder = tempfile.mkdtemp(prefix=f"quadfmu_campaign_{key}_")
        for name, data in blobs.items():
            Path(folder, name).write_bytes(data)
        _FMU_CACHE[key] = folder
    return folder


def run_case(case: dict, *, t_stop: float, h: float, t_settle: float, metrics: tuple,
             fmu_blobs: dict[str, bytes]) -> dict[str, Any]:
    """Run one case through the FMUs (in a worker) and return its result row."""
    from ..fmi.fmuinstance import FmuError
    from ..fmi.master import SimulationError
    from ..study.results import channel_metrics
    from ..study.scenario import Scenario, run_closed_loop

    fmu_dir = _materialise(fmu_blobs)
    row: dict[str, Any] = {"case_id": case["id"], **case["axes"], "outcome": None, "t_end": None,
                           "channel": None, "message": None, "worker_pid": os.getpid()}
    sc = Scenario(t_stop=t_stop, h=h, plant=case["plant"], controller=case["controller"])
    t0 = time.perf_counter()
    res = None
    try:
        res = run_closed_loop(sc, fmu_dir=fmu_dir, build_missing=False)
        row["outcome"] = "completed"
    except SimulationError as e:
        res = e.result
        kind = "diverged" if e.channel else "fmu_error"
        row.update(outcome=kind, t_end=float(e.time), channel=e.channel, message=str(e).splitlines()[0][:300])
    except FmuError as e:
        row.update(outcome="fmu_error", message=str(e).splitlines()[0][:300])
    row["wall_s"] = round(time.perf_counter() - t0, 3)
    if res is not None and len(res) > 1:
        body = res[:-1]  # the last sample's control is never applied
        row["t_end"] = float(res["time"][-1]) if row["t_end"] is None else row["t_end"]
        met = channel_metrics(body, t_settle=t_settle if t_settle < t_stop else 0.5 * t_stop)
        for key in metrics:
            for ch in CHANNELS:
                row[f"{key}_{ch}"] = met[ch].get(key)
        if row["outcome"] == "completed":
            errs = [met[ch]["max_abs_after"] for ch in BANDS]
            ok = all(e is not None and e <= BANDS[ch] for e, ch in zip(errs, BANDS))
            row["outcome"] = "converged" if ok else "bounded"
    return row


def _fmu_blobs(fmu_dir) -> tuple[dict[str, bytes], str]:
    """The FMU files as bytes, and a version of the FMUs' code (their stored source hashes)."""
    from ..fmi.build import SPECS, build, fmu_path
    from ..fmi.fmubuild import stored_hash

    build(fmu_dir)
    paths = [fmu_path(s, fmu_dir) for s in SPECS]
    version = hashlib.sha1("".join(stored_hash(p) or "" for p in paths).encode()).hexdigest()[:12]
    return {p.name: p.read_bytes() for p in paths}, version


def finished_ids(out_dir: Path, fmu_version: Optional[str] = None) -> set[str]:
    """Case ids already in results.jsonl (with fmu_version: only those run by these FMUs; a
    result of older code is not reused, the case runs again and its newer row counts)."""
    return {r["case_id"] for r in read_results(out_dir)
            if fmu_version is None or r.get("fmu_version") == fmu_version}


def read_results(out_dir: Path) -> list[dict]:
    path = Path(out_dir) / RESULTS
    rows = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a line cut short by an interruption: that case runs again
    return rows


class _Ledger:
    """Appends rows durably, one JSON line each, and shows progress."""

    def __init__(self, out_dir: Path, total: int, already: int, quiet: bool):
        self.path = Path(out_dir) / RESULTS
        self.total, self.done, self.failed, self.quiet = total, already, 0, quiet
        self.t0 = time.perf_counter()
        self.fh = open(self.path, "a")

    def add(self, row: dict) -> None:
        self.fh.write(json.dumps(row, default=str) + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())
        self.done += 1
        self.failed += row["outcome"] in ("failed", "fmu_error", "diverged")
        if not self.quiet:
            el = time.perf_counter() - self.t0
            filled = round(20 * self.done / max(self.total, 1))
            print(f"  [{'#' * filled}{'.' * (20 - filled)}] {self.done}/{self.total} {row['case_id']} {row['outcome']:9s} "
                  f"({row.get('wall_s') or 0:.1f} s) | done {self.done}, not converged/failed {self.failed}, "
                  f"remaining {self.total - self.done}, elapsed {el:.0f} s", file=sys.stderr, flush=True)

    def close(self) -> None:
        self.fh.close()


def run_campaign(spec: CampaignSpec, out_dir, *, fmu_dir="fmus", scheduler: Optional[str] = None,
                 n_workers: Optional[int] = None, quiet: bool = False, max_cases: Optional[int] = None,
                 runner: Callable = run_case, on_started: Optional[Callable] = None) -> list[dict]:
    """Run the cases of spec not yet in out_dir/results.jsonl; returns all rows of the campaign.

    max_cases: stop after that many new cases (the rest resumes later). on_started(client) is
    called once the tasks are submitted (tests use it to kill a worker mid-campaign)."""
    import dask
    from distributed import Client, LocalCluster, as_completed
    from distributed.scheduler import KilledWorker

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.toml").write_text(Path(spec.source).read_text() if spec.source and Path(spec.source).exists()
                                   else json.dumps({"name": spec.name}))
    cases = spec.cases()
    blobs, version = _fmu_blobs(fmu_dir)
    done = finished_ids(out, version) & {c.id for c in cases}
    todo = [c for c in cases if c.id not in done]
    if max_cases is not None:
        todo = todo[:max_cases]
    if not quiet:
        print(f"campaign {spec.name}: {len(cases)} cases, {len(done)} already finished, {len(todo)} to run",
              file=sys.stderr)
    if todo:
        # one task per worker at a time, so a worker that dies takes only its own case with it
        # (a case queued behind it would otherwise count the crash too), and a case whose
        # worker died 3 times is given up as "failed"
        with dask.config.set({"distributed.scheduler.allowed-failures": 2,
                              "distributed.scheduler.worker-saturation": 1.0}):
            if scheduler:
                client = Client(scheduler)
                cluster = None
            else:
                cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                                       processes=True, host="127.0.0.1", dashboard_address=":0")
                client = Client(cluster)
            ledger = _Ledger(out, len(cases), len(done), quiet)
            try:
                # the FMU bytes (about 0.5 MB) go with each task rather than scattered once: data
                # scattered to workers dies with them, and a crashing case would cancel every other
                futures = {client.submit(runner, _payload(c), t_stop=spec.t_stop, h=spec.h,
                                         t_settle=spec.t_settle, metrics=spec.metrics, fmu_blobs=blobs,
                                         key=f"case-{spec.name}-{c.id}", pure=False): c for c in todo}
                if on_started is not None:
                    on_started(client)
                for fut in as_completed(futures):
                    case = futures[fut]
                    try:
                        row = fut.result()
                    except KilledWorker as e:
                        row = _failed(case, f"worker crashed running this case: {e}")
                    except Exception as e:  # the case raised: record it and go on
                        row = _failed(case, f"{type(e).__name__}: {e}")
                    ledger.add({**row, "fmu_version": version})
            finally:
                ledger.close()
                client.close()
                if cluster is not None:
                    cluster.close()
    by_id = {r["case_id"]: r for r in read_results(out) if r.get("fmu_version") == version}
    return [by_id[c.id] for c in cases if c.id in by_id]


def _payload(case: Case) -> dict:
    return {"id": case.id, "axes": case.axes, "plant": case.plant, "controller": case.controller}


def _failed(case: Case, message: str) -> dict:
    return {"case_id": case.id, **case.axes, "outcome": "failed", "t_end": None, "channel": None,
            "message": message[:300]}
