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
    n = scenes.target_obs.shape[0]
    # The outputs are allocated once, before the batches: small arrays kept from every batch
    # would pin glibc's heap between the batches' freed temporaries, and the heap would grow by
    # about one batch of attention maps per batch (1.4 GB over 8,813 synth validation scenes).
    trajectories = np.empty((n, top_k, model.spec.t_pred, 2), np.float32)
    probabilities = np.empty((n, top_k), np.float32)
    indices = np.empty((n, top_k), np.int64)
    for lo in range(0, n, batch_size):
        rows = slice(lo, lo + batch_size)
        inputs = (torch.from_numpy(a[rows]).to(device) for a in
                  (scenes.target_obs, scenes.neighbor_obs, scenes.neighbor_mask))
        traj, prob, index, _ = model.predict(*inputs, top_k)
        trajectories[rows], probabilities[rows], indices[rows] = (
            t.cpu().numpy() for t in (traj, prob, index))
    model.train(was_training)
    return trajectories, probabilities, indices


def constant_velocity(target_obs: np.ndarray, t_pred: int) -> np.ndarray:
    """Extrapolate the last observed step [B, T_obs, 2] -> one mode [B, 1, T_pred, 2]."""
    velocity = target_obs[:, -1] - target_obs[:, -2]
    steps = np.arange(1, t_pred + 1)[None, :, None]
    return (target_obs[:, -1:, :] + steps * velocity[:, None, :])[:, None]
