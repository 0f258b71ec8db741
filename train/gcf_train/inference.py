"""Batched torch inference on normalised scenes, and the constant-velocity baseline."""
from __future__ import annotations

import numpy as np
import torch

from gcf_rt.scene import NormalizedScenes
from gcf_train.model import GContextFormer


# Scenes per forward pass. Float results depend slightly on the batch a scene is in, so callers
# that split a set into chunks keep them whole multiples of this to get bitwise the same outputs.
INFERENCE_BATCH = 128


@torch.inference_mode()
def predict_normalized(model: GContextFormer, scenes: NormalizedScenes, top_k: int,
                       batch_size: int = INFERENCE_BATCH) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trajectories [B, k, T, 2] (target frame), probabilities [B, k], mode indices [B, k]."""
    was_training = model.training
    model.eval()
    device = model.modes.device
    outs = []
    for lo in range(0, scenes.target_obs.shape[0], batch_size):
        hi = lo + batch_size
        inputs = (torch.from_numpy(a[lo:hi]).to(device) for a in
                  (scenes.target_obs, scenes.neighbor_obs, scenes.neighbor_mask))
        traj, prob, index, _ = model.predict(*inputs, top_k)
        outs.append((traj.cpu().numpy(), prob.cpu().numpy(), index.cpu().numpy()))
    model.train(was_training)
    if not outs:
        t = model.spec.t_pred
        return np.zeros((0, top_k, t, 2), np.float32), np.zeros((0, top_k), np.float32), \
            np.zeros((0, top_k), np.int64)
    return tuple(np.concatenate(parts) for parts in zip(*outs))


def constant_velocity(target_obs: np.ndarray, t_pred: int) -> np.ndarray:
    """Extrapolate the last observed step [B, T_obs, 2] -> one mode [B, 1, T_pred, 2]."""
    velocity = target_obs[:, -1] - target_obs[:, -2]
    steps = np.arange(1, t_pred + 1)[None, :, None]
    return (target_obs[:, -1:, :] + steps * velocity[:, None, :])[:, None]
