"""studies/situations.py: the per-situation terciles that pair two checkpoints' errors."""
from __future__ import annotations

import numpy as np
import pytest

from studies import situations



def test_terciles_split_scenes_evenly_and_pair_the_errors():
    values = np.arange(9.0)
    errors = {"a": np.arange(9.0), "b": np.ones(9)}
    rows = situations.tercile_table({"x": values}, errors)
    assert rows[0] == {"situation": "all", "tercile": "-", "scenes": 9, "a": 4.0, "b": 1.0}
    assert [r["scenes"] for r in rows[1:]] == [3, 3, 3]
    assert [r["a"] for r in rows[1:]] == [1.0, 4.0, 7.0]  # the same scenes for both models
    assert [r["b"] for r in rows[1:]] == [1.0, 1.0, 1.0]
    assert "+300.0 %" in situations.markdown(rows, "a", "b")  # the all row: 4 against 1


def test_tied_values_share_the_lower_tercile_and_an_empty_one_is_left_out():
    values = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0])  # five standing targets
    rows = situations.tercile_table({"speed": values}, {"m": values})
    assert [(r["tercile"], r["scenes"]) for r in rows[1:]] == [("low", 5), ("mid", 1), ("high", 3)]
    rows = situations.tercile_table({"speed": np.r_[np.zeros(7), 1.0, 2.0]}, {"m": np.ones(9)})
    assert [(r["tercile"], r["scenes"]) for r in rows[1:]] == [("low", 7), ("high", 2)]


def test_a_scene_without_neighbours_counts_as_the_farthest():
    values = np.array([-np.inf, -1.0, -2.0, -3.0, -4.0, -5.0])
    rows = situations.tercile_table({"nearest": values}, {"m": np.arange(6.0)})
    assert rows[1]["scenes"] == 3 and rows[1]["m"] == pytest.approx((0 + 4 + 5) / 3)


def test_situations_skip_padding_and_the_target_in_its_own_slots():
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
    assert found["speed at t0"][0] == 1.0
    assert found["speed change over T"][0] == pytest.approx(np.hypot(1, 3) - 1)


def test_two_checkpoints_are_compared_on_the_chosen_split(smoke_run, tmp_path,
                                                          monkeypatch):
    import json
    import sys

    out = tmp_path / "situations.json"
    monkeypatch.setattr(sys, "argv", ["situations.py", str(smoke_run / "best.pt"),
                                      str(smoke_run / "last.pt"), "--split", "test",
                                      "--json", str(out)])
    situations.main()
    table = json.loads(out.read_text())
    assert table["split"] == "test"
    columns = [k for k in table["rows"][0] if k not in ("situation", "tercile", "scenes")]
    assert [c.split("/")[-1] for c in columns] == ["best.pt)", "last.pt)"]  # one run: by file
    assert "speed at t0" in {r["situation"] for r in table["rows"]}


def test_a_checkpoint_is_not_compared_with_itself(smoke_run, monkeypatch):
    import sys

    ckpt = str(smoke_run / "best.pt")
    monkeypatch.setattr(sys, "argv", ["situations.py", ckpt, ckpt])
    with pytest.raises(SystemExit) as stop:
        situations.main()
    assert stop.value.code == 2
