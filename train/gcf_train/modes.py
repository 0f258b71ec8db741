"""General motion modes: k-means over the normalised training futures (eq. 1).

The bank options follow TUTR's recipe for walkers: smoothing removes annotation jitter, and
stretched sub-segments add the slow and stopping modes that raw futures under-represent.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from sklearn.cluster import KMeans

from gcf_rt.errors import GcfError


def smooth(futures: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over time [M, T, 2], the ends padded by repeating the end points
    (the path keeps its length and its last point stays near the true one)."""
    if window == 1:
        return futures
    half = window // 2
    padded = np.concatenate([np.repeat(futures[:, :1], half, 1), futures,
                             np.repeat(futures[:, -1:], half, 1)], axis=1)
    cumulative = np.cumsum(np.pad(padded, ((0, 0), (1, 0), (0, 0))), axis=1)
    return (cumulative[:, window:] - cumulative[:, :-window]) / window


def stretched_prefix(futures: np.ndarray, fraction: float) -> np.ndarray:
    """The first ``fraction`` of each future [M, T, 2] resampled over all T steps: the same path
    at ``fraction`` of the speed. Step t of the result is the future at t * fraction, with the
    target's last observed point (the origin) before step 1."""
    t = futures.shape[1]
    path = np.concatenate([np.zeros_like(futures[:, :1]), futures], axis=1)  # times 0..T
    when = np.arange(1, t + 1) * fraction
    lo = np.floor(when).astype(int)
    w = (when - lo)[None, :, None]
    hi = np.minimum(lo + 1, t)
    return path[:, lo] * (1 - w) + path[:, hi] * w


def mode_bank_futures(futures: np.ndarray, smoothing: int = 1,
                      segments: Sequence[float] = ()) -> np.ndarray:
    """What k-means clusters: the smoothed futures, then each stretched prefix of them."""
    smoothed = smooth(futures, smoothing)
    return np.concatenate([smoothed, *(stretched_prefix(smoothed, f) for f in segments)])


def fit_motion_modes(futures: np.ndarray, k: int, seed: int = 0) -> np.ndarray:
    """Cluster flattened futures [M, T_pred, 2] into k centroids, returned as [k, T_pred, 2]."""
    if futures.shape[0] < k:
        raise GcfError(f"{futures.shape[0]} training futures cannot make {k} motion modes; "
                       f"lower model.k_modes or add data")
    flat = futures.reshape(futures.shape[0], -1).astype(np.float64)
    km = KMeans(n_clusters=k, n_init=4, random_state=seed).fit(flat)
    return km.cluster_centers_.reshape(k, *futures.shape[1:]).astype(np.float32)
