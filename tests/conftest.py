"""Shared fixtures: the real FMUs are built once per test session into a temporary folder."""
from __future__ import annotations

import pytest

from orchestration.fmi.build import build


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmus")
    build(folder, force=True)
    return folder
