"""Plain arrays to `Scenes`: each target's neighbours chosen among its own candidates."""
from __future__ import annotations

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.finite import quiet_overflow, require_finite
from gcf_rt.scene import (SELECTION_PAIRS, Scenes, assemble, empty_scenes,
                          mean_distance_each, nearest_within)
from gcf_rt.spec import SceneSpec


def scenes_from_arrays(spec: SceneSpec, target_obs: np.ndarray, neighbors: np.ndarray | None = None,
                       neighbor_mask: np.ndarray | None = None) -> Scenes:
    """World-frame `Scenes` from target histories [B, T_obs, 2] and optional candidate histories
    [B, M, T_obs, 2] (other agents only) with mask [B, M]; each target's neighbours are chosen
    among its own candidates as `select_neighbors` chooses (nearest first within the radius)."""
    target_obs = np.asarray(target_obs, dtype=np.float64)
    if target_obs.ndim != 3 or target_obs.shape[1:] != (spec.t_obs, 2):
        raise GcfError(f"target histories must be [B, {spec.t_obs}, 2], got "
                       f"{list(target_obs.shape)}")
    n = target_obs.shape[0]
    if neighbors is None:
        neighbors = np.zeros((n, 0, spec.t_obs, 2))
    neighbors = np.asarray(neighbors, dtype=np.float64)
    if neighbors.ndim != 4 or neighbors.shape[0] != n or neighbors.shape[2:] != (spec.t_obs, 2):
        raise GcfError(f"neighbour histories must be [{n}, M, {spec.t_obs}, 2], got "
                       f"{list(neighbors.shape)}")
    mask = (np.ones(neighbors.shape[:2], dtype=bool) if neighbor_mask is None
            else np.asarray(neighbor_mask, dtype=bool))
    if mask.shape != neighbors.shape[:2]:
        raise GcfError(f"neighbour mask must be {list(neighbors.shape[:2])}, got "
                       f"{list(mask.shape)}")
    require_finite(target_obs, "target histories")
    require_finite(neighbors[mask], "neighbour histories")
    if n == 0:
        return empty_scenes(spec, np.array([], dtype=str))
    chosen = np.empty((n, spec.neighbor_slots), dtype=np.int64)
    dropped = np.empty(n, dtype=np.int64)
    # Every target at once (no per-target loop: batch 1 costs little more than the session run),
    # in blocks that keep the distance temporaries near SELECTION_PAIRS pairs.
    block = max(1, SELECTION_PAIRS // max(1, neighbors.shape[1]))
    with quiet_overflow():
        for lo in range(0, n, block):
            rows = slice(lo, lo + block)
            dist = mean_distance_each(target_obs[rows], neighbors[rows])
            dist[~mask[rows]] = np.inf  # a masked-out candidate is never chosen
            chosen[rows], dropped[rows] = nearest_within(dist, spec.radius, spec.neighbor_slots)
        slots, slot_mask = assemble(target_obs, neighbors, chosen, spec)
    unknown = np.full(n, -1, dtype=np.int64)
    return Scenes(target_obs, slots, slot_mask, None, unknown,
                  np.full((n, spec.n_max), -1, dtype=np.int64), unknown, dropped,
                  np.array([], dtype=str))
