"""Knowledge distillation beside the objective of eq. (26), a cost switch beyond the paper.

A teacher sees the same (augmented) scenes as the student. The student learns:
- the teacher's mode probabilities: ``tau^2 KL(softmax(t / tau) || softmax(s / tau))`` over all K
  modes, which says how plausible every mode is, where the soft label of eq. (24) only says how
  close each is to the one observed future;
- the teacher's trajectory of the training mode: SmoothL1 from the student's decoded trajectory
  to the teacher's, a target without the noise of the one observed future.
"""
from __future__ import annotations

from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

from gcf_rt.errors import GcfError
from gcf_train.config import DistillConfig, RunConfig
from gcf_train.model import GContextFormer


class DistillationLoss(nn.Module):
    """The teacher's terms of one batch: returns ``distill`` (weighted sum), ``kd_cls``, ``kd_reg``."""

    def __init__(self, teacher: GContextFormer, config: DistillConfig, smooth_l1_beta: float
                 ) -> None:
        super().__init__()
        self.teacher = teacher.eval().requires_grad_(False)
        self.config, self.beta = config, smooth_l1_beta

    def forward(self, trajectory: torch.Tensor, scores: torch.Tensor, target_obs: torch.Tensor,
                neighbor_obs: torch.Tensor, neighbor_mask: torch.Tensor,
                mode_index: torch.Tensor) -> dict[str, torch.Tensor]:
        with torch.no_grad():
            teacher_trajectory, teacher_scores = self.teacher(target_obs, neighbor_obs,
                                                              neighbor_mask, mode_index)
        tau = self.config.temperature
        cls = F.kl_div(F.log_softmax(scores / tau, dim=-1),
                       F.log_softmax(teacher_scores.float() / tau, dim=-1),
                       reduction="batchmean", log_target=True) * tau ** 2
        reg = F.smooth_l1_loss(trajectory, teacher_trajectory.float(), beta=self.beta)
        total = self.config.cls_weight * cls + self.config.reg_weight * reg
        return {"distill": total, "kd_cls": cls, "kd_reg": reg}


def load_teacher(config: RunConfig, path: Path, device: torch.device) -> GContextFormer:
    """The teacher of ``distill.teacher`` (resolved to ``path``); refuses one that cannot teach
    this run's student, naming the field."""
    from gcf_train.checkpoint import load_checkpoint

    source = load_checkpoint(path)
    pairs = [("model.k_modes", source.config.model.k_modes, config.model.k_modes),
             ("scene.t_obs", source.spec.t_obs, config.scene.t_obs),
             ("scene.t_pred", source.spec.t_pred, config.scene.t_pred),
             ("scene.dt", source.spec.dt, config.scene.dt)]
    for key, theirs, ours in pairs:
        if theirs != ours:
            raise GcfError(f"distill.teacher has {key}={theirs!r}, this run {ours!r}: a teacher "
                           "must predict the same horizon over the same modes", path=str(path))
    return source.model.to(device)


def distiller_for(config: RunConfig, device: torch.device) -> DistillationLoss | None:
    """The teacher's terms of a run whose ``distill.teacher`` is set (a checkpoint, or a shipped
    model's name), on ``device``; None for a run that does not distil."""
    if not config.distill.teacher:
        return None
    from gcf_train.shipped import resolve_checkpoint

    teacher = load_teacher(config, resolve_checkpoint(config.distill.teacher), device)
    return DistillationLoss(teacher, config.distill, config.loss.smooth_l1_beta)
