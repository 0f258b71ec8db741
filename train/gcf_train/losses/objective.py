"""The training objective of eq. (26): weighted regression (eq. 25) plus classification."""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from gcf_train.config import LossConfig
from gcf_train.losses.soft_label import SoftLabelCrossEntropy


class GcfObjective(nn.Module):
    """``lambda_reg SmoothL1(y_hat, y) + lambda_cls L_cls``; returns the total and its parts."""

    def __init__(self, config: LossConfig) -> None:
        super().__init__()
        self.config = config
        self.classification = SoftLabelCrossEntropy(config.soft_label_distance)

    def forward(self, trajectory: torch.Tensor, scores: torch.Tensor, future: torch.Tensor,
                distances: torch.Tensor) -> dict[str, torch.Tensor]:
        reg = F.smooth_l1_loss(trajectory, future, beta=self.config.smooth_l1_beta)
        cls = self.classification(scores, distances)
        total = self.config.reg_weight * reg + self.config.cls_weight * cls
        return {"loss": total, "reg": reg, "cls": cls}
