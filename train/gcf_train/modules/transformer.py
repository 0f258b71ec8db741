"""Standard transformer layers: the TUTR-style Base encoder and decoder (section 3.3)."""
from __future__ import annotations

import torch
from torch import nn

from gcf_rt.contract import CROSS_STANDARD, SELF_ATTENTION
from gcf_train.layers.attention import MultiHeadAttention
from gcf_train.layers.dropout import Dropout
from gcf_train.layers.feedforward import FeedForward
from gcf_train.layers.residual import add_and_norm


class CrossAttentionDecoderLayer(nn.Module):
    """Queries attend to (masked) keys, residual + LayerNorm, then the feed-forward block.
    ``stream_dropout`` and ``query_key``: ``model.dropout_placement`` and
    ``model.decoder_query_key``."""

    def __init__(self, d_model: int, heads: int, ffn_mult: int, dropout: float,
                 stream_dropout: bool = False, query_key: str = "linear") -> None:
        super().__init__()
        self.cross = MultiHeadAttention(d_model, heads, dropout, query_key)
        self.norm = nn.LayerNorm(d_model)
        self.dropout = Dropout(dropout)
        self.ffn = FeedForward(d_model, ffn_mult, dropout, stream_dropout)
        self.stream_dropout = stream_dropout

    def forward(self, modes: torch.Tensor, neighbors: torch.Tensor,
                mask: torch.Tensor | None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """modes [B, M, d], neighbors [B, N, d], mask [B, N] -> [B, M, d], {"cross_standard"}."""
        attended, weights = self.cross(modes, neighbors, mask)
        x = add_and_norm(self.norm, self.dropout, modes, attended, self.stream_dropout)
        return self.ffn(x), {CROSS_STANDARD: weights}


class SelfAttentionEncoderLayer(CrossAttentionDecoderLayer):
    """Pairwise self-attention among the K mode tokens (the same block, keys = queries)."""

    def forward(self, tokens: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        x, maps = super().forward(tokens, tokens, None)
        return x, {SELF_ATTENTION: maps[CROSS_STANDARD]}
