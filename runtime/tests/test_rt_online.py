"""OnlinePredictor: frame-by-frame input reproduces the batch path exactly, in bounded memory."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from gcf_rt import GcfError, OnlinePredictor, TrackTable, build_scenes, resample, table_from_arrays
from gcf_rt.tracks import to_grid

from rt_strategies import track_tables


def _frames(table: TrackTable):
    """The table as time-ordered frames (t, ids, xy)."""
    order = np.argsort(table.time, kind="stable")
    t, names, xy = table.time[order], table.agent_names[table.agent[order]], table.xy[order]
    bounds = np.flatnonzero(np.diff(t)) + 1
    for rows in np.split(np.arange(len(t)), bounds):
        yield float(t[rows[0]]), names[rows], xy[rows]


def _stream(online: OnlinePredictor, table: TrackTable) -> dict[int, object]:
    """Feed every frame; the scenes emitted at each completed step."""
    emitted = {}
    for t, ids, xy in _frames(table):
        scenes = online.observe(t, ids, xy)
        if scenes is not None:
            emitted[int(scenes.step[0])] = scenes
    return emitted


def _assert_online_matches_batch(predictor, table: TrackTable) -> None:
    spec = predictor.metadata.spec
    batch = build_scenes(resample(table, spec.dt), spec)
    emitted = _stream(OnlinePredictor(predictor), table)
    batch_steps = set(batch.step.tolist())
    assert set(emitted) <= batch_steps
    assert len(emitted) >= 0.5 * len(batch_steps), "online output skipped most steps"
    for step, online in emitted.items():
        _assert_same_scenes(online, batch.take(batch.step == step))


def _assert_same_scenes(online, expected) -> None:
    """Same targets, neighbours and numbers: bitwise, as both use one formula on one sample set
    (the contract asks for 1e-9)."""
    ids = lambda s, codes: np.where(codes >= 0, s.agent_names[np.maximum(codes, 0)], "")  # noqa: E731
    np.testing.assert_array_equal(ids(online, online.agent), ids(expected, expected.agent))
    np.testing.assert_array_equal(ids(online, online.neighbor_agent),
                                  ids(expected, expected.neighbor_agent))
    np.testing.assert_array_equal(online.neighbor_mask, expected.neighbor_mask)
    np.testing.assert_array_equal(online.target_obs, expected.target_obs)
    np.testing.assert_array_equal(online.neighbor_obs, expected.neighbor_obs)


def test_online_scenes_equal_batch_scenes(predictor, sample_table):
    _assert_online_matches_batch(predictor, sample_table)


@pytest.mark.parametrize("every", [1, 3])
def test_online_equals_batch_with_jitter_dropouts_and_gaps(predictor, sample_table, every):
    """Irregular frame times, lost samples, agents vanishing for longer than the gap limit, and
    (every=3) input sampled more coarsely than 10 Hz."""
    rng = np.random.default_rng(7)
    frame_times = np.unique(sample_table.time)[::every]
    jitter = dict(zip(frame_times, rng.uniform(-0.02, 0.02, frame_times.size)))
    keep = np.isin(sample_table.time, frame_times) & (rng.random(len(sample_table)) > 0.1)
    gap = 2.5 * predictor.metadata.dt
    for code in range(0, len(sample_table.agent_names), 3):  # a real gap for every third agent
        own = sample_table.time[sample_table.agent == code]
        middle = float(np.median(own))
        keep &= ~((sample_table.agent == code) & (np.abs(sample_table.time - middle) < gap / 2))
    time = np.array([t + jitter.get(t, 0.0) for t in sample_table.time])[keep]
    table = table_from_arrays(time, sample_table.agent_names[sample_table.agent][keep],
                              sample_table.xy[keep])
    grid = resample(table, predictor.metadata.dt)
    assert len(grid.length) > len(np.unique(grid.agent)), "no gap split any track"
    _assert_online_matches_batch(predictor, table)


def test_online_predictions_equal_predict_tracks(predictor, sample_table):
    online = OnlinePredictor(predictor)
    compared = 0
    for t, ids, xy in _frames(sample_table):
        prediction = online.update(t, ids, xy)
        if prediction is None:
            continue
        step = int(prediction.step[0])
        batch = predictor.predict_tracks(sample_table, at=step * predictor.metadata.dt).prediction
        assert prediction.agent_ids.tolist() == batch.agent_ids.tolist()
        np.testing.assert_array_equal(prediction.trajectories, batch.trajectories)
        np.testing.assert_array_equal(prediction.probabilities, batch.probabilities)
        np.testing.assert_array_equal(prediction.mode_indices, batch.mode_indices)
        compared += 1
        if compared == 5:
            break
    assert compared == 5


def test_silent_agents_are_forgotten(predictor, sample_table):
    online = OnlinePredictor(predictor, forget_after_s=1.5)
    _stream(online, sample_table)
    assert online.tracked_agents
    last = float(sample_table.time.max())
    online.update(last + 1.0, [], np.zeros((0, 2)))
    online.update(last + 2.0, [], np.zeros((0, 2)))
    assert online.tracked_agents == ()
    assert online.buffered_points == 0


def test_buffer_stays_bounded_on_a_fast_stream(predictor):
    online = OnlinePredictor(predictor)
    t_obs = predictor.metadata.t_obs
    worst = 0
    for i in range(3000):  # 100 Hz for 30 s, one agent driving
        t = i * 0.01
        online.update(t, ["car"], [[25.0 * t, 0.0]])
        worst = max(worst, online.buffered_points)
    assert worst <= t_obs + 3


def test_frames_must_move_forward(predictor):
    online = OnlinePredictor(predictor)
    online.update(1.0, ["a"], [[0.0, 0.0]])
    with pytest.raises(GcfError, match="later than the previous frame"):
        online.update(1.0, ["a"], [[1.0, 0.0]])


def test_bad_frames_are_refused_like_bad_rows(predictor):
    online = OnlinePredictor(predictor)
    with pytest.raises(GcfError, match="finite"):
        online.update(0.0, ["a"], [[np.nan, 0.0]])
    with pytest.raises(GcfError, match="two different positions"):
        online.update(0.1, ["a", "a"], [[0.0, 0.0], [1.0, 0.0]])


def test_forgetting_sooner_than_the_gap_limit_is_refused(predictor):
    with pytest.raises(GcfError, match="gap limit"):
        OnlinePredictor(predictor, forget_after_s=predictor.metadata.dt)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tracks=track_tables())
def test_online_equals_batch_on_hostile_tables(predictor, tracks):
    t, ids, xy = tracks
    spec = predictor.metadata.spec
    try:
        table = table_from_arrays(t, ids, xy)
    except GcfError:
        return
    with np.errstate(over="ignore", invalid="ignore"):
        # to_grid: the batch refusal of coarse input has no online counterpart
        batch = build_scenes(to_grid(table, spec.dt), spec)
    for online in _stream(OnlinePredictor(predictor), table).values():
        _assert_same_scenes(online, batch.take(batch.step == online.step[0]))
