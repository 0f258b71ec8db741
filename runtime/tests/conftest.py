"""Fixtures: the shipped model and sample, and a Predictor over them.

Tests use the files shipped inside gcf_rt. To test another export or track file, point
GCF_RT_TEST_MODEL / GCF_RT_TEST_TRACKS at it. Assertions are relations (shapes, parity,
invariances), never numbers of one particular model. Test modules are named test_rt_* so that
they never clash with the training suite's modules in one pytest run.
"""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import pytest

from gcf_rt import Predictor, TrackTable, read_tracks_csv
from gcf_rt.predictor import SHIPPED_MODEL


def _packaged(env: str, *parts: str) -> Path:
    override = os.environ.get(env)
    path = Path(override) if override else Path(str(resources.files("gcf_rt").joinpath(*parts)))
    if not path.is_file():
        pytest.fail(f"{path} is missing (set {env} to test another file)")
    return path


@pytest.fixture(scope="session")
def model_path() -> Path:
    return _packaged("GCF_RT_TEST_MODEL", "models", SHIPPED_MODEL)


@pytest.fixture(scope="session")
def sample_csv() -> Path:
    return _packaged("GCF_RT_TEST_TRACKS", "data", "sample_tracks.csv")


@pytest.fixture(scope="session")
def predictor(model_path: Path) -> Predictor:
    return Predictor(model_path)


@pytest.fixture(scope="session")
def sample_table(sample_csv: Path) -> TrackTable:
    return read_tracks_csv(sample_csv)
