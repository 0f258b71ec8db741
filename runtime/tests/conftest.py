"""Fixtures: the shipped model and sample, and a Predictor over them.

Tests use the files shipped inside gcf_rt. To test another export or track file, point
GCF_RT_TEST_MODEL / GCF_RT_TEST_TRACKS at it. Assertions are relations (shapes, parity,
invariances), never numbers of one particular model. Tests that run the model use
``sample_window``, the first seconds of the sample, so the suite stays fast for any model size.
Test modules are named test_rt_* so that they never clash with the training suite's modules in
one pytest run.
"""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import pytest

from gcf_rt import Predictor, TrackTable, read_tracks_csv, table_from_arrays
from gcf_rt.registry import DEFAULT_MODEL, registered

from rt_helpers import table_rows, write_csv


def _packaged(env: str, default: Path) -> Path:
    override = os.environ.get(env)
    path = Path(override) if override else default
    if not path.is_file():
        pytest.fail(f"{path} is missing (set {env} to test another file)")
    return path


@pytest.fixture(scope="session")
def model_path() -> Path:
    return _packaged("GCF_RT_TEST_MODEL", registered(DEFAULT_MODEL).path())


@pytest.fixture(scope="session")
def sample_csv() -> Path:
    return _packaged("GCF_RT_TEST_TRACKS",
                     Path(str(resources.files("gcf_rt").joinpath("data", "sample_tracks.csv"))))


@pytest.fixture(scope="session")
def predictor(model_path: Path) -> Predictor:
    return Predictor(model_path)


@pytest.fixture(scope="session")
def sample_table(sample_csv: Path) -> TrackTable:
    return read_tracks_csv(sample_csv)


@pytest.fixture(scope="session")
def sample_window(sample_table: TrackTable, predictor: Predictor) -> TrackTable:
    """The sample's first (T_obs + 4) model steps: a few prediction times for every agent there."""
    meta = predictor.metadata
    keep = sample_table.time <= sample_table.time.min() + (meta.t_obs + 4) * meta.dt
    return table_from_arrays(sample_table.time[keep], sample_table.agent_names[
        sample_table.agent[keep]], sample_table.xy[keep], source="sample window")


@pytest.fixture(scope="session")
def sample_window_csv(sample_window: TrackTable, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`sample_window` as a CSV file (full precision, so it reads back identically)."""
    return write_csv(tmp_path_factory.mktemp("sample") / "window.csv", ["t", "agent_id", "x", "y"],
                     table_rows(sample_window))
