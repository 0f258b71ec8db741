"""Predictor: loading and refusing models, shapes, top-k, input forms, invariances."""
from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from gcf_rt import GcfError, Predictor, build_scenes, resample, table_from_arrays
from gcf_rt.contract import ModelMetadata
from gcf_rt.registry import DEFAULT_MODEL, registered
from gcf_rt.session import read_metadata

from rt_helpers import copy_with_metadata, model_props, moving


def _busiest_scenes(predictor, table):
    spec = predictor.metadata.spec
    scenes = build_scenes(resample(table, spec.dt), spec)
    steps, counts = np.unique(scenes.step, return_counts=True)
    return scenes.take(scenes.step == steps[np.argmax(counts)])


def _moved(table, shift=(0.0, 0.0), angle=0.0):
    c, s = np.cos(angle), np.sin(angle)
    xy = table.xy @ np.array([[c, s], [-s, c]]) + np.asarray(shift)
    return table_from_arrays(table.time, table.agent_names[table.agent], xy)


def test_default_model_is_the_shipped_one():
    predictor = Predictor()
    assert Path(predictor.model_path) == registered(DEFAULT_MODEL).path()
    assert predictor.metadata == read_metadata(predictor.model_path)


def test_prediction_shapes_probabilities_and_ranking(predictor, sample_window):
    meta = predictor.metadata
    result = predictor.predict_tracks(sample_window)
    pred = result.prediction
    assert len(pred) > 0
    assert pred.trajectories.shape == (len(pred), meta.top_k, meta.t_pred, 2)
    assert pred.trajectories.dtype == np.float64
    assert pred.probabilities.shape == pred.mode_indices.shape == (len(pred), meta.top_k)
    np.testing.assert_allclose(pred.probabilities.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(np.diff(pred.probabilities, axis=1) <= 1e-6), "modes not ranked"
    assert np.all((pred.mode_indices >= 0) & (pred.mode_indices < meta.k_modes))
    assert all(len(set(row)) == meta.top_k for row in pred.mode_indices.tolist())
    keys = set(zip(pred.agent.tolist(), pred.step.tolist()))
    assert len(keys) == len(pred), "one scene per agent and step"
    np.testing.assert_allclose(pred.t0, pred.step * meta.dt)


def test_top_k_keeps_leading_modes_renormalised(predictor, sample_window):
    full = predictor.predict_tracks(sample_window).prediction
    two = predictor.predict_tracks(sample_window, top_k=2).prediction
    np.testing.assert_array_equal(two.trajectories, full.trajectories[:, :2])
    np.testing.assert_array_equal(two.mode_indices, full.mode_indices[:, :2])
    expected = full.probabilities[:, :2] / full.probabilities[:, :2].sum(axis=1, keepdims=True)
    np.testing.assert_allclose(two.probabilities, expected, rtol=1e-6)
    np.testing.assert_allclose(two.probabilities.sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("top_k", [0, "model+1"])
def test_top_k_outside_model_range_is_refused(predictor, sample_window, top_k):
    k = predictor.metadata.top_k + 1 if top_k == "model+1" else top_k
    with pytest.raises(GcfError, match="top_k"):
        predictor.predict_tracks(sample_window, top_k=k)


def test_plain_arrays_select_neighbours_like_the_track_path(predictor, sample_window):
    scenes = _busiest_scenes(predictor, sample_window)
    # Every agent at this step is a target and a candidate; each target's candidates are the others.
    others = np.stack([np.delete(scenes.target_obs, b, axis=0) for b in range(len(scenes))])
    from_arrays = predictor.scenes_from_arrays(scenes.target_obs, others)
    np.testing.assert_array_equal(from_arrays.neighbor_mask, scenes.neighbor_mask)
    np.testing.assert_array_equal(from_arrays.neighbor_obs, scenes.neighbor_obs)
    plain = predictor.predict(scenes.target_obs, others)
    tracked = predictor.predict(scenes)
    assert plain.agent is None and plain.step is None
    np.testing.assert_array_equal(plain.trajectories, tracked.trajectories)
    np.testing.assert_array_equal(plain.probabilities, tracked.probabilities)


def test_masked_out_neighbours_are_ignored(predictor, sample_window):
    scenes = _busiest_scenes(predictor, sample_window)
    others = np.stack([np.delete(scenes.target_obs, b, axis=0) for b in range(len(scenes))])
    junk = np.full_like(others[:, :1], np.nan)  # NaN is allowed where the mask is false
    padded = np.concatenate([others, junk], axis=1)
    mask = np.ones(padded.shape[:2], dtype=bool)
    mask[:, -1] = False
    np.testing.assert_array_equal(predictor.predict(scenes.target_obs, padded, mask).trajectories,
                                  predictor.predict(scenes.target_obs, others).trajectories)


def test_targets_alone_and_bad_arrays(predictor):
    meta = predictor.metadata
    track = np.stack([np.arange(meta.t_obs) * 10.0 * meta.dt, np.zeros(meta.t_obs)], axis=1)
    alone = predictor.predict(track[None])
    assert alone.trajectories.shape == (1, meta.top_k, meta.t_pred, 2)
    assert np.isfinite(alone.trajectories).all()
    with pytest.raises(GcfError, match="target histories must be"):
        predictor.predict(track[None, 1:])
    with pytest.raises(GcfError, match="not finite"):
        predictor.predict(np.where(track == 0.0, np.nan, track)[None])
    empty = predictor.predict(np.zeros((0, meta.t_obs, 2)))
    assert empty.trajectories.shape == (0, meta.top_k, meta.t_pred, 2)


def test_chunked_batches_give_the_same_predictions(model_path, predictor, sample_window):
    if predictor.metadata.precision == "int8":
        pytest.skip("dynamic int8 quantisation scales activations per batch: batching matters")
    small = Predictor(model_path, threads=1, max_batch=5)
    a = predictor.predict_tracks(sample_window).prediction
    b = small.predict_tracks(sample_window).prediction
    np.testing.assert_array_equal(a.agent, b.agent)
    np.testing.assert_array_equal(a.step, b.step)
    np.testing.assert_allclose(a.trajectories, b.trajectories, rtol=0, atol=1e-4)
    np.testing.assert_allclose(a.probabilities, b.probabilities, atol=1e-5)


def test_concurrent_predict_calls_agree(predictor, sample_window):
    scenes = _busiest_scenes(predictor, sample_window)
    expected = predictor.predict(scenes).trajectories
    results: list[np.ndarray] = []
    work = lambda: results.append(predictor.predict(scenes).trajectories)  # noqa: E731
    threads = [threading.Thread(target=work) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(results) == 4
    for result in results:
        np.testing.assert_allclose(result, expected, rtol=1e-6, atol=1e-6)


def test_utm_offset_shifts_predictions(predictor, sample_window):
    shift = np.array([5e5, 4.5e6])
    base = predictor.predict_tracks(sample_window).prediction
    utm = predictor.predict_tracks(_moved(sample_window, shift)).prediction
    np.testing.assert_array_equal(base.agent, utm.agent)
    np.testing.assert_allclose(utm.trajectories - shift, base.trajectories, rtol=0, atol=1e-3)
    np.testing.assert_allclose(utm.probabilities, base.probabilities, atol=1e-5)


def test_rotating_the_world_rotates_predictions(predictor, sample_window):
    angle = np.deg2rad(37.0)
    spec = predictor.metadata.spec
    base = build_scenes(resample(sample_window, spec.dt), spec)
    rows = moving(base.target_obs)  # a standing target has no heading to rotate with
    assert rows.sum() > 0
    turned = predictor.predict_tracks(_moved(sample_window, angle=angle)).prediction
    c, s = np.cos(angle), np.sin(angle)
    expected = predictor.predict(base).trajectories @ np.array([[c, s], [-s, c]])
    np.testing.assert_allclose(turned.trajectories[rows], expected[rows], rtol=0, atol=1e-3)


def test_short_histories_are_skipped_and_named(predictor, sample_window):
    dt, t_obs = predictor.metadata.dt, predictor.metadata.t_obs
    t0 = float(predictor.predict_tracks(sample_window).prediction.t0.max())
    short_t = t0 - dt * np.arange(t_obs - 1)[::-1] + 1e-3  # t_obs - 1 steps up to just past t0
    table = table_from_arrays(
        np.concatenate([sample_window.time, short_t]),
        np.concatenate([sample_window.agent_names[sample_window.agent], ["short"] * len(short_t)]),
        np.concatenate([sample_window.xy, np.zeros((len(short_t), 2))]))
    every = predictor.predict_tracks(table)
    assert "short" in every.skipped_agents
    assert "short" not in every.prediction.agent_ids
    at = predictor.predict_tracks(table, at=t0)
    assert "short" in at.skipped_agents
    assert len(at.prediction) > 0 and np.all(at.prediction.t0 == t0)


@pytest.mark.parametrize("phase", [0.1, 0.2, 0.3, 0.05])
def test_a_time_off_the_grid_is_the_grid_prediction_of_the_shifted_recording(predictor,
                                                                             sample_window, phase):
    """From any instant the history is resampled back from it: predicting the recording at
    ``n * dt + phase`` is predicting the recording shifted by ``-phase`` at ``n * dt``."""
    dt = predictor.metadata.dt
    at = 10 * dt + phase
    off = predictor.predict_tracks(sample_window, at=at).prediction
    shifted = table_from_arrays(sample_window.time - phase, sample_window.agent_names[
        sample_window.agent], sample_window.xy)
    on = predictor.predict_tracks(shifted, at=10 * dt).prediction  # 10 * dt is on the grid
    assert len(off) > 0 and np.all(off.t0 == at) and np.all(off.step == 0)
    np.testing.assert_array_equal(off.agent_ids, on.agent_ids)
    np.testing.assert_allclose(off.trajectories, on.trajectories, rtol=0, atol=1e-6)
    np.testing.assert_allclose(off.probabilities, on.probabilities, rtol=0, atol=1e-6)


def test_an_instant_between_samples_interpolates_the_history(predictor):
    """A straight walk at 1.3 m/s sampled at 10 Hz: the history at an instant between two
    samples is the walk's true position at each of its times."""
    meta = predictor.metadata
    t = np.round(np.arange(0, 6, 0.1), 6)
    table = table_from_arrays(t, ["w"] * len(t), np.stack([1.3 * t, 0.5 + 0 * t], axis=1))
    at = 4.87
    result = predictor.predict_tracks(table, at=at).prediction
    history = at - np.arange(meta.t_obs - 1, -1, -1) * meta.dt
    scenes = build_scenes(resample(table, meta.dt, time_origin=at), meta.spec, steps=np.array([0]))
    np.testing.assert_allclose(scenes.target_obs[0, :, 0], 1.3 * history, rtol=0, atol=1e-9)
    assert result.t0[0] == at and result.headings.shape == result.trajectories.shape[:3]


@pytest.mark.parametrize("edit, message", [
    (lambda props: {}, "is missing"),
    (lambda props: {k: v for k, v in props.items() if k != "gcf.dt"}, "'gcf.dt' is missing"),
    (lambda props: {**props, "gcf.convention_version": "99"}, "convention"),
    (lambda props: {**props, "gcf.schema_version": "4"},
     r"schema 4 is outside the schemas this runtime reads \(1 to 3\)"),
    (lambda props: {**props, "gcf.schema_version": "0"}, "schema 0 is outside"),
    (lambda props: {k: v for k, v in props.items() if k != "gcf.temperature"}
     | {"gcf.schema_version": "2"}, "'gcf.temperature' is missing"),
    (lambda props: {k: v for k, v in props.items() if k != "gcf.license"}
     | {"gcf.schema_version": "3"}, "'gcf.license' is missing"),
], ids=["no-metadata", "missing-key", "other-convention", "newer-schema", "schema-0",
        "no-temperature", "no-license"])
def test_models_without_gcf_metadata_are_refused(model_path, tmp_path, edit, message):
    bad = copy_with_metadata(model_path, tmp_path / "bad.onnx", edit(model_props(model_path)))
    with pytest.raises(GcfError, match=message) as err:
        Predictor(bad)
    assert err.value.path == str(bad)


@pytest.mark.parametrize("schema, dropped, defaults", [
    (2, ["license"], {"license": "unspecified"}),
    (1, ["agent_type", "temperature", "license"],
     {"agent_type": "unknown", "temperature": 1.0, "license": "unspecified"}),
], ids=["schema-2", "schema-1"])
def test_older_schemas_read_with_the_defaults_of_later_keys(model_path, schema, dropped,
                                                            defaults):
    """The compatibility rule: every schema from 1 up to the runtime's is read; a key added
    later is optional in an older model and takes its default."""
    props = {k: v for k, v in model_props(model_path).items()
             if k.removeprefix("gcf.") not in dropped} | {"gcf.schema_version": str(schema)}
    metadata = ModelMetadata.from_props(props, "old.onnx")
    assert {key: getattr(metadata, key) for key in defaults} == defaults
    assert metadata.schema_version == schema


@pytest.mark.parametrize("edit, message", [
    (lambda props: {**props, "gcf.top_k": "0"}, "top_k=0 must be between 1 and k_modes="),
    (lambda props: {**props, "gcf.top_k": str(int(props["gcf.k_modes"]) + 1)},
     "must be between 1 and k_modes="),
    (lambda props: {**props, "gcf.radius": "-1.0"}, "invalid scene spec"),
    (lambda props: {**props, "gcf.n_max": "1"}, "leaves no neighbour slot"),
    (lambda props: {**props, "gcf.n_max": "100000000"}, "'gcf.n_max' is out of range"),
    (lambda props: {**props, "gcf.t_obs": "8.5"}, "'gcf.t_obs' is not JSON an integer"),
    (lambda props: {**props, "gcf.dt": "true"}, "'gcf.dt' is not JSON a number"),
    (lambda props: {**props, "gcf.target_as_neighbor": "1"}, "not JSON true or false"),
    (lambda props: {**props, "gcf.variant": '"xl"'}, "unknown variant 'xl'"),
    (lambda props: {**props, "gcf.val_metrics": "[]"}, "not JSON an object"),
], ids=["top-k-0", "top-k-above-k", "bad-radius", "no-slot", "huge-dimension", "float-integer",
        "bool-number", "number-bool", "unknown-variant", "metrics-not-object"])
def test_metadata_is_checked_as_the_cpp_reader_checks_it(model_path, edit, message):
    with pytest.raises(GcfError, match=message) as err:
        ModelMetadata.from_props(edit(model_props(model_path)), "m.onnx")
    assert err.value.path == "m.onnx"


def test_unchanged_metadata_copy_still_loads(model_path, tmp_path):
    same = copy_with_metadata(model_path, tmp_path / "same.onnx", model_props(model_path))
    assert Predictor(same).metadata == read_metadata(str(model_path))


def test_unreadable_or_missing_model_is_refused(tmp_path):
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"not a model")
    with pytest.raises(GcfError, match="cannot load"):
        Predictor(garbage)
    with pytest.raises(GcfError, match="no such model file"):
        Predictor(tmp_path / "absent.onnx")


def test_unavailable_provider_falls_back_with_a_log(model_path, caplog):
    with caplog.at_level("WARNING", logger="gcf_rt.predictor"):
        fallback = Predictor(model_path, providers=["NoSuchExecutionProvider",
                                                    "CPUExecutionProvider"])
    assert fallback.providers == ["CPUExecutionProvider"]
    assert "NoSuchExecutionProvider" in caplog.text


def test_batched_selection_equals_one_target_at_a_time(predictor):
    """The vectorised plain-array path chooses, pads and drops exactly as `select_neighbors`
    and `assemble` do for each target alone: over the cap, on ties, at the radius, masked."""
    from gcf_rt.scene import scenes_from_arrays
    from gcf_rt.scene import assemble, select_neighbors

    spec = predictor.metadata.spec
    rng = np.random.default_rng(3)
    n, m = 7, 2 * spec.neighbor_slots
    targets = rng.normal(size=(n, spec.t_obs, 2)) * 5
    offsets = rng.uniform(-0.7, 0.7, size=(n, m, 1, 2)) * spec.radius
    offsets[:, 1] = offsets[:, 0]  # exact ties, broken by index
    candidates = targets[:, None] + offsets
    candidates[0, 2] = targets[0] + [spec.radius, 0.0]  # on the radius: outside
    mask = rng.random((n, m)) > 0.2
    batched = scenes_from_arrays(spec, targets, candidates, mask)
    for b in range(n):
        own = candidates[b][mask[b]]
        chosen, dropped = select_neighbors(targets[b:b + 1], own, np.array([-1]), spec)
        slots, slot_mask = assemble(targets[b:b + 1], own, chosen, spec)
        np.testing.assert_array_equal(batched.neighbor_obs[b], slots[0])
        np.testing.assert_array_equal(batched.neighbor_mask[b], slot_mask[0])
        assert batched.n_dropped[b] == dropped[0]
    assert batched.n_dropped.max() > 0  # the cap was reached somewhere


def test_a_crowd_too_big_for_a_block_is_predicted_a_slice_of_agents_at_a_time(
        predictor, sample_window, monkeypatch):
    """Blocks bounded by memory, not by the crowd: one step split by agent gives the numbers and
    the order of the whole step."""
    import gcf_rt.predictor as predictor_module
    from gcf_rt.grid import step_blocks

    whole = predictor.predict_tracks(sample_window).prediction
    spec = predictor.metadata.spec
    per_scene = spec.n_max * spec.t_obs * 2 * 8
    monkeypatch.setattr(predictor_module, "BLOCK_BYTES", 5 * per_scene)
    assert predictor.block_scenes == 5
    grid = resample(sample_window, spec.dt)
    blocks = step_blocks(grid, spec.t_obs, None, predictor.block_scenes)
    assert any(block.targets is not None for block in blocks), "no step was split"
    sliced = predictor.predict_tracks(sample_window).prediction
    np.testing.assert_array_equal(sliced.agent_ids, whole.agent_ids)
    np.testing.assert_array_equal(sliced.step, whole.step)
    np.testing.assert_array_equal(sliced.trajectories, whole.trajectories)
