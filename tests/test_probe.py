"""Every probe case (tests/probe.py, tests/probe_cases/) as a subprocess: a true error, no signal."""
from __future__ import annotations

import pytest

from probe import all_cases, run_case

pytestmark = pytest.mark.fmu
CASES = all_cases()


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_probe_case(case, fmu_dir, tmp_path):
    outcome = run_case(case, fmu_dir, tmp_path)
    assert not outcome.problems, f"{case.what}: {outcome.problems}\n--- output ---\n{outcome.output[-3000:]}"
