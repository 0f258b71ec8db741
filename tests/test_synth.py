"""The synthetic ramp traffic: deterministic, 10 Hz, collision-free, and genuinely multimodal;
and the tracker degradation that makes it look measured."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcf_rt.grid import resample
from gcf_rt.track_csv import read_tracks_csv
from gcf_rt.tracks import TrackTable
from gcf_train.data.synth import (SCENARIOS, Degradation, degrade, simulate,
                                  write_tracks_csv)

DURATION_S = 150.0
MAINLINE_Y = -10.5   # the right edge of lane 2; below it a vehicle is on lane 3 or a ramp
RAMP_Y = -15.0       # well clear of lane 3's straight part: on the on- or off-ramp's curve
SAMPLE = Path(__file__).resolve().parents[1] / "runtime/src/gcf_rt/data/sample_tracks.csv"


@pytest.fixture(scope="module")
def tables() -> dict[str, TrackTable]:
    return {scenario: simulate(scenario, 0, DURATION_S) for scenario in SCENARIOS}


def tracks(table: TrackTable) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per vehicle, its (times, points) in time order."""
    order = np.lexsort((table.time, table.agent))
    agent, time, xy = table.agent[order], table.time[order], table.xy[order]
    cuts = np.flatnonzero(np.diff(agent)) + 1
    return list(zip(np.split(time, cuts), np.split(xy, cuts)))


def test_same_seed_same_traffic_other_seed_other_traffic() -> None:
    first, again, other = (simulate("mixed", seed, 20.0) for seed in (3, 3, 4))
    for name in ("time", "agent", "xy", "agent_names"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
    assert first.source == "synth:mixed:3"
    assert first.xy.shape != other.xy.shape or not np.allclose(first.xy, other.xy)


def test_unknown_scenario_is_refused() -> None:
    with pytest.raises(ValueError, match="scenario"):
        simulate("roundabout", 0, 10.0)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_sampled_at_10_hz_on_one_clock_without_gaps(tables: dict[str, TrackTable],
                                                    scenario: str) -> None:
    table = tables[scenario]
    assert np.all(np.isfinite(table.time)) and np.all(np.isfinite(table.xy))
    ticks = table.time * 10.0
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-9)
    assert table.time.min() == 0.0 and table.time.max() == pytest.approx(DURATION_S - 0.1)
    assert table.median_interval() == pytest.approx(0.1)
    for time, _ in tracks(table):
        np.testing.assert_allclose(np.diff(time), 0.1, atol=1e-9)


