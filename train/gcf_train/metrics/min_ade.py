"""minADE over the k predicted modes (eq. 27)."""
import numpy as np

from gcf_train.metrics.base import MeanMetric, displacement


class MinADE(MeanMetric):
    def per_scene(self, predictions, probabilities, future) -> np.ndarray:
        return displacement(predictions, future).mean(-1).min(-1)
