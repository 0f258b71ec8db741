"""Shared pieces of the evaluation metrics (numpy; usable on torch or ONNX outputs)."""
from __future__ import annotations

import numpy as np


def displacement(predictions: np.ndarray, future: np.ndarray) -> np.ndarray:
    """Per-step errors [B, k, T] of predictions [B, k, T, 2] against the truth [B, T, 2]."""
    return np.linalg.norm(predictions - future[:, None], axis=-1)


class MeanMetric:
    """A running mean of per-scene values; subclasses say what the value is."""

    def __init__(self) -> None:
        self.total, self.count = 0.0, 0

    def per_scene(self, predictions: np.ndarray, probabilities: np.ndarray,
                  future: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def update(self, predictions: np.ndarray, probabilities: np.ndarray,
               future: np.ndarray) -> None:
        values = self.per_scene(predictions, probabilities, future)
        self.total += float(values.sum())
        self.count += int(values.shape[0])

    def compute(self) -> float:
        return self.total / self.count if self.count else float("nan")