def test_other_sample_rates() -> None:
    table = simulate("merge", 1, 20.0, sample_hz=5.0)
    steps = np.concatenate([np.diff(time) for time, _ in tracks(table)])
    np.testing.assert_allclose(steps, 0.2, atol=1e-9)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_vehicles_take_the_ramp_keep_and_change_lanes(tables: dict[str, TrackTable],
                                                     scenario: str) -> None:
    exits = merges = keeps = changes = 0
    all_tracks = tracks(tables[scenario])
    for _, xy in all_tracks:
        y = xy[:, 1]
        exits += y[0] > MAINLINE_Y and y[-1] < RAMP_Y
        merges += y[0] < RAMP_Y and y[-1] > MAINLINE_Y
        if y.min() > MAINLINE_Y:  # stayed on the mainline: kept its lane or changed
            keeps += np.ptp(y) < 0.5
            changes += np.ptp(y) > 2.5
    n = len(all_tracks)
    assert n > 150
    assert (exits >= 0.03 * n) == (scenario != "merge")
    assert (merges >= 0.03 * n) == (scenario != "diverge")
    assert exits + merges < 0.5 * n
    assert keeps > 0.4 * n
    assert changes > 0.05 * n


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_no_collisions(tables: dict[str, TrackTable], scenario: str) -> None:
    table = tables[scenario]
    order = np.lexsort((table.xy[:, 0], table.time))
    time, xy = table.time[order], table.xy[order]
    checked = 0
    # Sorted by x within each frame, any pair closer than 5 m in x lies within a few places.
    for k in range(1, 12):
        same_frame = time[k:] == time[:-k]
        dx, dy = np.abs(xy[k:] - xy[:-k]).T
        dx, dy = dx[same_frame], dy[same_frame]
        same_lane = dy < 1.75
        checked += int(same_lane.sum())
        assert np.all(dx[same_lane] > 5.0), "two vehicles overlap in one lane"
        assert np.all(np.hypot(dx, dy) > 2.5), "two vehicles touch"
    assert checked > 1000


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_speeds_are_plausible(tables: dict[str, TrackTable], scenario: str) -> None:
    speeds, forward = [], []
    for _, xy in tracks(tables[scenario]):
        step = xy[10:] - xy[:-10]  # one second, to average out the detection noise
        speeds.append(np.hypot(*step.T))
        forward.append(step[:, 0])
    speed, forward = np.concatenate(speeds), np.concatenate(forward)
    assert speed.max() < 30.0
    assert forward.min() > -0.5  # nobody reverses
    assert 5.0 < speed.mean() < 22.0
    assert np.quantile(speed, 0.95) > 14.0  # well above ramp speed: traffic flows


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_lane_changes_are_smooth(tables: dict[str, TrackTable], scenario: str) -> None:
    drift, between = [], []
    for _, xy in tracks(tables[scenario]):
        y = xy[:, 1]
        beside = (y[5:] > RAMP_Y + 1.0) & (y[:-5] > RAMP_Y + 1.0)  # not yet on a ramp's curve
        drift.append(np.abs(y[5:] - y[:-5])[beside])
        offset = np.abs((-y / 3.5) % 1.0 - 0.5)  # 0 on a lane centre, 0.5 on a lane marking
        between.append(offset[y > RAMP_Y + 1.0])
    # A 3-4 s minimum-jerk move covers under a third of a lane in half a second; a jump all of it.
    assert np.concatenate(drift).max() < 2.0
    assert np.mean(np.concatenate(between) > 0.25) > 0.002  # some are caught mid-change


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_resamples_into_model_windows(tables: dict[str, TrackTable], scenario: str) -> None:
    table = tables[scenario]
    grid = resample(table, 0.4)
    assert len(np.unique(grid.agent)) == grid.agent.size  # one gap-free segment per vehicle
    assert grid.agent.size > 0.9 * len(table.agent_names)
    assert np.mean(grid.length >= 20) > 0.6  # 8 s windows: 8 observed + 12 future steps


def test_csv_round_trip(tmp_path: Path) -> None:
    table = simulate("diverge", 2, 15.0)
    path = tmp_path / "tracks.csv"
    write_tracks_csv(table, path)
    assert path.read_text().splitlines()[0] == "t,agent_id,x,y"
    back = read_tracks_csv(path)
    assert len(back) == len(table)
    np.testing.assert_allclose(back.time, table.time, atol=5e-4)
    np.testing.assert_allclose(back.xy, table.xy, atol=5e-5)
    np.testing.assert_array_equal(back.agent_names[back.agent], table.agent_names[table.agent])


def test_shipped_sample_is_small_synthetic_traffic() -> None:
    assert SAMPLE.stat().st_size < 1_000_000
    sample = read_tracks_csv(SAMPLE)
    assert sample.median_interval() == pytest.approx(0.1)
    assert 20 <= len(sample.agent_names) <= 200
    assert np.any(sample.xy[:, 1] < RAMP_Y)  # it shows the ramps too


