"""train.ema_decay: validation and best.pt use the averaged weights, the optimizer the trained
ones, and last.pt keeps both."""
from __future__ import annotations

import pytest
import torch

from gcf_train.checkpoint import load_checkpoint
from gcf_train.config import load_config
from gcf_train.train import AVERAGE_KEY, train, weight_average
from gcf_rt.errors import GcfError


def _train(tmp_path, ema_decay: float):
    # one epoch: it is the best, so best.pt and last.pt hold the same step
    config = load_config("smoke", overrides=["train.epochs=1", "data.duration_s=40.0",
                                             f"train.ema_decay={ema_decay}"])
    out = tmp_path / f"ema-{ema_decay}"
    train(config, out, show_progress=False)
    return out


def test_best_pt_holds_the_average_and_last_pt_both(tmp_path):
    out = _train(tmp_path, 0.9)
    last = load_checkpoint(out / "last.pt")
    saved = last.raw[AVERAGE_KEY]
    assert int(saved["n_averaged"]) > 1  # updated after every step, not once per epoch
    averaged = {k.removeprefix("module."): v for k, v in saved.items() if k != "n_averaged"}
    trained = last.model.state_dict()
    assert set(averaged) == set(trained)
    weights = [k for k in trained if k != "modes"]
    assert any(not torch.equal(averaged[k], trained[k]) for k in weights)
    assert torch.equal(averaged["modes"], trained["modes"])
    best = load_checkpoint(out / "best.pt").model.state_dict()
    assert all(torch.equal(best[k], averaged[k]) for k in weights)


def test_without_a_decay_there_is_no_average(tmp_path):
    out = _train(tmp_path, 0.0)
    last = load_checkpoint(out / "last.pt")
    assert AVERAGE_KEY not in last.raw
    best = load_checkpoint(out / "best.pt").model.state_dict()
    assert all(torch.equal(v, last.model.state_dict()[k]) for k, v in best.items())


@pytest.mark.parametrize("decay", [-0.1, 1.0])
def test_a_decay_outside_0_1_is_refused(decay):
    with pytest.raises(GcfError, match="train.ema_decay"):
        load_config("smoke", overrides=[f"train.ema_decay={decay}"])


def test_the_decay_warms_up_so_the_first_weights_fade_fast():
    """The first update copies the weights; the second keeps 2/11 of the average, not 0.999:
    min(decay, (1 + n) / (10 + n)) after n updates."""
    core = torch.nn.Linear(2, 1)
    average = weight_average(load_config("smoke", overrides=["train.ema_decay=0.999"]).train,
                             core)
    with torch.no_grad():
        core.weight.fill_(1.0)
    average.update_parameters(core)
    assert torch.equal(average.module.weight, core.weight)
    with torch.no_grad():
        core.weight.fill_(12.0)
    average.update_parameters(core)
    assert torch.allclose(average.module.weight, torch.full((1, 2), 2 / 11 + 9 / 11 * 12.0))
