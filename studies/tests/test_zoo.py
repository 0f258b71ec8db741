"""models/zoo/: the published leave-one-scene-out checkpoints are the files that zoo.json names,
each its scene's chosen point with the scene held out."""
from __future__ import annotations

import hashlib
import shlex
from pathlib import Path

import pytest

from studies import zoo

INDEX = zoo.load()


@pytest.mark.parametrize("scene", sorted(INDEX["models"]))
def test_published_checkpoint_matches_its_index_entry(scene):
    from gcf_train.checkpoint import load_checkpoint
    from gcf_train.config import load_config

    entry, path = INDEX["models"][scene], zoo.ZOO / f"{scene}.pt"
    data = path.read_bytes()
    assert (hashlib.sha256(data).hexdigest(), len(data)) == (entry["sha256"], entry["bytes"])
    config = load_checkpoint(path).config
    assert config.data.held_out_scene == scene and config.model.variant == "gcf"
    assert f"--config {scene}-edge " in entry["command"]
    # the command that trained it makes its config (the preset plus the point's switches)
    words = shlex.split(entry["command"])
    made = load_config(f"{scene}-edge", [words[i + 1] for i, w in enumerate(words) if w == "--set"],
                       variant="gcf")
    assert (config.model, config.train) == (made.model, made.train)


def test_every_scene_is_published_or_owed():
    from gcf_train.data.eth_ucy import SCENES

    assert set(INDEX["models"]).isdisjoint(INDEX["missing"])
    assert set(INDEX["models"]) | set(INDEX["missing"]) == set(SCENES)
    assert {p.stem for p in zoo.ZOO.glob("*.pt")} == set(INDEX["models"])


def finished(checkpoint: Path) -> zoo.Finished:
    return zoo.Finished(checkpoint, 3, {"gcf": {"minFDE": 0.4}, "cv": {"minFDE": 1.0}}, "c", "t")


def test_publishing_copies_keeps_what_a_fresh_clone_has_and_drops_the_unnamed(tmp_path,
                                                                               monkeypatch):
    """runs/ is not committed: a finished model whose run folder is gone keeps its zoo file; a
    file the index does not name goes."""
    monkeypatch.setattr(zoo, "ZOO", tmp_path / "zoo")
    (tmp_path / "zoo").mkdir()
    (tmp_path / "zoo" / "eth.pt").write_bytes(b"published")
    (tmp_path / "zoo" / "eth-gcf-s0.pt").write_bytes(b"an older zoo's")
    (tmp_path / "hotel.pt").write_bytes(b"fresh")
    path, index = zoo.publish({"eth": finished(tmp_path / "gone.pt"),
                               "hotel": finished(tmp_path / "hotel.pt")}, ["univ"])
    assert path == tmp_path / "zoo" / "zoo.json"
    assert index["missing"] == ["univ"]
    assert index["models"]["eth"]["sha256"] == hashlib.sha256(b"published").hexdigest()
    assert index["models"]["hotel"]["test"] == {"minFDE": 0.4}
    assert (tmp_path / "zoo" / "hotel.pt").read_bytes() == b"fresh"
    assert sorted(p.name for p in (tmp_path / "zoo").glob("*.pt")) == ["eth.pt", "hotel.pt"]
    (tmp_path / "zoo" / "eth.pt").unlink()
    with pytest.raises(SystemExit, match="eth"):
        zoo.publish({"eth": finished(tmp_path / "gone.pt")}, [])
