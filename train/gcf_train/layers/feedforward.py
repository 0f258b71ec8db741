"""Position-wise feed-forward block with residual and LayerNorm (post-norm, as in TUTR)."""
from __future__ import annotations

import torch
from torch import nn

from gcf_train.layers.dropout import Dropout
from gcf_train.layers.residual import add_and_norm


class FeedForward(nn.Module):
    """``LayerNorm(x + W2 relu(W1 x))`` with hidden width ``ffn_mult * d_model``; with
    ``stream_dropout`` (TUTR's placement) no dropout on the hidden layer, and the dropout after
    the norm."""

    def __init__(self, d_model: int, ffn_mult: int, dropout: float,
                 stream_dropout: bool = False) -> None:
        super().__init__()
        hidden_dropout = nn.Identity() if stream_dropout else Dropout(dropout)  # keeps net.3
        self.net = nn.Sequential(nn.Linear(d_model, ffn_mult * d_model), nn.ReLU(),
                                 hidden_dropout, nn.Linear(ffn_mult * d_model, d_model))
        self.norm = nn.LayerNorm(d_model)
        self.dropout = Dropout(dropout)
        self.stream_dropout = stream_dropout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return add_and_norm(self.norm, self.dropout, x, self.net(x), self.stream_dropout)
