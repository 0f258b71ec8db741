"""OnlinePredictor: at every frame, the prediction from that instant, equal to the batch path on
the rows known then, in bounded memory; and the frame budget."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from gcf_rt import GcfError, OnlinePredictor, TrackTable, build_scenes, resample, table_from_arrays
from gcf_rt.grid import to_grid
from gcf_rt.online import FrameBudget, constant_velocity
from gcf_rt.results import SOURCE_CONSTANT_VELOCITY, SOURCE_MODEL

from rt_strategies import track_tables


def _frames(table: TrackTable):
    """The table as time-ordered frames (t, ids, xy)."""
    order = np.argsort(table.time, kind="stable")
    t, names, xy = table.time[order], table.agent_names[table.agent[order]], table.xy[order]
    bounds = np.flatnonzero(np.diff(t)) + 1
    for rows in np.split(np.arange(len(t)), bounds):
        yield float(t[rows[0]]), names[rows], xy[rows]


def _known_at(table: TrackTable, t: float) -> TrackTable:
    """The rows a tracker has published by time ``t``."""
    rows = table.time <= t
    return table_from_arrays(table.time[rows], table.agent_names[table.agent[rows]],
                             table.xy[rows])


def _batch_at(spec, table: TrackTable, t: float):
    """The batch path's scenes from instant ``t`` on the rows known then (`to_grid`: the batch
    refusal of coarse input has no online counterpart)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return build_scenes(to_grid(_known_at(table, t), spec.dt, t), spec, steps=np.array([0]))


def _assert_online_matches_batch(predictor, table: TrackTable, frames: int | None = None) -> None:
    """At every frame (or the first ``frames``), the online scenes are the batch scenes from that
    instant: the same agents, answered at every frame where the batch path has one."""
    spec = predictor.metadata.spec
    online = OnlinePredictor(predictor)
    for i, (t, ids, xy) in enumerate(_frames(table)):
        if frames is not None and i == frames:
            break
        scenes = online.observe(t, ids, xy)
        batch = _batch_at(spec, table, t)
        if scenes is None:
            assert len(batch) == 0, f"no answer at t={t:g}, where the batch path has one"
            continue
        assert np.all(scenes.step == 0) and scenes.time_origin == t
        _assert_same_scenes(scenes, batch)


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


def test_every_frame_is_answered_from_its_own_instant(predictor, sample_table):
    """The 10 Hz sample, frame by frame: every frame where some agent has a full history gets
    the scenes from that frame's time."""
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
    _assert_online_matches_batch(predictor, table, frames=120)


def test_online_predictions_equal_predict_tracks_at_every_frame(predictor, sample_table):
    online = OnlinePredictor(predictor)
    compared = 0
    for t, ids, xy in _frames(sample_table):
        prediction = online.update(t, ids, xy)
        if prediction is None:
            continue
        batch = predictor.predict_tracks(_known_at(sample_table, t), at=t).prediction
        assert prediction.agent_ids.tolist() == batch.agent_ids.tolist()
        assert np.all(prediction.t0 == t) and np.all(prediction.source == SOURCE_MODEL)
        for name in ("trajectories", "probabilities", "mode_indices", "headings"):
            np.testing.assert_array_equal(getattr(prediction, name), getattr(batch, name))
        compared += 1
        if compared == 8:
            break
    assert compared == 8


def test_silent_agents_are_forgotten(predictor, sample_table):
    online = OnlinePredictor(predictor, forget_after_s=1.5)
    for frame in _frames(sample_table):
        online.observe(*frame)
    assert online.tracked_agents
    last = float(sample_table.time.max())
    online.update(last + 1.0, [], np.zeros((0, 2)))
    online.update(last + 2.0, [], np.zeros((0, 2)))
    assert online.tracked_agents == ()
    assert online.buffered_samples == 0


def test_buffer_stays_bounded_on_a_fast_stream(predictor):
    """100 Hz for 30 s, one agent driving: a window's worth of raw samples, answered from the
    first frame with a full history on."""
    online = OnlinePredictor(predictor)
    meta = predictor.metadata
    window_s = (meta.t_obs - 1) * meta.dt
    worst, answered = 0, 0
    for i in range(3000):
        t = i * 0.01
        answered += online.update(t, ["car"], [[25.0 * t, 0.0]]) is not None
        worst = max(worst, online.buffered_samples)
    assert worst <= round(window_s / 0.01) + 2
    assert answered == 3000 - round(window_s / 0.01)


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
    online = OnlinePredictor(predictor)
    for t, frame_ids, frame_xy in _frames(table):
        scenes = online.observe(t, frame_ids, frame_xy)
        batch = _batch_at(spec, table, t)
        if scenes is None:
            assert len(batch) == 0
        else:
            _assert_same_scenes(scenes, batch)


