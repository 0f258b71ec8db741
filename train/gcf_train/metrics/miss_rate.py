"""Miss rate: share of scenes whose minFDE exceeds a threshold in metres (eq. 29)."""
import numpy as np

from gcf_train.metrics.base import MeanMetric
from gcf_train.metrics.min_fde import min_fde


class MissRate(MeanMetric):
    def __init__(self, threshold: float) -> None:
        super().__init__()
        self.threshold = threshold

    def per_scene(self, predictions, probabilities, future) -> np.ndarray:
        return (min_fde(predictions, future) > self.threshold).astype(np.float64)
