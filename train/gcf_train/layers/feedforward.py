"""Position-wise feed-forward block with residual and LayerNorm (post-norm, as in TUTR)."""
from __future__ import annotations

import torch
from torch import nn

from gcf_train.layers.dropout import Dropout


class FeedForward(nn.Module):
    """``LayerNorm(x + W2 relu(W1 x))`` with hidden width ``ffn_mult * d_model``."""

    def __init__(self, d_model: int, ffn_mult: int, dropout: float) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(d_model, ffn_mult * d_model), nn.ReLU(),
                                 Dropout(dropout), nn.Linear(ffn_mult * d_model, d_model))
        self.norm = nn.LayerNorm(d_model)
        self.dropout = Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(x + self.dropout(self.net(x)))
