"""Scaled additive (Bahdanau-style) scores, shared by the MAE (eqs. 7, 9) and the HID (eq. 14)."""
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


def pairwise_additive_scores(query: torch.Tensor, key: torch.Tensor,
                             weight: torch.Tensor) -> torch.Tensor:
    """Eq. (9) for every query/key pair: ``s_kj = sum tanh(q_k + k_j) * w_k / sqrt(d_k)``.

    ``query``/``key``/``weight`` are [B, h, K, d_k]; returns [B, h, K, K]. The tanh runs over
    B*h*K*K*d_k elements, so this form costs far more than a dot product.
    """
    act = torch.tanh(query.unsqueeze(-2) + key.unsqueeze(-3))  # [B, h, K, K, d_k]
    return (act * weight.unsqueeze(-2)).sum(-1) / math.sqrt(query.shape[-1])
