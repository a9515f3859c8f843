"""The probe: every bad-input and misuse case a careful user tried, each in its own subprocess.

A case passes when the process ends with a non-zero exit code (never a signal: a crash in
pythonfmu or fmpy shows up as one) and its output names the problem (``expect``, a regex).
Cases live in tests/probe_cases/<area>.py as ``CASES = [Case(...), ...]``; tests/test_probe.py
runs them all in CI, and this script runs them by hand:

    python tests/probe.py                # every case, a table of results, exit 1 if one fails
    python tests/probe.py --list
    python tests/probe.py fmi.refused_parameter cli.version

Python cases (``code``) find the FMUs built from this checkout in the folder named by the
environment variable QUADFMU_PROBE_FMUS (``FMU_DIR`` inside the code), a scratch folder in
QUADFMU_PROBE_TMP (``TMP``), and the checkout in QUADFMU_PROBE_ROOT (for its campaigns/, which a
non-editable install does not carry).
"""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import re
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PRELUDE = ("import os, sys\nfrom pathlib import Path\n"
           "FMU_DIR = Path(os.environ['QUADFMU_PROBE_FMUS'])\nTMP = Path(os.environ['QUADFMU_PROBE_TMP'])\n")


@dataclass(frozen=True)
class Case:
    """One probe case. Exactly one of `code` (Python source run with this interpreter) and
    `argv` (a command: 'quadfmu ...' or 'fmpy ...', run from the console scripts of this venv)."""

    name: str
    what: str  # the misuse, in a user's words
    expect: str  # regex the combined stdout + stderr must match (the named error)
    code: Optional[str] = None
    argv: Optional[Sequence[str]] = None
    exit_codes: Optional[Sequence[int]] = None  # allowed exit codes; None: any non-zero
    timeout: float = 120.0  # s
    env: dict = field(default_factory=dict)

    def __post_init__(self):
        if (self.code is None) == (self.argv is None):
            raise ValueError(f"probe case {self.name}: give exactly one of code and argv")


@dataclass
class Outcome:
    case: Case
    returncode: Optional[int]  # None: timed out
    output: str

    @property
    def problems(self) -> list[str]:
        rc, c = self.returncode, self.case
        if rc is None:
            return [f"timed out after {c.timeout:g} s"]
        out = []
        if rc < 0:
            out.append(f"killed by signal {signal.Signals(-rc).name}")
        elif rc == 0:
            out.append("exit code 0")
        elif c.exit_codes is not None and rc not in c.exit_codes:
            out.append(f"exit code {rc}, expected one of {list(c.exit_codes)}")
        if not re.search(c.expect, self.output, flags=re.S):
            out.append(f"output does not match {c.expect!r}")
        return out


def all_cases() -> list[Case]:
    sys.path.insert(0, str(HERE))
    try:
        cases = []
        for mod in sorted(m.name for m in pkgutil.iter_modules([str(HERE / "probe_cases")])):
            module = importlib.import_module(f"probe_cases.{mod}")
            cases += [replace_name(c, f"{mod}.{c.name}") for c in module.CASES]
    finally:
        sys.path.remove(str(HERE))
    names = [c.name for c in cases]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ValueError(f"duplicate probe case names: {sorted(dup)}")
    return cases


def replace_name(case: Case, name: str) -> Case:
    import dataclasses
    return dataclasses.replace(case, name=name)


def _console_script(name: str) -> str:
    exe = Path(sys.executable).with_name(name)
    return str(exe) if exe.exists() else name


def run_case(case: Case, fmu_dir: Path, tmp: Path) -> Outcome:
    env = {**os.environ, "QUADFMU_PROBE_FMUS": str(fmu_dir), "QUADFMU_PROBE_TMP": str(tmp), "QUADFMU_PROBE_ROOT": str(ROOT),
           "PYTHONFAULTHANDLER": "1", **case.env}
    if case.code is not None:
        cmd = [sys.executable, "-c", PRELUDE + case.code]
    else:
        cmd = [_console_script(case.argv[0]), *[a.format(FMU_DIR=fmu_dir, TMP=tmp) for a in case.argv[1:]]]
    try:
        p = subprocess.run(cmd, cwd=tmp, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                           timeout=case.timeout)
    except subprocess.TimeoutExpired as e:
        return Outcome(case, None, (e.stdout or "") + (e.stderr or "") if isinstance(e.stdout, str) else "")
    return Outcome(case, p.returncode, p.stdout + p.stderr)


def build_fmus(folder: Path) -> Path:
    sys.path.insert(0, str(ROOT))
    from orchestration.fmi.build import build
    build(folder, force=True)
    return folder


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help="case names (default: all)")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    ap.add_argument("--fmu-dir", type=Path, help="use FMUs already built there")
    args = ap.parse_args(argv)
    cases = all_cases()
    if args.list:
        for c in cases:
            print(f"{c.name:40s} {c.what}")
        return 0
    if args.names:
        known = {c.name: c for c in cases}
        missing = [n for n in args.names if n not in known]
        if missing:
            ap.error(f"unknown case(s) {missing}; see --list")
        cases = [known[n] for n in args.names]
    with tempfile.TemporaryDirectory(prefix="quadfmu-probe-") as scratch:
        fmu_dir = args.fmu_dir or build_fmus(Path(scratch) / "fmus")
        failed = 0
        for c in cases:
            with tempfile.TemporaryDirectory(dir=scratch) as tmp:
                o = run_case(c, fmu_dir, Path(tmp))
            verdict = "ok" if not o.problems else "FAIL: " + "; ".join(o.problems)
            failed += bool(o.problems)
            print(f"{c.name:40s} rc={o.returncode!s:>4}  {verdict}")
        print(f"{len(cases) - failed} passed, {failed} failed")
        return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
