"""CVaR: mean minFDE of the worst share of scenes (eq. 30; 20 % by default)."""
import numpy as np

from gcf_train.metrics.min_fde import min_fde


class CVaR:
    """Keeps every scene's minFDE, since the tail is only known at the end."""

    def __init__(self, tail: float = 0.2) -> None:
        self.tail = tail
        self.values: list[np.ndarray] = []

    def update(self, predictions: np.ndarray, probabilities: np.ndarray,
               future: np.ndarray) -> None:
        self.values.append(min_fde(predictions, future))

    def compute(self) -> float:
        if not self.values:
            return float("nan")
        values = np.concatenate(self.values)
        var = np.quantile(values, 1.0 - self.tail)
        return float(values[values >= var].mean())
