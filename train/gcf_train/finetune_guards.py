"""What keeps a warm start (``--init``) near its pretrained model while it fine-tunes on a small
set, which may come from elsewhere than where the model will run: ``train.freeze`` (modules held
at their pretrained weights) and ``train.l2sp_weight`` (L2-SP, Li et al., ICML 2018: the loss
gains alpha/2 * sum (w - w0)^2 over the weights that train, w0 the pretrained ones)."""
from __future__ import annotations

from pathlib import Path

import torch

from gcf_rt.errors import GcfError
from gcf_train.checkpoint import load_checkpoint
from gcf_train.config import TrainConfig
from gcf_train.model import GContextFormer


class L2SP:
    """alpha/2 * sum (w - w0)^2 over the trainable weights, w0 the pretrained model's."""

    def __init__(self, model: GContextFormer, pretrained: GContextFormer, weight: float) -> None:
        anchors = dict(pretrained.named_parameters())
        self.weight = weight
        self.pairs = [(w, anchors[name].detach().to(w.device).clone())
                      for name, w in model.named_parameters() if w.requires_grad]

    def __call__(self) -> torch.Tensor:
        return 0.5 * self.weight * sum(((w - w0) ** 2).sum() for w, w0 in self.pairs)


def freeze(model: GContextFormer, names: list[str]) -> None:
    """Hold the named top-level modules at their current weights (refusing an unknown name)."""
    modules = {n: m for n, m in model.named_children() if next(m.parameters(), None) is not None}
    for name in names:
        if name not in modules:
            raise GcfError(f"train.freeze: the model has no module {name!r} (it has "
                           f"{', '.join(modules)})")
        modules[name].requires_grad_(False)


def apply(train: TrainConfig, model: GContextFormer, init: Path | None) -> L2SP | None:
    """Freeze what ``train.freeze`` names and return the L2-SP penalty (None without one). Both
    need the pretrained model, so both need ``--init`` (again on ``--resume``, for L2-SP)."""
    if (train.freeze or train.l2sp_weight) and init is None:
        raise GcfError("train.freeze and train.l2sp_weight guard a warm start: give --init "
                       "(the pretrained checkpoint, also when resuming)", field="init")
    freeze(model, train.freeze)
    if not train.l2sp_weight:
        return None
    return L2SP(model, load_checkpoint(init).model, train.l2sp_weight)
