"""models/zoo/: the published leave-one-scene-out checkpoints are the files that zoo.json names."""
from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import pytest

from studies import accuracy_results

ZOO = Path(__file__).resolve().parents[2] / "models" / "zoo"
INDEX = json.loads((ZOO / "zoo.json").read_text())


@pytest.mark.parametrize("name", sorted(INDEX["models"]))
def test_published_checkpoint_matches_its_index_entry(name):
    from gcf_train.checkpoint import load_checkpoint

    entry, path = INDEX["models"][name], ZOO / f"{name}.pt"
    data = path.read_bytes()
    assert (hashlib.sha256(data).hexdigest(), len(data)) == (entry["sha256"], entry["bytes"])
    ckpt = load_checkpoint(path)
    scene = name.split("-")[0]
    assert ckpt.config.data.held_out_scene == scene and ckpt.config.model.variant == "gcf"
    # the preset by name, or (records before presets shipped with the package) by its old path
    assert re.search(rf"--config (configs/)?{scene}(\.toml)? ", entry["command"])


def test_every_scene_is_published_or_owed():
    from gcf_train.data.eth_ucy import SCENES

    assert set(INDEX["models"]).isdisjoint(INDEX["missing"])
    assert set(INDEX["models"]) | set(INDEX["missing"]) == {f"{s}-gcf-s0" for s in SCENES}
    assert {p.stem for p in ZOO.glob("*.pt")} == set(INDEX["models"])


def test_publishing_on_a_fresh_clone_keeps_what_is_published(tmp_path, monkeypatch):
    """runs/ is not committed: a finished record whose run folder is gone keeps its zoo file."""
    monkeypatch.setattr(accuracy_results, "PER_RUN", tmp_path / "records")
    monkeypatch.setattr(accuracy_results, "ZOO", tmp_path / "zoo")
    record = {"variant": "gcf", "best_epoch": 3, "command": "c",
              "test": {"gcf": {"minFDE": 0.4}, "cv": {"minFDE": 1.0}}}
    for name in ("eth-gcf-s0", "hotel-gcf-s0"):
        accuracy_results.write_run(name, record)
    (tmp_path / "zoo").mkdir()
    (tmp_path / "zoo" / "eth-gcf-s0.pt").write_bytes(b"published")
    (tmp_path / "runs" / "hotel-gcf-s0").mkdir(parents=True)
    (tmp_path / "runs" / "hotel-gcf-s0" / "best.pt").write_bytes(b"fresh")
    _, index = accuracy_results.publish_zoo(lambda name: tmp_path / "runs" / name,
                                            ["eth-gcf-s0", "hotel-gcf-s0", "univ-gcf-s0"])
    assert index["missing"] == ["univ-gcf-s0"]
    assert index["models"]["eth-gcf-s0"]["sha256"] == hashlib.sha256(b"published").hexdigest()
    assert (tmp_path / "zoo" / "hotel-gcf-s0.pt").read_bytes() == b"fresh"
    (tmp_path / "zoo" / "eth-gcf-s0.pt").unlink()
    with pytest.raises(SystemExit, match="eth-gcf-s0"):
        accuracy_results.publish_zoo(lambda name: tmp_path / "runs" / name, ["eth-gcf-s0"])
