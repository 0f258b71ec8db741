"""Dropout with CPU masks at a quarter of torch's cost; the same function as ``nn.Dropout``."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

_LEVELS = 1 << 16  # the masks' resolution: p is a multiple of 2^-16


def uniform_int16(shape: torch.Size) -> torch.Tensor:
    """Uniform int16 values of ``shape`` from torch's CPU generator, four per 64-bit draw."""
    numel = shape.numel()
    draws = torch.empty((numel + 3) // 4, dtype=torch.int64).random_(-2 ** 63, 2 ** 63 - 1)
    return draws.view(torch.int16)[:numel].view(shape)


class Dropout(nn.Module):
    """``nn.Dropout``: while training, zero each element with probability ``p`` and scale the
    rest by ``1 / (1 - p)``; the identity in eval mode, so an export holds no trace of it.

    On CPU, torch's Bernoulli mask costs one generator call per element, 16 % of a zara1
    training step at one thread (torch profiler). Here one 64-bit draw of the same seeded
    generator makes four 16-bit uniforms, and ``p`` is rounded to a multiple of 2^-16
    (0.1 -> 0.100006; the scale uses the rounded value, so the mean is kept exactly). Training
    steps run 1.21x faster for zara1's model, 1.04x for the synthetic one
    (``bench/dropout_cost.py``). Other devices keep torch's own dropout.
    """

    def __init__(self, p: float) -> None:
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout probability must be in [0, 1), not {p}")
        self.p = p
        dropped = round(p * _LEVELS)
        self.threshold = dropped - _LEVELS // 2  # int16 uniforms below it are dropped
        self.scale = 1.0 / (1.0 - dropped / _LEVELS)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        if x.device.type != "cpu":
            return F.dropout(x, self.p, training=True)
        keep = uniform_int16(x.shape) >= self.threshold
        return x * keep.to(x.dtype).mul_(self.scale)

    def extra_repr(self) -> str:
        return f"p={self.p}"
