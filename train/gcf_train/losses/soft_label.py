"""Soft-label classification loss over the K modes (eqs. 23-24)."""
from __future__ import annotations

import torch
from torch import nn


def mode_distances(future: torch.Tensor, modes: torch.Tensor) -> torch.Tensor:
    """Euclidean distance between each flattened future [B, T, 2] and each mode [K, T, 2]: [B, K]."""
    return torch.cdist(future.reshape(future.shape[0], -1), modes.reshape(modes.shape[0], -1))


class SoftLabelCrossEntropy(nn.Module):
    """``-sum_k l_k log softmax(s)_k`` with ``l = softmax(-delta)`` (eqs. 23-24).

    Eq. (23) writes ``delta_k = ||y - m_k||`` but calls it the squared distance; ``distance``
    chooses ("norm", the formula as written, or "squared").
    """

    def __init__(self, distance: str = "norm") -> None:
        super().__init__()
        if distance not in ("norm", "squared"):
            raise ValueError(f"distance must be 'norm' or 'squared', got {distance!r}")
        self.squared = distance == "squared"

    def labels(self, distances: torch.Tensor) -> torch.Tensor:
        """The eq. (24) soft labels l [B, K] of the mode distances [B, K]."""
        return torch.softmax(-(distances ** 2 if self.squared else distances), dim=-1)

    def forward(self, scores: torch.Tensor, distances: torch.Tensor) -> torch.Tensor:
        return -(self.labels(distances) * torch.log_softmax(scores, dim=-1)).sum(-1).mean()
