"""How well the probabilities are calibrated: NLL of the closest mode and top-mode ECE.

A model's probabilities are over the k modes it outputs, so "the right mode" is the closest of
those k to the ground truth: smallest final displacement, ties broken by the smaller average
displacement (when the closest of all K modes was not kept, it is the closest kept one).
"""
from __future__ import annotations

import numpy as np

from gcf_train.metrics.base import MeanMetric, displacement

# Guo et al. (2017), "On Calibration of Modern Neural Networks": 15 equal-width bins.
ECE_BINS = 15
# A probability is floored here before its log, so that a mode given 0 costs a finite NLL.
TINY = float(np.finfo(np.float32).tiny)


def closest_mode(predictions: np.ndarray, future: np.ndarray) -> np.ndarray:
    """Per scene [B], the index among the k predictions [B, k, T, 2] closest to the truth
    [B, T, 2]: the smallest FDE, then the smallest ADE."""
    errors = displacement(predictions, future)  # [B, k, T]
    # lexsort sorts by its last key first: FDE, then ADE; the first of the order is the closest.
    order = np.lexsort((errors.mean(-1), errors[..., -1]), axis=-1)
    return order[:, 0]


class ClosestModeNLL(MeanMetric):
    """Negative log-likelihood of the closest mode, -log p(closest), in nats."""

    def per_scene(self, predictions, probabilities, future) -> np.ndarray:
        best = closest_mode(predictions, future)
        chosen = probabilities[np.arange(len(best)), best]
        return -np.log(np.maximum(chosen.astype(np.float64), TINY))


class TopModeECE:
    """Expected calibration error of the top mode (Guo et al., 2017), as trajectory papers use it
    for the most likely hypothesis: its probability is the confidence, and it is correct when it
    is the closest of the k modes. Scenes fall into equal-width bins ((i-1)/M, i/M] of confidence
    (0 into the first); ECE = sum over bins of (n_bin / n) |accuracy - mean confidence|.
    """

    def __init__(self, bins: int = ECE_BINS) -> None:
        self.bins = bins
        self.confidence: list[np.ndarray] = []
        self.correct: list[np.ndarray] = []

    def update(self, predictions: np.ndarray, probabilities: np.ndarray,
               future: np.ndarray) -> None:
        top = probabilities.argmax(-1)
        self.confidence.append(probabilities[np.arange(len(top)), top].astype(np.float64))
        self.correct.append(top == closest_mode(predictions, future))

    def table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per bin: the scene count, the mean confidence and the accuracy (NaN where empty) -
        what a reliability diagram draws."""
        confidence = np.concatenate(self.confidence) if self.confidence else np.zeros(0)
        correct = np.concatenate(self.correct) if self.correct else np.zeros(0, bool)
        which = np.clip(np.ceil(confidence * self.bins).astype(int) - 1, 0, self.bins - 1)
        count = np.bincount(which, minlength=self.bins)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_confidence = np.bincount(which, confidence, self.bins) / count
            accuracy = np.bincount(which, correct.astype(np.float64), self.bins) / count
        return count, mean_confidence, accuracy

    def compute(self) -> float:
        count, mean_confidence, accuracy = self.table()
        if not count.sum():
            return float("nan")
        gaps = np.abs(accuracy - mean_confidence)[count > 0]
        return float((count[count > 0] * gaps).sum() / count.sum())