# --- The budget per cycle ---------------------------------------------------------------------
def _crowd(n: int, t: float) -> tuple[list[str], np.ndarray]:
    """``n`` agents in a column along +x, agent i at 10 * i metres from the origin, driving."""
    ids = [f"car{i:02d}" for i in range(n)]
    xy = np.stack([10.0 * np.arange(n) + 20.0 * t, np.full(n, 3.0)], axis=1)
    return ids, xy


def _feed(online: OnlinePredictor, n: int, frames: int, ego_x: float = 0.0):
    """``frames`` frames at 10 Hz, the ego driving with the column at ``ego_x`` along it."""
    prediction = None
    for i in range(frames):
        t = round(0.1 * i, 6)
        prediction = online.update(t, *_crowd(n, t), ego=(ego_x + 20.0 * t, 0.0))
    return prediction


def test_a_cap_gives_the_nearest_agents_the_model_and_the_rest_constant_velocity(predictor):
    # Nearest to the ego: car09 (5 m), then car10 / car08 (5.4 m, 15 m ...).
    capped = _feed(OnlinePredictor(predictor, budget=FrameBudget(max_agents=3)), 12, 40, 95.0)
    free = _feed(OnlinePredictor(predictor), 12, 40)
    by_model = set(capped.agent_ids[capped.source == SOURCE_MODEL].tolist())
    assert by_model == {"car09", "car10", "car08"}
    model = capped.source == SOURCE_MODEL
    # The model's rows are exactly the uncapped run's: a prediction never depends on its batch.
    np.testing.assert_array_equal(capped.trajectories[model], free.trajectories[model])
    cv = capped.take(capped.source == SOURCE_CONSTANT_VELOCITY)
    assert len(cv) == 9 and set(cv.source_names) == {"constant-velocity"}
    np.testing.assert_allclose(cv.probabilities[:, 0], 1.0)
    np.testing.assert_array_equal(cv.mode_indices, -1)
    dt = predictor.metadata.dt
    # 20 m/s along +x from the last position: exactly the column's own motion.
    now = capped.t0[0]
    _, xy = _crowd(12, now)
    ahead = 20.0 * dt * np.arange(1, predictor.metadata.t_pred + 1)
    start = xy[[int(name[3:]) for name in cv.agent_ids]]
    np.testing.assert_allclose(cv.trajectories[:, 0, :, 0], start[:, :1] + ahead, atol=1e-9)
    np.testing.assert_allclose(cv.trajectories[:, 0, :, 1], 3.0, atol=1e-9)
    np.testing.assert_allclose(cv.headings, 0.0, atol=1e-12)


def test_a_zero_deadline_leaves_every_agent_to_constant_velocity_and_a_wide_one_to_the_model(
        predictor):
    none = _feed(OnlinePredictor(predictor, budget=FrameBudget(deadline_ms=0.0)), 5, 40)
    assert np.all(none.source == SOURCE_CONSTANT_VELOCITY)
    wide = _feed(OnlinePredictor(predictor, budget=FrameBudget(deadline_ms=10_000.0)), 5, 40)
    assert np.all(wide.source == SOURCE_MODEL)


def test_a_budget_needs_the_ego_position_and_sane_limits(predictor):
    online = OnlinePredictor(predictor, budget=FrameBudget(max_agents=2))
    with pytest.raises(GcfError, match="ego"):
        online.update(0.0, ["a"], [[0.0, 0.0]])
    with pytest.raises(GcfError, match="finite"):
        online.update(0.1, ["a"], [[0.0, 0.0]], ego=(np.nan, 0.0))
    online.update(0.1, ["a"], [[0.0, 0.0]], ego=(0.0, 0.0))  # the refused frame left no trace
    for bad in (dict(max_agents=-1), dict(max_agents=1.5), dict(max_agents=True),
                dict(deadline_ms=float("nan"))):
        with pytest.raises(GcfError):
            FrameBudget(**bad)


def test_constant_velocity_continues_the_last_step(predictor):
    spec = predictor.metadata.spec
    history = np.stack([np.arange(spec.t_obs) * 0.4, np.arange(spec.t_obs) * 0.3], axis=1)
    scenes = predictor.scenes_from_arrays(history[None])
    path = constant_velocity(scenes, 3, 2, 0.4)
    np.testing.assert_allclose(path.trajectories[0, 0], history[-1] + np.outer([1, 2, 3],
                                                                                [0.4, 0.3]))
    np.testing.assert_allclose(path.headings[0, 0], np.arctan2(0.3, 0.4))
