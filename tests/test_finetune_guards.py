"""train.freeze and train.l2sp_weight: a warm start held near its pretrained model."""
from __future__ import annotations

import pytest
import torch

from gcf_rt.errors import GcfError
from gcf_train.checkpoint import load_checkpoint
from gcf_train.config import load_config
from gcf_train.finetune_guards import L2SP, freeze
from gcf_train.train import train


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    out = tmp_path_factory.mktemp("pretrained")
    train(load_config("smoke"), out, show_progress=False)
    return out / "best.pt"


def weights(path):
    return {n: p.detach().clone() for n, p in load_checkpoint(path).model.named_parameters()}


def test_a_frozen_module_keeps_its_pretrained_weights_and_the_rest_trains(pretrained, tmp_path):
    train(load_config("smoke", ['train.freeze=["encoder", "mode_embedding"]']),
          tmp_path / "run", init=pretrained, show_progress=False)
    before, after = weights(pretrained), weights(tmp_path / "run" / "last.pt")
    frozen = [n for n in before if n.split(".")[0] in ("encoder", "mode_embedding")]
    trained = [n for n in before if n not in frozen]
    assert frozen and all(torch.equal(before[n], after[n]) for n in frozen)
    assert any(not torch.equal(before[n], after[n]) for n in trained)


def test_l2sp_pulls_towards_the_pretrained_weights(pretrained, tmp_path):
    def drift(alpha: float) -> float:
        out = tmp_path / f"alpha-{alpha}"
        train(load_config("smoke", [f"train.l2sp_weight={alpha}", "train.lr=1e-2"]), out,
              init=pretrained, show_progress=False)
        before, after = weights(pretrained), weights(out / "last.pt")
        return sum(float(((after[n] - before[n]) ** 2).sum()) for n in before)

    assert drift(100.0) < 0.5 * drift(0.0)


def test_the_penalty_is_half_alpha_times_the_squared_distance(pretrained):
    model, anchor = load_checkpoint(pretrained).model, load_checkpoint(pretrained).model
    freeze(model, ["decoder"])
    penalty = L2SP(model, anchor, weight=4.0)
    assert penalty().item() == 0.0
    with torch.no_grad():
        next(model.encoder.parameters()).add_(0.5)
    shifted = next(model.encoder.parameters()).numel()
    assert penalty().item() == pytest.approx(0.5 * 4.0 * 0.25 * shifted)
    assert all(not w.requires_grad for w in model.decoder.parameters())
    assert len(penalty.pairs) == sum(1 for w in model.parameters() if w.requires_grad)


def test_guards_need_a_warm_start_and_known_modules(pretrained, tmp_path):
    with pytest.raises(GcfError, match="give --init"):
        train(load_config("smoke", ["train.l2sp_weight=1.0"]), tmp_path / "a",
              show_progress=False)
    with pytest.raises(GcfError, match="no module 'backbone'.*encoder"):
        train(load_config("smoke", ['train.freeze=["backbone"]']), tmp_path / "b",
              init=pretrained, show_progress=False)
    with pytest.raises(GcfError, match="train.l2sp_weight=-1.0 is out of range"):
        load_config("smoke", ["train.l2sp_weight=-1.0"])


def test_rehearsal_adds_the_pretraining_scenario_to_training_only(tmp_path):
    from gcf_train.data.sources import recordings

    own = load_config("finetune-highway", [f'data.train_files=["{tmp_path / "a.csv"}"]',
                                           f'data.val_files=["{tmp_path / "b.csv"}"]',
                                           "data.rehearsal_seeds=[1, 3]"]).data
    names, _ = recordings(own, "train")
    assert names[0] == str(tmp_path / "a.csv") and len(names) == 3
    assert [n.split(":")[:4] for n in names[1:]] == [["synth", "mixed", "1", "300.0"],
                                                    ["synth", "mixed", "3", "300.0"]]
    assert recordings(own, "val")[0] == [str(tmp_path / "b.csv")]
    leaky = load_config("highway", ["data.rehearsal_seeds=[201]"]).data  # a test seed
    with pytest.raises(GcfError, match=r"rehearsal_seeds \[201\] are validation or test seeds"):
        recordings(leaky, "train")
