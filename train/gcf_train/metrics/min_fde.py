"""minFDE over the k predicted modes (eq. 28)."""
import numpy as np

from gcf_train.metrics.base import MeanMetric, displacement


def min_fde(predictions: np.ndarray, future: np.ndarray) -> np.ndarray:
    """Per-scene minimum final displacement [B]."""
    return displacement(predictions[:, :, -1:], future[:, -1:])[..., 0].min(-1)


class MinFDE(MeanMetric):
    def per_scene(self, predictions, probabilities, future) -> np.ndarray:
        return min_fde(predictions, future)
