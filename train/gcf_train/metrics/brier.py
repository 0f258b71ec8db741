"""brier-minFDE (Argoverse 2): minFDE plus (1 - p)^2 of the mode that achieves it."""
import numpy as np

from gcf_train.metrics.base import MeanMetric, displacement


class BrierMinFDE(MeanMetric):
    def per_scene(self, predictions, probabilities, future) -> np.ndarray:
        final = displacement(predictions[:, :, -1:], future[:, -1:])[..., 0]
        best = final.argmin(-1)
        rows = np.arange(final.shape[0])
        return final[rows, best] + (1.0 - probabilities[rows, best]) ** 2
