"""General motion modes: k-means over the normalised training futures (eq. 1)."""
from __future__ import annotations

import numpy as np
from sklearn.cluster import KMeans


def fit_motion_modes(futures: np.ndarray, k: int, seed: int = 0) -> np.ndarray:
    """Cluster flattened futures [M, T_pred, 2] into k centroids, returned as [k, T_pred, 2]."""
    if futures.shape[0] < k:
        raise ValueError(f"{futures.shape[0]} training futures cannot make {k} motion modes; "
                         f"lower model.k_modes or add data")
    flat = futures.reshape(futures.shape[0], -1).astype(np.float64)
    km = KMeans(n_clusters=k, n_init=4, random_state=seed).fit(flat)
    return km.cluster_centers_.reshape(k, *futures.shape[1:]).astype(np.float32)
