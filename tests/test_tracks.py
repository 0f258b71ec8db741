"""Track loading and resampling: the first half of the scene contract."""
from __future__ import annotations

import numpy as np
import pytest

from gcf_rt.errors import GcfError
from gcf_rt.grid import resample
from gcf_rt.track_csv import read_tracks_csv
from gcf_rt.tracks import ColumnMap, table_from_arrays


def write(tmp_path, text: str, name: str = "tracks.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_resampling_10hz_to_model_step_is_linear_and_exact_on_grid():
    t = np.arange(0, 4.01, 0.1)
    xy = np.stack([3.0 * t + 1.0, -2.0 * t], axis=1)
    grid = resample(table_from_arrays(t, np.zeros(len(t)), xy), 0.4)
    assert grid.length.tolist() == [11] and grid.start.tolist() == [0]
    steps = np.arange(11) * 0.4
    np.testing.assert_allclose(grid.xy, np.stack([3 * steps + 1, -2 * steps], 1), atol=1e-12)


def test_off_grid_samples_are_interpolated_between_brackets():
    t = np.array([0.15, 0.55, 0.95])
    xy = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
    grid = resample(table_from_arrays(t, ["a"] * 3, xy), 0.4)
    assert grid.start.tolist() == [1] and grid.length.tolist() == [2]  # 0.4 and 0.8
    np.testing.assert_allclose(grid.xy, [[2.5, 0.0], [4.0, 2.5]])


def test_gaps_longer_than_a_step_split_the_track():
    t = np.array([0.0, 0.4, 0.8, 2.0, 2.4])
    grid = resample(table_from_arrays(t, [7] * 5, np.zeros((5, 2))), 0.4)
    assert grid.start.tolist() == [0, 5] and grid.length.tolist() == [3, 2]


def test_unsorted_rows_give_the_same_grid():
    rng = np.random.default_rng(0)
    t = np.tile(np.arange(0, 2.0, 0.1), 3)
    agent = np.repeat([1, 2, 3], 20)
    xy = rng.normal(size=(60, 2))
    order = rng.permutation(60)
    a = resample(table_from_arrays(t, agent, xy), 0.4)
    b = resample(table_from_arrays(t[order], agent[order], xy[order]), 0.4)
    np.testing.assert_array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(a.start, b.start)


def test_coarse_input_is_refused_with_a_unit_hint():
    t = np.arange(10.0)
    with pytest.raises(GcfError, match="coarser than the model step.*time-unit"):
        resample(table_from_arrays(t, np.zeros(10), np.zeros((10, 2))), 0.4)


def test_csv_with_mapped_columns_and_time_unit(tmp_path):
    rows = "\n".join(f"{f},car{a},{f * 0.1 + a},{a}" for f in range(0, 30) for a in (1, 2))
    path = write(tmp_path, "frame,track,px,py\n" + rows + "\n")
    table = read_tracks_csv(path, ColumnMap("frame", "track", "px", "py"), time_unit=0.1)
    assert len(table) == 60 and list(table.agent_names) == ["car1", "car2"]
    np.testing.assert_allclose(table.time.max(), 2.9)
    assert table.median_interval() == pytest.approx(0.1)


@pytest.mark.parametrize("body, line, field, reason", [
    ("t,agent_id,x,y\n0,1,0,0\n0.1,1,abc,0\n", 3, "x", "not a number"),
    ("t,agent_id,x,y\n0,1,0,0\n0.1,1,nan,0\n", 3, "x", "not a finite number"),
    ("t,agent_id,x,y\n0,1,0,0\ninf,1,1,0\n", 3, "t", "not a finite number"),
    ("t,agent_id,x,y\n0,1,0,0\n0,1,1,0\n", 3, "t", "two different positions"),
    ("t,agent_id,x\n0,1,0\n", 1, "y", "missing column"),
    ("t,agent_id,x,y\n0,1,0\n", 2, None, "expected 4 fields"),
])
def test_bad_rows_name_file_line_and_field(tmp_path, body, line, field, reason):
    path = write(tmp_path, body)
    with pytest.raises(GcfError) as err:
        read_tracks_csv(path)
    assert (err.value.path, err.value.line, err.value.field) == (str(path), line, field)
    assert reason in str(err.value) and str(path) in str(err.value)


def test_exact_duplicates_are_dropped_and_counted(tmp_path):
    path = write(tmp_path, "t,agent_id,x,y\n0,1,0,0\n0,1,0,0\n0.4,1,1,0\n")
    table = read_tracks_csv(path)
    assert len(table) == 2 and table.dropped_duplicates == 1


def test_missing_file_is_a_clean_error(tmp_path):
    with pytest.raises(GcfError, match="no such file"):
        read_tracks_csv(tmp_path / "nope.csv")
