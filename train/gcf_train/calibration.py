"""Temperature scaling of the top-k probabilities (Guo et al., 2017), fitted after training.

The graph's probabilities are p = softmax(s / T) over the kept eq. (20) scores s (section
2.4.1). One scalar T > 0 is fitted on validation scenes by minimising the mean negative
log-likelihood of the closest kept mode; it leaves the ranking, and so minADE/minFDE, unchanged.
"""
from __future__ import annotations

import math

import numpy as np

from gcf_rt.errors import GcfError
from gcf_train.metrics.calibration import TINY

# The search interval of T: wide enough for any trained model, narrow enough to stay finite.
T_MIN, T_MAX = 0.05, 20.0
# Golden-section steps on log T: the bracket shrinks by 0.618 a step, to ~1e-8 of log(400).
STEPS = 40
_GOLDEN = (math.sqrt(5) - 1) / 2


def scores_from_probabilities(probabilities: np.ndarray) -> np.ndarray:
    """The kept scores [B, k], up to a per-scene constant, from probabilities at T = 1: softmax
    is shift-invariant, so log p serves as the scores (a probability that underflowed to 0 is
    floored, which keeps its score far below the others)."""
    return np.log(np.maximum(probabilities.astype(np.float64), TINY))


def tempered_probabilities(scores: np.ndarray, temperature: float) -> np.ndarray:
    """softmax(scores / T) along the last axis, in float64."""
    z = scores / temperature
    z = np.exp(z - z.max(-1, keepdims=True))
    return z / z.sum(-1, keepdims=True)


def nll(scores: np.ndarray, target: np.ndarray, temperature: float) -> float:
    """Mean -log softmax(scores / T)[target] over the scenes."""
    z = scores / temperature
    top = z.max(-1)
    log_norm = top + np.log(np.exp(z - top[:, None]).sum(-1))
    return float(np.mean(log_norm - z[np.arange(len(target)), target]))


def fit_temperature(scores: np.ndarray, target: np.ndarray) -> float:
    """The T in [T_MIN, T_MAX] that minimises ``nll``: golden-section search on log T, exact
    enough because the NLL is convex in 1/T (a log-sum-exp of lines in 1/T minus a line), hence
    unimodal in log T."""
    if not len(target):
        raise GcfError("no validation scenes to fit the temperature on")
    lo, hi = math.log(T_MIN), math.log(T_MAX)
    a, b = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    fa, fb = nll(scores, target, math.exp(a)), nll(scores, target, math.exp(b))
    for _ in range(STEPS):
        if fa <= fb:
            hi, b, fb = b, a, fa
            a = hi - _GOLDEN * (hi - lo)
            fa = nll(scores, target, math.exp(a))
        else:
            lo, a, fa = a, b, fb
            b = lo + _GOLDEN * (hi - lo)
            fb = nll(scores, target, math.exp(b))
    return math.exp((lo + hi) / 2)
