"""Scaled additive (Bahdanau-style) scores, shared by the MAE (eq. 7) and the HID (eq. 14)."""
from __future__ import annotations

import math

import torch


def additive_scores(query: torch.Tensor, key: torch.Tensor,
                    weight: torch.Tensor | None = None) -> torch.Tensor:
    """Per-head score ``sum_j tanh(q + k)_j [* w_j] / sqrt(d_k)`` over the head's features.

    ``query``/``key`` are [B, h, L, d_k]. Without ``weight`` this is eqs. (7) and (14); with
    ``weight`` = the query projection it is eq. (9). Returns [B, h, L].
    """
    act = torch.tanh(query + key)
    if weight is not None:
        act = act * weight
    return act.sum(-1) / math.sqrt(query.shape[-1])
