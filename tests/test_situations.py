"""bench/situations.py: the per-situation terciles that pair two checkpoints' errors."""
from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def situations(bench_module):
    return bench_module("situations")


def test_terciles_split_scenes_evenly_and_pair_the_errors(situations):
    values = np.arange(9.0)
    errors = {"a": np.arange(9.0), "b": np.ones(9)}
    rows = situations.tercile_table({"x": values}, errors)
    assert rows[0] == {"situation": "all", "tercile": "-", "scenes": 9, "a": 4.0, "b": 1.0}
    assert [r["scenes"] for r in rows[1:]] == [3, 3, 3]
    assert [r["a"] for r in rows[1:]] == [1.0, 4.0, 7.0]  # the same scenes for both models
    assert [r["b"] for r in rows[1:]] == [1.0, 1.0, 1.0]
    assert "+300.0 %" in situations.markdown(rows, "a", "b")  # the all row: 4 against 1


def test_a_scene_without_neighbours_counts_as_the_farthest(situations):
    values = np.array([-np.inf, -1.0, -2.0, -3.0, -4.0, -5.0])
    rows = situations.tercile_table({"nearest": values}, {"m": np.arange(6.0)})
    assert rows[1]["scenes"] == 3 and rows[1]["m"] == pytest.approx((0 + 4 + 5) / 3)


def test_situations_skip_padding_and_the_target_in_its_own_slots(situations):
    from gcf_rt.scene import NormalizedScenes

    obs = np.zeros((1, 3, 2), np.float32)
    obs[0, :, 0] = [2.0, 1.0, 0.0]  # moving towards -x at 1 m per step
    future = np.array([[[-1.0, 0.0], [-2.0, 3.0]]], np.float32)
    neighbors = np.zeros((1, 3, 3, 2), np.float32)
    neighbors[0, 1, -1] = [0.0, 4.0]  # 4 m away at t0; slot 0 is the target, slot 2 padding
    mask = np.array([[True, True, False]])
    found = situations.situations(NormalizedScenes(obs, neighbors, mask, future, None))
    assert found["lateral offset at T"][0] == 3.0
    assert found["neighbours"][0] == 1.0
    assert found["nearness of the nearest neighbour"][0] == -4.0
    assert found["speed change over T"][0] == pytest.approx(np.hypot(1, 3) - 1)