def test_weave_mergers_and_exiters_cross_on_one_lane(tables: dict[str, TrackTable]) -> None:
    """In ``weave`` lane 3 is one auxiliary lane that mergers leave and exiters enter along the
    same stretch; in ``mixed`` its acceleration and deceleration parts are 70 m apart."""
    def lane3_reach(scenario: str) -> tuple[np.ndarray, np.ndarray]:
        mergers, exiters = [], []
        for _, xy in tracks(tables[scenario]):
            on_lane3 = xy[np.abs(xy[:, 1] + 12.25) < 0.5, 0]
            if on_lane3.size and xy[0, 1] < RAMP_Y < MAINLINE_Y < xy[-1, 1]:
                mergers.append(on_lane3.max())  # where it left lane 3
            elif on_lane3.size and xy[0, 1] > MAINLINE_Y > RAMP_Y > xy[-1, 1]:
                exiters.append(on_lane3.min())  # where it reached lane 3
        return np.array(mergers), np.array(exiters)

    mergers, exiters = lane3_reach("weave")
    assert mergers.size > 5 and exiters.size > 5
    # some exiters reach lane 3 before the last mergers have left it
    assert np.mean(exiters < np.quantile(mergers, 0.75)) > 0.2
    mergers, exiters = lane3_reach("mixed")
    assert exiters.min() > mergers.max()


TRACKER = Degradation(noise_m=0.2, drop_rate=0.05, gap_per_s=0.02, gap_s=(0.5, 2.0))


@pytest.fixture(scope="module")
def clean() -> TrackTable:
    return simulate("weave", 5, 60.0)


def test_degradation_is_deterministic_per_seed_and_off_by_default(clean: TrackTable) -> None:
    first, again, other = (degrade(clean, TRACKER, seed) for seed in (1, 1, 2))
    np.testing.assert_array_equal(first.xy, again.xy)
    np.testing.assert_array_equal(first.time, again.time)
    assert len(first) != len(other) or not np.allclose(first.xy, other.xy)
    untouched = degrade(clean, Degradation(), 1)
    np.testing.assert_array_equal(untouched.xy, clean.xy)
    np.testing.assert_array_equal(untouched.agent_names[untouched.agent],
                                  clean.agent_names[clean.agent])


def test_degradation_adds_the_stated_noise_and_drops_the_stated_share(clean: TrackTable) -> None:
    noisy = degrade(clean, Degradation(noise_m=0.2), 3)
    assert np.std(noisy.xy - clean.xy) == pytest.approx(0.2, rel=0.02)
    dropped = degrade(clean, Degradation(drop_rate=0.05), 3)
    assert 1 - len(dropped) / len(clean) == pytest.approx(0.05, abs=0.005)
    # frames lost one by one are interpolated over: every vehicle stays one segment
    grid = resample(dropped, 0.4)
    assert np.mean(np.bincount(grid.agent) == 1) > 0.99


def test_gaps_are_missing_rows_that_split_tracks(clean: TrackTable, tmp_path: Path) -> None:
    path = tmp_path / "degraded.csv"
    write_tracks_csv(degrade(clean, Degradation(gap_per_s=0.05, gap_s=(0.5, 2.0)), 4), path)
    gappy = read_tracks_csv(path)  # the gaps survive the CSV: rows are missing, not marked
    steps = np.concatenate([np.diff(time) for time, _ in tracks(gappy)])
    holes = steps[steps > 0.15]
    # a 0.5-2 s gap at 10 Hz leaves a 0.6-2.1 s hole; only gaps that overlap leave longer ones
    assert holes.size > 10 and holes.min() > 0.55 and np.quantile(holes, 0.9) < 2.15
    grid = resample(gappy, 0.4)
    assert grid.agent.size > len(np.unique(grid.agent))  # a gap longer than a step splits


def test_degradation_out_of_range_is_refused() -> None:
    for bad in ({"noise_m": -0.1}, {"drop_rate": 1.0}, {"gap_per_s": -1.0}, {"gap_s": (2.0, 1.0)}):
        with pytest.raises(ValueError, match="out of range"):
            Degradation(**bad)
