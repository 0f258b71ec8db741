"""Evaluation metrics, one small class per file, each with ``update`` and ``compute``."""
from __future__ import annotations

import numpy as np

from gcf_train.metrics.brier import BrierMinFDE
from gcf_train.metrics.calibration import ClosestModeNLL, TopModeECE
from gcf_train.metrics.cvar import CVaR
from gcf_train.metrics.min_ade import MinADE
from gcf_train.metrics.min_fde import MinFDE
from gcf_train.metrics.miss_rate import MissRate


def standard_metrics() -> dict:
    """The report set of ``gcf eval`` (section 3.1.2 plus brier-minFDE)."""
    return {"minADE": MinADE(), "minFDE": MinFDE(), "MR-2": MissRate(2.0), "MR-3": MissRate(3.0),
            "CVaR-20": CVaR(0.2), "brier-minFDE": BrierMinFDE()}


def calibration_metrics() -> dict:
    """How calibrated the probabilities are, as `gcf export` reports them before and after the
    temperature: closest-mode NLL, top-mode ECE and brier-minFDE."""
    return {"NLL": ClosestModeNLL(), "ECE": TopModeECE(), "brier-minFDE": BrierMinFDE()}


def update_all(metrics: dict, predictions: np.ndarray, probabilities: np.ndarray,
               future: np.ndarray) -> None:
    """Update every metric with one batch of scenes."""
    for metric in metrics.values():
        metric.update(predictions, probabilities, future)


def results(metrics: dict) -> dict[str, float]:
    """Every metric's result over the scenes it was updated with."""
    return {name: metric.compute() for name, metric in metrics.items()}


def compute_all(metrics: dict, predictions: np.ndarray, probabilities: np.ndarray,
                future: np.ndarray) -> dict[str, float]:
    """Update every metric with one batch and return the results."""
    update_all(metrics, predictions, probabilities, future)
    return results(metrics)


__all__ = ["BrierMinFDE", "CVaR", "ClosestModeNLL", "MinADE", "MinFDE", "MissRate", "TopModeECE",
           "calibration_metrics", "compute_all", "results", "standard_metrics", "update_all"]
