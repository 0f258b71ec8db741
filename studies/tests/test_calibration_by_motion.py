"""studies/calibration_by_motion.py: top-mode calibration of standing and moving targets apart."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from studies import calibration_by_motion as calibration_by_motion_module


@pytest.fixture
def by_motion():
    return calibration_by_motion_module


def test_targets_split_by_the_speed_of_their_last_step(by_motion):
    obs = np.zeros((3, 8, 2))
    obs[0, -1] = [0.04, 0.0]  # 0.1 m/s at dt 0.4: standing
    obs[1, -1] = [0.0, 0.4]  # 1 m/s
    obs[2, :, 0] = np.arange(8) * 0.5  # walking along x, 1.25 m/s
    groups = by_motion.motion_groups(SimpleNamespace(target_obs=obs), dt=0.4)
    standing = next(mask for name, mask in groups.items() if name.startswith("standing"))
    assert standing.tolist() == [True, False, False]
    assert groups["moving"].tolist() == [False, True, True]
    assert groups["all"].all()


def test_each_group_gets_its_own_accuracy_confidence_and_ece(by_motion):
    future = np.zeros((4, 12, 2))
    predictions = np.stack([future, future + 1.0], axis=1)  # mode 0 is always the closest
    p = np.array([[0.9, 0.1], [0.9, 0.1], [0.3, 0.7], [0.3, 0.7]])
    groups = {"right": np.array([1, 1, 0, 0], bool), "wrong": np.array([0, 0, 1, 1], bool),
              "nobody": np.zeros(4, bool)}
    peak = np.array([0.2, 0.4, 0.3, 0.3])
    rows = {r["group"]: r for r in by_motion.group_rows(groups, predictions, future, {"T": p},
                                                        peak)}
    assert set(rows) == {"right", "wrong"}  # an empty group has no row
    assert rows["right"]["top_is_closest"] == 1.0 and rows["wrong"]["top_is_closest"] == 0.0
    assert rows["right"]["T"]["confidence"] == pytest.approx(0.9)
    assert rows["right"]["T"]["ECE"] == pytest.approx(0.1)  # confident 0.9, right every time
    assert rows["wrong"]["T"]["ECE"] == pytest.approx(0.7)  # confident 0.7, never right
    assert rows["wrong"]["share"] == 0.5
    table = by_motion.markdown(list(rows.values()))
    assert rows["right"]["soft_label_peak"] == pytest.approx(0.3)
    assert "| right | 2 | 50% | 1.000 | 0.300 | 0.900 | 0.100 |" in table


def test_a_checkpoint_is_diagnosed_at_t1_and_its_fitted_temperature(by_motion, smoke_run):
    found = by_motion.diagnose(smoke_run / "best.pt", "val")
    every = found["rows"][0]
    assert every["group"] == "all" and every["share"] == 1.0
    assert sum(r["scenes"] for r in found["rows"][1:]) == every["scenes"]
    labels = [key for key in every if isinstance(every[key], dict)]
    assert labels == ["T = 1", f"fitted T = {found['temperature']:.3g}", "T per group"]
    assert all(0.0 <= every[t]["ECE"] <= 1.0 for t in labels)
    assert len(found["temperature_per_group"]) == 2  # standing and moving
    assert 0.0 < every["soft_label_peak"] <= 1.0


def test_each_group_s_temperature_is_fitted_on_its_own_scenes(by_motion):
    from gcf_train.calibration import fit_temperature

    rng = np.random.default_rng(0)
    scores = rng.normal(size=(40, 5))
    closest = scores.argmax(-1)  # the top mode is always right: a sharp T fits
    closest[20:] = rng.integers(0, 5, 20)  # right by chance only: a flat T fits
    sharp, flat = np.arange(40) < 20, np.arange(40) >= 20
    groups = {"all": np.ones(40, bool), "sharp": sharp, "flat": flat, "nobody": np.zeros(40, bool)}
    fits = by_motion.group_temperatures(scores, closest, groups, fallback=1.5)
    assert fits["sharp"] == pytest.approx(fit_temperature(scores[sharp], closest[sharp]))
    assert fits["flat"] == pytest.approx(fit_temperature(scores[flat], closest[flat]))
    assert fits["sharp"] < fits["flat"]
    assert fits["nobody"] == 1.5 and "all" not in fits
