"""Learning-rate schedule: linear warm-up, then constant, cosine or step decay (per step)."""
from __future__ import annotations

import math

from gcf_train.config import TrainConfig


def learning_rate(train: TrainConfig, epoch: float) -> float:
    """The rate at ``epoch`` (fractional: epoch 2.5 is half-way through the third epoch).

    Cosine decays from ``lr`` after the warm-up to ``lr * lr_min_ratio`` at ``train.epochs``, so
    that a run stopped early by ``patience`` has seen the same rates up to then as a full one.
    """
    if epoch < train.warmup_epochs:
        return train.lr * max(epoch / train.warmup_epochs, 0.01)  # never a wasted zero step
    if train.lr_schedule == "constant":
        return train.lr
    if train.lr_schedule == "step":
        return train.lr * train.lr_gamma ** int(epoch // train.lr_step_epochs)
    span = max(train.epochs - train.warmup_epochs, 1e-9)
    done = min((epoch - train.warmup_epochs) / span, 1.0)
    low = train.lr * train.lr_min_ratio
    return low + (train.lr - low) * 0.5 * (1.0 + math.cos(math.pi * done))
