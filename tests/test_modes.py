"""The motion-mode bank switches: train.mode_bank and train.mode_smoothing_ends (modes.py)."""
from __future__ import annotations

import numpy as np
import pytest

from gcf_rt.errors import GcfError
from gcf_rt.scene import Scenes
from gcf_train.config import TrainConfig, from_dict, load_config, with_updates
from gcf_train.modes import (fit_motion_modes, mode_bank_futures, shifted_window_origins,
                             shifted_windows, smooth)
from gcf_train.train import motion_modes, normalized_futures


def _turning_track() -> np.ndarray:
    """20 points (8 observed, 12 future): 4 unit steps along world +x, then 15 along +y."""
    steps = np.array([[1.0, 0.0]] * 4 + [[0.0, 1.0]] * 15)
    return np.array([10.0, -3.0]) + np.concatenate([[[0.0, 0.0]], np.cumsum(steps, 0)])


def test_shifted_windows_are_tutrs_six_each_in_its_own_frame():
    track = _turning_track()[None]
    windows = shifted_windows(track, 8, 12, with_history=True)
    assert list(shifted_window_origins(8)) == [1, 2, 3, 4, 5, 6]
    assert windows.shape == (6, 14, 2)
    # every window starts at the origin, the point before it one step out on +x
    np.testing.assert_allclose(windows[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(windows[:, 0], [[1.0, 0.0]] * 6, atol=1e-12)
    # by hand: origin 1 (track point 1, stepped onto along world +x): the frame turns world +x
    # to -x and world +y to -y; the walker goes 3 more steps along +x, then along +y
    by_hand = [(-1.0, 0.0), (-2.0, 0.0), (-3.0, 0.0), (-3.0, -1.0)]
    np.testing.assert_allclose(windows[0, 2:6], by_hand, atol=1e-12)
    # origin 6 (stepped onto along world +y): world (dx, dy) -> (-dy, dx), a straight line
    np.testing.assert_allclose(windows[5, 2:], [(-j, 0.0) for j in range(1, 13)], atol=1e-12)
    # the frame is the one-step heading's, not the whole history's (which the future keeps)
    assert not np.allclose(windows[3, 2:], windows[5, 2:])


def test_a_still_step_leaves_the_window_unrotated():
    track = np.concatenate([np.zeros((3, 2)), np.cumsum(np.ones((17, 2)), 0)])[None]
    windows = shifted_windows(track, 8, 12, with_history=True)
    np.testing.assert_allclose(windows[0, 2:], track[0, 2:14] - track[0, 1])  # step 0 -> 1 is 0


def test_the_tutr_shifted_bank_is_the_futures_then_the_windows():
    rng = np.random.default_rng(0)
    tracks = np.cumsum(rng.normal(0.4, 0.1, (5, 20, 2)), 1)
    futures = rng.normal(size=(5, 12, 2)).astype(np.float32)  # any target-frame futures
    bank = mode_bank_futures(futures, 3, bank="tutr-shifted", ends="raw", tracks=tracks)
    assert bank.shape == (5 * 7, 12, 2)
    np.testing.assert_allclose(bank[:5], smooth(futures, 3, "raw"))
    np.testing.assert_allclose(bank[5:], smooth(shifted_windows(tracks, 8, 12), 3, "raw"),
                               atol=1e-5)
    with pytest.raises(GcfError, match="whole track"):
        mode_bank_futures(futures, 3, bank="tutr-shifted")


def test_raw_ends_keep_the_end_points_and_padded_ends_pull_them_in():
    path = (np.arange(1, 13, dtype=np.float64) ** 2)[None, :, None] * np.array([1.0, 0.0])
    raw, padded = smooth(path, 3, "raw"), smooth(path, 3, "padded")
    assert raw[0, -1, 0] == 144.0 and raw[0, 0, 0] == 1.0  # exactly
    np.testing.assert_allclose(raw[0, 1:-1, 0], [(a * a + b * b + c * c) / 3 for a, b, c in
                                                zip(range(1, 11), range(2, 12), range(3, 13))])
    np.testing.assert_allclose(raw[:, 1:-1], padded[:, 1:-1])  # the same inside
    assert padded[0, -1, 0] == pytest.approx((121 + 144 + 144) / 3)  # 136.3: pulled inward
    assert padded[0, 0, 0] == pytest.approx((1 + 1 + 4) / 3)
    # window 7 (TUTR's zara1): 3 raw points at each end, 6 averages between
    raw7 = smooth(path, 7, "raw")
    np.testing.assert_array_equal(raw7[:, [0, 1, 2, 9, 10, 11]], path[:, [0, 1, 2, 9, 10, 11]])
    assert raw7[0, 3, 0] == pytest.approx(sum(t * t for t in range(1, 8)) / 7)
    assert smooth(path, 13, "raw")[0, -1, 0] == 144.0  # longer than the path: nothing averaged


def _scenes(n: int = 60, seed: int = 0) -> Scenes:
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-np.pi, np.pi, n)
    speed = rng.uniform(0.2, 1.5, n)
    turn = rng.normal(0, 0.05, n)
    angle = heading[:, None] + turn[:, None] * np.arange(20)
    steps = speed[:, None, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    tracks = rng.uniform(-50, 50, (n, 1, 2)) + np.cumsum(steps, 1)
    z = np.zeros
    return Scenes(tracks[:, :8], z((n, 2, 8, 2)), z((n, 2), bool), tracks[:, 8:],
                  z(n, np.int64), -np.ones((n, 2), np.int64), z(n, np.int64), z(n, np.int64),
                  np.array(["a"]))


def _config(**train):
    return with_updates(load_config("smoke", ["model.k_modes=6", "model.top_k=3"]), train=train)


def test_plain_is_kmeans_on_the_futures_alone_and_the_others_are_not():
    scenes = _scenes()
    plain = motion_modes(scenes, _config(mode_bank="plain", mode_smoothing=1))
    np.testing.assert_array_equal(plain, fit_motion_modes(normalized_futures(scenes), 6, 0))
    smoothed = motion_modes(scenes, _config(mode_bank="plain", mode_smoothing=3,
                                            mode_smoothing_ends="raw"))
    np.testing.assert_array_equal(
        smoothed, fit_motion_modes(smooth(normalized_futures(scenes), 3, "raw"), 6, 0))
    shifted = motion_modes(scenes, _config(mode_bank="tutr-shifted", mode_smoothing=1))
    stretched = motion_modes(scenes, _config(mode_bank="stretched", mode_segments=[0.5]))
    assert not np.allclose(shifted, plain) and not np.allclose(stretched, plain)


def test_the_default_keeps_each_presets_bank():
    assert TrainConfig().mode_bank == "plain"
    assert TrainConfig(mode_segments=[0.5]).mode_bank == "stretched"
    large = load_config("pedestrian-large").train
    assert (large.mode_bank, large.mode_smoothing_ends) == ("stretched", "padded")
    pedestrian = load_config("pedestrian").train  # the bank chosen since (studies/fidelity.md)
    assert (pedestrian.mode_bank, pedestrian.mode_smoothing_ends) == ("plain", "raw")
    assert load_config("eth").train.mode_bank == "plain"
    # a checkpoint saved before the keys existed reads as the bank it was trained with
    saved = from_dict({"train": {"mode_segments": [0.5, 0.75], "mode_smoothing": 3}})
    assert saved.train == with_updates(from_dict({}), train={
        "mode_segments": [0.5, 0.75], "mode_smoothing": 3, "mode_bank": "stretched",
        "mode_smoothing_ends": "padded"}).train


@pytest.mark.parametrize("overrides, message", [
    (["train.mode_bank=shifted"], "train.mode_bank='shifted' is not one of"),
    (["train.mode_bank=TUTR"], "is not one of ['plain', 'tutr-shifted', 'stretched']"),
    (["train.mode_smoothing_ends=reflect"], "train.mode_smoothing_ends='reflect' is not one of"),
    (["train.mode_bank=plain", "train.mode_segments=[0.5]"],
     "apply only to train.mode_bank='stretched'"),
])
def test_unknown_bank_values_are_refused(overrides, message):
    with pytest.raises(GcfError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_config("smoke", overrides)


def test_the_stretched_preset_needs_its_segments_cleared_for_another_bank():
    with pytest.raises(GcfError, match="set train.mode_segments=\\[\\]"):
        load_config("pedestrian-large", ["train.mode_bank=tutr-shifted"])
    shifted = load_config("pedestrian-large", ["train.mode_bank=tutr-shifted",
                                               "train.mode_segments=[]"])
    assert shifted.train.mode_bank == "tutr-shifted"


def test_the_bank_functions_refuse_unknown_values_themselves():
    futures = np.zeros((3, 12, 2))
    with pytest.raises(GcfError, match="train.mode_bank='shifted'"):
        mode_bank_futures(futures, bank="shifted")
    with pytest.raises(GcfError, match="train.mode_smoothing_ends='none'"):
        smooth(futures, 3, "none")
