"""Scene building: windows, neighbour selection, padding and mask (paper sections 2.1.1, 2.1.4),
from a resampled track table (`build_scenes`) or from plain arrays (`scenes_from_arrays`), and the
finiteness checks that name the scene a bad value belongs to.

All arrays here are world-frame float64; `NormalizedScenes` is what a model consumes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.grid import GridTracks, grid_times, scene_steps
from gcf_rt.normalize import TargetFrame
from gcf_rt.spec import SceneSpec

# Target-candidate pairs per block of neighbour selection (about 25 MB of float64 temporaries
# at T_obs 8): memory is bounded by this and N_max, not by the square of the crowd.
SELECTION_PAIRS = 1 << 16


@dataclass(frozen=True)
class Scenes:
    """A batch of B scenes, world frame, metres.

    ``target_obs`` [B, T_obs, 2]; ``neighbor_obs`` [B, N_max, T_obs, 2] with zeros in padded slots;
    ``neighbor_mask`` [B, N_max], true for a real neighbour; ``target_future`` [B, T_pred, 2] or
    None; ``agent`` [B] and ``neighbor_agent`` [B, N_max] (-1 when padded) index ``agent_names``;
    ``step`` [B] is the grid step of the last observation (t0 = time_origin + step * dt, the
    grid's `grid_times`); ``n_dropped`` [B] counts neighbours inside the radius that did not fit
    in N_max.
    """

    target_obs: np.ndarray
    neighbor_obs: np.ndarray
    neighbor_mask: np.ndarray
    target_future: np.ndarray | None
    agent: np.ndarray
    neighbor_agent: np.ndarray
    step: np.ndarray
    n_dropped: np.ndarray
    agent_names: np.ndarray
    time_origin: float = 0.0

    def __len__(self) -> int:
        return int(self.target_obs.shape[0])

    def take(self, index: np.ndarray | slice) -> Scenes:
        fut = None if self.target_future is None else self.target_future[index]
        return Scenes(self.target_obs[index], self.neighbor_obs[index], self.neighbor_mask[index],
                      fut, self.agent[index], self.neighbor_agent[index], self.step[index],
                      self.n_dropped[index], self.agent_names, self.time_origin)

    @staticmethod
    def concat(parts: list[Scenes], spec: SceneSpec, agent_names: np.ndarray) -> Scenes:
        if not parts:
            return empty_scenes(spec, agent_names)
        fut = None if parts[0].target_future is None else np.concatenate(
            [p.target_future for p in parts])
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
        return Scenes(cat("target_obs"), cat("neighbor_obs"), cat("neighbor_mask"), fut,
                      cat("agent"), cat("neighbor_agent"), cat("step"), cat("n_dropped"),
                      agent_names, parts[0].time_origin)


@dataclass(frozen=True)
class NormalizedScenes:
    """Model inputs in the target frame (float32), with the frame that undoes them."""

    target_obs: np.ndarray
    neighbor_obs: np.ndarray
    neighbor_mask: np.ndarray
    target_future: np.ndarray | None
    frame: TargetFrame


def empty_scenes(spec: SceneSpec, agent_names: np.ndarray, with_future: bool = False,
                 time_origin: float = 0.0) -> Scenes:
    z = np.zeros
    return Scenes(z((0, spec.t_obs, 2)), z((0, spec.n_max, spec.t_obs, 2)),
                  z((0, spec.n_max), bool), z((0, spec.t_pred, 2)) if with_future else None,
                  z(0, np.int64), z((0, spec.n_max), np.int64), z(0, np.int64), z(0, np.int64),
                  agent_names, time_origin)


def mean_distance(target_obs: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Eq. (2): mean Euclidean distance over the observation window, [T, T_obs, 2] x [C, T_obs, 2]
    -> [T, C], computed in the world frame before normalisation."""
    diff = candidates[None, :, :, :] - target_obs[:, None, :, :]
    return np.sqrt((diff ** 2).sum(-1)).mean(-1)


def mean_distance_each(target_obs: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """`mean_distance` of each target to its own candidates: [T, T_obs, 2] x [T, C, T_obs, 2]
    -> [T, C], element for element the same arithmetic."""
    diff = candidates - target_obs[:, None, :, :]
    return np.sqrt((diff ** 2).sum(-1)).mean(-1)


def select_neighbors(target_obs: np.ndarray, candidates: np.ndarray, self_index: np.ndarray,
                     spec: SceneSpec) -> tuple[np.ndarray, np.ndarray]:
    """Pick each target's neighbours among ``candidates`` (eq. 2 and section 2.1.4).

    A candidate qualifies when its mean distance is below ``spec.radius``; qualifying ones are
    taken nearest first (ties by candidate index), up to ``spec.neighbor_slots``. ``self_index`` [T]
    is each target's own row in ``candidates`` (or -1), never its own neighbour. Returns the
    chosen candidate indices [T, slots] (-1 pads) and the count dropped by the cap [T].
    """
    n_targets, slots = target_obs.shape[0], spec.neighbor_slots
    chosen = np.full((n_targets, slots), -1, dtype=np.int64)
    dropped = np.zeros(n_targets, dtype=np.int64)
    if candidates.shape[0] == 0 or n_targets == 0:
        return chosen, dropped
    # Targets in blocks, so that the distance temporaries stay near SELECTION_PAIRS pairs however
    # big the crowd; each target's row is computed exactly as in one piece.
    block = max(1, SELECTION_PAIRS // candidates.shape[0])
    for lo in range(0, n_targets, block):
        rows = slice(lo, lo + block)
        chosen[rows], dropped[rows] = _select_block(target_obs[rows], candidates,
                                                    self_index[rows], spec)
    return chosen, dropped


def _select_block(target_obs: np.ndarray, candidates: np.ndarray, self_index: np.ndarray,
                  spec: SceneSpec) -> tuple[np.ndarray, np.ndarray]:
    dist = mean_distance(target_obs, candidates)
    own = self_index >= 0
    dist[np.flatnonzero(own), self_index[own]] = np.inf
    return nearest_within(dist, spec.radius, spec.neighbor_slots)


def nearest_within(dist: np.ndarray, radius: float, slots: int) -> tuple[np.ndarray, np.ndarray]:
    """Section 2.1.4's choice from eq. (2)'s distances [T, C] (inf: never a neighbour): the
    candidates below ``radius``, nearest first (ties by index), up to ``slots`` [T, slots] (-1
    pads), and the count the cap dropped [T]."""
    chosen = np.full((dist.shape[0], slots), -1, dtype=np.int64)
    inside = dist < radius
    order = np.argsort(np.where(inside, dist, np.inf), axis=1, kind="stable")[:, :slots]
    n_inside = inside.sum(1)
    take = np.arange(order.shape[1])[None, :] < np.minimum(n_inside, slots)[:, None]
    chosen[:, :order.shape[1]] = np.where(take, order, -1)
    return chosen, np.maximum(n_inside - slots, 0)


def assemble(target_obs: np.ndarray, candidates: np.ndarray, chosen: np.ndarray,
             spec: SceneSpec) -> tuple[np.ndarray, np.ndarray]:
    """Padded neighbour tensor [T, N_max, T_obs, 2] and mask [T, N_max] from chosen indices
    into ``candidates``: shared by all targets [C, T_obs, 2], or each target's own
    [T, C, T_obs, 2].

    With ``spec.target_as_neighbor`` the target's own history fills slot 0.
    """
    n_targets = target_obs.shape[0]
    neighbors = np.zeros((n_targets, spec.n_max, spec.t_obs, 2))
    mask = np.zeros((n_targets, spec.n_max), dtype=bool)
    first = 1 if spec.target_as_neighbor else 0
    if spec.target_as_neighbor:
        neighbors[:, 0] = target_obs
        mask[:, 0] = True
    valid = chosen >= 0
    if candidates.shape[-3]:
        rows, cols = np.nonzero(valid)
        picked = (candidates[rows, chosen[rows, cols]] if candidates.ndim == 4
                  else candidates[chosen[rows, cols]])
        neighbors[rows, first + cols] = picked
    mask[:, first:] = valid
    return neighbors, mask


def build_scenes(tracks: GridTracks, spec: SceneSpec, *, steps: np.ndarray | None = None,
                 require_future: bool = False, target_slice: slice | None = None) -> Scenes:
    """Every scene of ``tracks``: one per agent with ``T_obs`` observed steps ending at a step.

    ``steps`` restricts the last-observation steps (for example to a single time); by default all
    steps are used. With ``require_future``, only targets observed over the next ``T_pred`` steps
    too are kept, and their ``target_future`` is returned. Candidate neighbours are the agents
    present over the whole observation window, so that training sees exactly what a runtime can.
    ``target_slice`` keeps only those targets of each step (in agent order), with the same
    neighbours: a crowd too big for memory is built a slice at a time (`SceneBlock`).
    """
    need_after = spec.t_pred if require_future else 0
    if steps is None:
        steps = scene_steps(tracks, spec.t_obs, need_after)[0]
    parts = []
    for step in np.asarray(steps, dtype=np.int64):
        obs_first = step - spec.t_obs + 1
        candidates = np.flatnonzero((tracks.start <= obs_first) & (tracks.end >= step))
        targets = np.flatnonzero((tracks.start <= obs_first) & (tracks.end >= step + need_after))
        if target_slice is not None:
            targets = targets[target_slice]
        if targets.size == 0:
            continue
        cand_obs = tracks.window(candidates, obs_first, spec.t_obs)
        target_rows = np.searchsorted(candidates, targets)
        target_obs = cand_obs[target_rows]
        chosen, dropped = select_neighbors(target_obs, cand_obs, target_rows, spec)
        neighbors, mask = assemble(target_obs, cand_obs, chosen, spec)
        future = tracks.window(targets, step + 1, spec.t_pred) if require_future else None
        neighbor_agent = np.full((targets.size, spec.n_max), -1, dtype=np.int64)
        first = 1 if spec.target_as_neighbor else 0
        if spec.target_as_neighbor:
            neighbor_agent[:, 0] = tracks.agent[targets]
        neighbor_agent[:, first:] = np.where(chosen >= 0,
                                             tracks.agent[candidates][np.maximum(chosen, 0)], -1)
        parts.append(Scenes(target_obs, neighbors, mask, future, tracks.agent[targets],
                            neighbor_agent, np.full(targets.size, step, dtype=np.int64), dropped,
                            tracks.agent_names, tracks.time_origin))
    if not parts:
        return empty_scenes(spec, tracks.agent_names, require_future, tracks.time_origin)
    return Scenes.concat(parts, spec, tracks.agent_names)


def normalize(scenes: Scenes) -> NormalizedScenes:
    """Move every scene into its target frame; padded neighbour slots stay exactly zero."""
    frame = TargetFrame.fit(scenes.target_obs)
    neighbors = frame.forward(scenes.neighbor_obs) * scenes.neighbor_mask[..., None, None]
    future = None if scenes.target_future is None else frame.forward(scenes.target_future)
    f32 = lambda a: None if a is None else a.astype(np.float32)  # noqa: E731
    return NormalizedScenes(f32(frame.forward(scenes.target_obs)), f32(neighbors),
                            scenes.neighbor_mask.copy(), f32(future), frame)


# --- Finiteness: far-out coordinates overflow to inf, which these checks refuse. ------------
def quiet_overflow() -> np.errstate:
    """Silence numpy overflow warnings: far-out coordinates overflow to inf, which is harmless
    (an infinite distance makes no neighbour) or refused by `require_finite` (GcfError)."""
    return np.errstate(over="ignore", invalid="ignore")


def require_finite(values: np.ndarray, what: str, scenes: Scenes | None = None,
                   dt: float | None = None) -> None:
    """Refuse NaN/inf; with ``scenes`` (rows of ``values``), name the first bad scene."""
    bad = ~np.isfinite(values)
    if bad.any():
        raise GcfError(f"{what} are not finite{_where(bad, scenes, dt)}")


def _where(bad: np.ndarray, scenes: Scenes | None, dt: float | None) -> str:
    """Names the agent of the first bad row of ``bad`` [B, ...], for scenes from tracks."""
    if scenes is None:
        return ""
    row = int(np.flatnonzero(bad.reshape(bad.shape[0], -1).any(axis=1))[0])
    if scenes.agent[row] < 0:
        return ""
    t0 = float(grid_times(scenes.step[row:row + 1], dt, scenes.time_origin)[0])
    return (f" for agent {str(scenes.agent_names[scenes.agent[row]])!r} at t0 "
            f"{t0:g} s; its track is probably corrupt")


# --- Plain arrays to scenes: each target's neighbours chosen among its own candidates. ------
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
