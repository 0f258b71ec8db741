"""studies/scene_shift.py: the speed of a scene's walkers and the mode bank's reach."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from studies import scene_shift



def test_mean_speed_is_per_observed_step():
    obs = np.zeros((2, 8, 2))
    obs[0, :, 0] = np.arange(8) * 0.4  # 0.4 m a step of 0.4 s: 1 m/s
    obs[1, :, 1] = np.arange(8) * 0.2  # 0.5 m/s
    speed = scene_shift.mean_speed(SimpleNamespace(target_obs=obs), dt=0.4)
    np.testing.assert_allclose(speed, [1.0, 0.5])


def test_a_checkpoint_s_shift_covers_train_and_test(smoke_run):
    row = scene_shift.shift(smoke_run / "best.pt")
    for split in ("train", "test"):
        assert row[split]["scenes"] > 0
        assert 0.0 < row[split]["speed_median"] <= row[split]["speed_p90"]
        assert row[split]["bank_min_fde"] >= 0.0
    assert f"| {row['data']} | {row['k_modes']} |" in scene_shift.markdown([row])


def test_the_bank_reaches_a_future_that_is_one_of_its_modes(smoke_run):
    from gcf_rt.scene import normalize
    from gcf_train.checkpoint import load_checkpoint
    from gcf_train.data.sources import load_split

    checkpoint = load_checkpoint(smoke_run / "best.pt")
    scenes = load_split(checkpoint.config.data, checkpoint.spec, "val")
    futures = normalize(scenes).target_future
    reach = scene_shift.bank_reach(futures, np.concatenate([futures[:1], futures[1:2] + 5.0]))
    assert reach[0] == pytest.approx(0.0, abs=1e-5)  # its own future is in the bank
    to_first = np.hypot(*(futures[1, -1] - futures[0, -1]))
    assert reach[1] == pytest.approx(min(to_first, 5.0 * np.sqrt(2.0)), rel=1e-5)


def test_a_speed_unit_bank_stretches_to_each_walker_s_speed(smoke_run):
    from dataclasses import replace

    from gcf_train.checkpoint import load_checkpoint
    from gcf_train.config import with_updates
    from gcf_train.data.sources import load_split
    from gcf_train.modes import fit_motion_modes
    from gcf_train.train import normalized_futures

    checkpoint = load_checkpoint(smoke_run / "best.pt")
    spec = checkpoint.spec
    config = with_updates(checkpoint.config, model={"k_modes": 1, "top_k": 1},
                          train={"mode_smoothing": 1, "mode_segments": []})
    speed = np.array([1.0, 2.0])  # two walkers on one straight line, one twice as fast

    def along_x(steps: np.ndarray) -> np.ndarray:
        return np.stack([speed[:, None] * spec.dt * steps, np.zeros((2, len(steps)))], -1)

    scenes = replace(load_split(checkpoint.config.data, spec, "val").take(slice(0, 2)),
                     target_obs=along_x(np.arange(1 - spec.t_obs, 1)),
                     target_future=along_x(np.arange(1, spec.t_pred + 1)))
    futures = normalized_futures(scenes)
    bank = scene_shift.speed_unit_bank(futures, scene_shift.mean_speed(scenes, spec.dt), config)
    np.testing.assert_allclose(scene_shift.bank_reach(futures, bank, speed), 0.0, atol=1e-5)
    metres_bank = fit_motion_modes(futures, 1)  # their mean path
    half_gap = 0.5 * spec.dt * spec.t_pred  # each endpoint is this far from the mean's
    np.testing.assert_allclose(scene_shift.bank_reach(futures, metres_bank), half_gap, rtol=1e-5)
