"""Scene building: windows, neighbour selection, padding, mask (sections 2.1.1 and 2.1.4)."""
from __future__ import annotations

import numpy as np
import pytest

from gcf_rt.errors import GcfError
from gcf_rt.grid import resample
from gcf_rt.scene import build_scenes, normalize
from gcf_rt.spec import SceneSpec
from gcf_rt.tracks import table_from_arrays

SPEC = SceneSpec(n_max=4, radius=5.0)


def line_tracks(offsets: dict[str, tuple[float, float]], steps: int = 20, start: dict | None = None):
    """Agents moving along +x at 1 m/step from given offsets, sampled at the model step."""
    t, agent, xy = [], [], []
    for name, (x0, y0) in offsets.items():
        s0 = (start or {}).get(name, 0)
        for s in range(s0, steps):
            t.append(s * 0.4)
            agent.append(name)
            xy.append((x0 + s, y0))
    return resample(table_from_arrays(np.array(t), np.array(agent), np.array(xy)), 0.4)


def test_nearest_first_within_radius_with_cap_and_dropped_count():
    tracks = line_tracks({"a": (0, 0), "b": (0, 3), "c": (0, -1), "d": (0, 4.9), "e": (0, 2),
                          "far": (0, 5.0)})
    scenes = build_scenes(tracks, SPEC, steps=np.array([7]))
    row = list(scenes.agent_names[scenes.agent]).index("a")
    names = [scenes.agent_names[i] if i >= 0 else None for i in scenes.neighbor_agent[row]]
    assert names == ["a", "c", "e", "b"]  # slot 0 = target, then nearest first, cap N_max=4
    assert scenes.n_dropped[row] == 1  # "d" was inside the radius but did not fit
    assert scenes.neighbor_mask[row].all()


def test_padding_is_zero_and_masked():
    tracks = line_tracks({"a": (0, 0), "b": (0, 1)})
    scenes = build_scenes(tracks, SPEC, steps=np.array([9]))
    assert scenes.neighbor_mask.tolist() == [[True, True, False, False]] * 2
    assert np.all(scenes.neighbor_obs[:, 2:] == 0)
    norm = normalize(scenes)
    assert np.all(norm.neighbor_obs[:, 2:] == 0)


def test_target_as_neighbor_can_be_switched_off():
    spec = SceneSpec(n_max=4, radius=5.0, target_as_neighbor=False)
    tracks = line_tracks({"a": (0, 0), "b": (0, 1)})
    scenes = build_scenes(tracks, spec, steps=np.array([9]))
    assert scenes.neighbor_mask.sum(1).tolist() == [1, 1]
    assert scenes.agent_names[scenes.neighbor_agent[0, 0]] != scenes.agent_names[scenes.agent[0]]


def test_neighbours_must_be_present_over_the_whole_observation_window():
    tracks = line_tracks({"a": (0, 0), "late": (0, 1)}, start={"late": 3})
    scenes = build_scenes(tracks, SPEC, steps=np.array([9]))  # window 2..9: "late" starts at 3
    row = list(scenes.agent_names[scenes.agent]).index("a")
    assert scenes.neighbor_mask[row].sum() == 1


def test_windows_need_the_future_only_when_asked():
    tracks = line_tracks({"a": (0, 0)}, steps=20)
    assert len(build_scenes(tracks, SPEC)) == 20 - 8 + 1
    with_future = build_scenes(tracks, SPEC, require_future=True)
    assert len(with_future) == 20 - 20 + 1
    np.testing.assert_allclose(with_future.target_future[0, :, 0], np.arange(8, 20))


ETH_UCY_TEST_AGENTS = {"eth": 364, "hotel": 1197, "univ": 24334, "zara1": 2356, "zara2": 5910}


@pytest.mark.parametrize("scene", sorted(ETH_UCY_TEST_AGENTS))
def test_eth_ucy_test_counts_match_the_standard_protocol(eth_ucy_root, monkeypatch, scene):
    """Windows over consecutive unique frames, every fully observed pedestrian a target: the
    per-scene test totals quoted in SOURCE.md (and by the literature)."""
    from gcf_train.config import DataConfig
    from gcf_train.data.sources import load_split

    monkeypatch.setenv("GCF_DATA_DIR", str(eth_ucy_root))
    scenes = load_split(DataConfig(source="eth_ucy", held_out_scene=scene), SceneSpec(radius=2.0), "test")
    assert len(scenes) == ETH_UCY_TEST_AGENTS[scene]


def test_all_scenes_take_every_recording_once_and_have_no_test_split(eth_ucy_root):
    """held_out_scene="all" (the pedestrian model's data): each recording's train part once, as
    the union of the five leave-one-out folders; no test split, since nothing is held out."""
    from gcf_train.data import eth_ucy

    train = eth_ucy.split_files(eth_ucy.ALL, "train", eth_ucy_root)
    names = [p.name for p in train]
    assert len(names) == len(set(names)) == 8  # the 8 recordings of SOURCE.md
    for scene in eth_ucy.SCENES:  # every leave-one-out training file is among them
        assert {p.name for p in eth_ucy.split_files(scene, "train", eth_ucy_root)} <= set(names)
    assert len(eth_ucy.split_files(eth_ucy.ALL, "val", eth_ucy_root)) == 8
    with pytest.raises(GcfError, match="no test split"):
        eth_ucy.split_files(eth_ucy.ALL, "test", eth_ucy_root)
