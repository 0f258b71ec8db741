"""Shared pieces of the evaluation metrics (numpy; usable on torch or ONNX outputs)."""
from __future__ import annotations

import math

import numpy as np


def displacement(predictions: np.ndarray, future: np.ndarray) -> np.ndarray:
    """Per-step errors [B, k, T] of predictions [B, k, T, 2] against the truth [B, T, 2]."""
    return np.linalg.norm(predictions - future[:, None], axis=-1)


class MeanMetric:
    """A running mean of per-scene values; subclasses say what the value is.

    It keeps the values (8 bytes a scene) and sums them once, correctly rounded, so that the
    mean does not depend on how the scenes were split into batches.
    """

    def __init__(self) -> None:
        self.values: list[np.ndarray] = []

    def per_scene(self, predictions: np.ndarray, probabilities: np.ndarray,
                  future: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def update(self, predictions: np.ndarray, probabilities: np.ndarray,
               future: np.ndarray) -> None:
        values = self.per_scene(predictions, probabilities, future)
        self.values.append(values.astype(np.float64).ravel())

    def compute(self) -> float:
        if not self.values:
            return float("nan")
        values = np.concatenate(self.values)
        return math.fsum(values.tolist()) / len(values) if len(values) else float("nan")
