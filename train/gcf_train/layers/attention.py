"""Masked multi-head dot-product attention, written out so that export sees plain ops."""
from __future__ import annotations

import math

import torch
from torch import nn

from gcf_train.layers.dropout import Dropout

# Large negative score for masked keys: -inf would give NaN rows in ONNX when all keys are masked.
MASK_FILL = -1e9


def split_heads(x: torch.Tensor, heads: int) -> torch.Tensor:
    """[B, L, d] -> [B, h, L, d/h]."""
    b, length, d = x.shape
    return x.view(b, length, heads, d // heads).transpose(1, 2)


def merge_heads(x: torch.Tensor) -> torch.Tensor:
    """[B, h, L, d/h] -> [B, L, d]."""
    b, h, length, dk = x.shape
    return x.transpose(1, 2).reshape(b, length, h * dk)


def masked_softmax(scores: torch.Tensor, key_mask: torch.Tensor | None) -> torch.Tensor:
    """Softmax over the last axis; masked keys get exactly zero weight, and a row whose keys are
    all masked is all zero (finite) instead of uniform or NaN."""
    if key_mask is None:
        return torch.softmax(scores, dim=-1)
    scores = scores.masked_fill(~key_mask, MASK_FILL)
    return torch.softmax(scores, dim=-1) * key_mask.to(scores.dtype)


# How the social decoder's cross-attention projects its queries and keys
# (``model.decoder_query_key``): one Linear ("linear", every shipped model), or TUTR's two-layer
# MLP, Linear-ReLU-Linear ("mlp"). Values and the output stay one Linear either way.
QUERY_KEY_PROJECTIONS = ("linear", "mlp")


def _projection(d_model: int, form: str) -> nn.Module:
    if form == "mlp":
        return nn.Sequential(nn.Linear(d_model, d_model), nn.ReLU(), nn.Linear(d_model, d_model))
    return nn.Linear(d_model, d_model)


class MultiHeadAttention(nn.Module):
    """Scaled dot-product attention (Vaswani et al.) with an optional key mask [B, N].

    Returns the projected output [B, Lq, d] and the attention weights [B, h, Lq, N].
    """

    def __init__(self, d_model: int, heads: int, dropout: float = 0.0,
                 query_key: str = "linear") -> None:
        super().__init__()
        self.heads = heads
        self.query = _projection(d_model, query_key)
        self.key = _projection(d_model, query_key)
        self.value = nn.Linear(d_model, d_model)
        self.out = nn.Linear(d_model, d_model)
        self.dropout = Dropout(dropout)

    def forward(self, query: torch.Tensor, keys: torch.Tensor,
                key_mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        q = split_heads(self.query(query), self.heads)
        k = split_heads(self.key(keys), self.heads)
        v = split_heads(self.value(keys), self.heads)
        scores = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
        mask = None if key_mask is None else key_mask[:, None, None, :]
        weights = masked_softmax(scores, mask)
        return self.out(merge_heads(self.dropout(weights) @ v)), weights
