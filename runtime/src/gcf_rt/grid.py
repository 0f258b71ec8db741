"""Resampling onto the model's time grid, and which grid steps have scenes, block by block.

Resampling turns a `TrackTable` into `GridTracks`: per agent, one or more contiguous segments
sampled at ``time_origin + n * dt`` for integer ``n``. A batch file without a prediction time is
anchored at time zero, not at the first row, so that its grid does not depend on where the file
starts; a prediction from an instant ``t`` (`Predictor.predict_tracks` with ``at``,
`OnlinePredictor` at every frame) is anchored at ``t`` itself, whose step is 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.tracks import MAX_TIME_S, TrackTable

# A sample interval may exceed the model step by this fraction (timestamp jitter) and still be
# interpolated; anything longer is a gap that splits the track.
GAP_TOLERANCE = 0.01
# Grid snapping slack, in grid units, for times that are a rounding error off a grid point.
_GRID_EPS = 1e-6
# Grid steps stay exact integers in float64 up to this (times within `MAX_TIME_S` of 0).
_MAX_GRID_STEP = 2.0 ** 52


@dataclass(frozen=True)
class GridTracks:
    """Tracks on the grid ``t = time_origin + n * dt``: contiguous segments, possibly several per
    agent.

    Segment ``s`` covers grid steps ``start[s] .. start[s] + length[s] - 1``; its points are
    ``xy[offset[s] : offset[s] + length[s]]`` (float64, metres).
    """

    dt: float
    agent: np.ndarray
    start: np.ndarray
    length: np.ndarray
    offset: np.ndarray
    xy: np.ndarray
    agent_names: np.ndarray
    time_origin: float = 0.0  # seconds; the time of grid step 0

    @property
    def end(self) -> np.ndarray:
        """Last grid step of each segment (inclusive)."""
        return self.start + self.length - 1

    def window(self, segments: np.ndarray, first_step: int | np.ndarray, steps: int) -> np.ndarray:
        """Points of ``segments`` over ``steps`` grid steps from ``first_step``: [S, steps, 2]."""
        rows = self.offset[segments] + (first_step - self.start[segments])
        return self.xy[rows[:, None] + np.arange(steps)]


def grid_steps(t_first: float, t_last: float, dt: float, time_origin: float = 0.0) -> range:
    """Grid steps ``n`` with ``t_first <= time_origin + n * dt <= t_last`` (up to rounding
    slack)."""
    for t in (t_first, t_last):
        if not abs((t - time_origin) / dt) < _MAX_GRID_STEP:  # NaN too
            raise GcfError(f"time {t:g} s is too far from {time_origin:g} s for a grid of step "
                           f"{dt:g} s")
    first, last = grid_spans(np.array([t_first]), np.array([t_last]), dt, time_origin)
    return range(int(first[0]), int(last[0]) + 1)


def grid_spans(t_first: np.ndarray, t_last: np.ndarray, dt: float,
               time_origin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """`grid_steps` of many runs at once: the first and last grid step (float arrays of whole
    numbers) each run from ``t_first`` to ``t_last`` covers; first > last when none."""
    first = np.ceil((t_first - time_origin) / dt - _GRID_EPS)
    last = np.floor((t_last - time_origin) / dt + _GRID_EPS)
    return first, last


def grid_times(steps: range | np.ndarray, dt: float, time_origin: float = 0.0) -> np.ndarray:
    """The times of grid ``steps``: ``time_origin + n * dt``, the one formula of both runtimes
    (with origin 0 exactly ``n * dt``)."""
    return time_origin + np.asarray(steps, dtype=np.float64) * dt


def is_gap(interval, dt: float):
    """True when two consecutive samples are too far apart to interpolate between."""
    return interval > dt * (1.0 + GAP_TOLERANCE)


def check_sampling(table: TrackTable, dt: float, dt_in: float | None) -> None:
    """Refuse a meaningless ``dt_in`` (seconds), and input sampled more coarsely than the model
    step by ``dt_in`` or by the table's own median interval: either way no track could form."""
    if dt_in is not None and not (dt_in > 0 and math.isfinite(dt_in)):
        raise GcfError(f"input sampling interval must be a positive number of seconds, got "
                       f"{dt_in!r}", field="dt_in")
    for interval in (dt_in, table.median_interval()):
        if interval is not None and is_gap(interval, dt):
            raise GcfError(f"input is sampled every {interval:g} s, coarser than the model step "
                           f"{dt:g} s; check --time-unit (seconds per time unit) and --dt-in",
                           path=table.source)


def resample(table: TrackTable, dt: float, *, dt_in: float | None = None,
             time_origin: float = 0.0) -> GridTracks:
    """Resample every agent onto the grid ``time_origin + n * dt`` by linear interpolation.

    Gaps longer than one model step (`is_gap`) are never bridged: they split the agent into
    segments. ``dt_in`` (seconds), if given, only serves `check_sampling`.
    """
    check_sampling(table, dt, dt_in)
    return to_grid(table, dt, time_origin)


def to_grid(table: TrackTable, dt: float, time_origin: float = 0.0) -> GridTracks:
    """`resample` without `check_sampling`: what `OnlinePredictor`, which refuses no sampling
    rate, matches."""
    order = table.order
    a_all = table.agent[order]
    bounds = np.flatnonzero(np.diff(a_all)) + 1
    seg_agent, seg_start, seg_len, points = [], [], [], []
    for lo, hi in zip(np.concatenate([[0], bounds]), np.concatenate([bounds, [len(order)]])):
        if lo == hi:  # an empty table
            continue
        rows = order[lo:hi]  # one agent's rows at a time: no sorted copy of the whole table
        t, p = table.time[rows], table.xy[rows]
        breaks = np.flatnonzero(is_gap(np.diff(t), dt)) + 1
        for s_lo, s_hi in zip(np.concatenate([[0], breaks]), np.concatenate([breaks, [len(t)]])):
            steps = grid_steps(t[s_lo], t[s_hi - 1], dt, time_origin)
            if len(steps) == 0:
                continue
            grid_t = grid_times(steps, dt, time_origin)
            seg_agent.append(a_all[lo])
            seg_start.append(steps.start)
            seg_len.append(len(steps))
            points.append(interpolate_at(t[s_lo:s_hi], p[s_lo:s_hi], grid_t))
    length = np.array(seg_len, dtype=np.int64)
    return GridTracks(
        dt=dt,
        agent=np.array(seg_agent, dtype=np.int64),
        start=np.array(seg_start, dtype=np.int64),
        length=length,
        offset=(np.cumsum(length) - length).astype(np.int64),
        xy=np.concatenate(points) if points else np.zeros((0, 2)),
        agent_names=table.agent_names,
        time_origin=time_origin,
    )


def interpolate_at(t: np.ndarray, p: np.ndarray, grid_t: np.ndarray) -> np.ndarray:
    """Linear interpolation of samples (t [n], p [n, 2]) at ``grid_t``, between bracketing samples.

    The one formula (`_blend`) of the batch loader and, through `interpolate_runs`,
    `OnlinePredictor`. A grid time that falls on a sample returns that sample exactly.
    """
    if len(t) == 1:
        return np.repeat(p[:1], len(grid_t), axis=0)
    hi = np.clip(np.searchsorted(t, grid_t, side="right"), 1, len(t) - 1)
    return _blend(t[hi - 1], t[hi], p[hi - 1], p[hi], grid_t)


def interpolate_runs(t: np.ndarray, p: np.ndarray, length: np.ndarray,
                     grid_t: np.ndarray) -> np.ndarray:
    """`interpolate_at` of many short runs at once, number for number: run ``r`` holds samples
    ``t[r, :length[r]]`` (sorted; the rest is padding) and ``p[r, :length[r]]``; returns
    [R, len(grid_t), 2]. The bracket is counted (samples at or before each time), which is
    `interpolate_at`'s ``searchsorted(side="right")`` and costs R x n x len(grid_t)."""
    n = np.arange(t.shape[1])
    valid = n[None, :] < length[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):  # one-sample runs, replaced below
        return _blend_runs(t, p, length, valid, grid_t)


def _blend_runs(t: np.ndarray, p: np.ndarray, length: np.ndarray, valid: np.ndarray,
                grid_t: np.ndarray) -> np.ndarray:
    at_or_before = (valid[:, None, :] & (t[:, None, :] <= grid_t[None, :, None])).sum(-1)
    hi = np.clip(at_or_before, 1, np.maximum(length - 1, 1)[:, None])
    rows = np.arange(t.shape[0])[:, None]
    out = _blend(t[rows, hi - 1], t[rows, hi], p[rows, hi - 1], p[rows, hi], grid_t[None, :])
    single = length == 1  # one sample: that sample at every time
    out[single] = p[single, :1]
    return out


def _blend(t_lo: np.ndarray, t_hi: np.ndarray, p_lo: np.ndarray, p_hi: np.ndarray,
           grid_t: np.ndarray) -> np.ndarray:
    """The interpolation between bracketing samples, clamped to them (slack at a run's ends)."""
    w = np.clip((grid_t - t_lo) / (t_hi - t_lo), 0.0, 1.0)[..., None]
    out = p_lo + w * (p_hi - p_lo)
    return np.where(w == 1.0, p_hi, out)


# --- The prediction instant, and the steps that have scenes. ----------------------------------
def prediction_time(at: float) -> float:
    """``at`` (seconds) as a prediction instant: any finite time within `MAX_TIME_S` of 0. The
    grid of a prediction from ``at`` is anchored there (``time_origin = at``, step 0)."""
    at = float(at)
    if not abs(at) <= MAX_TIME_S:  # NaN too
        raise GcfError(f"prediction time {at:g} s must be a finite number within {MAX_TIME_S:g} s "
                       f"of 0", field="at")
    return at


def scene_steps(grid: GridTracks, t_obs: int, t_after: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The last-observation steps that have scenes, ascending, and the scene count of each.

    A segment gives one scene per step from its T_obs-th point to ``t_after`` steps before its
    end. Only covered steps are listed: tracks far apart in time (epoch timestamps, several
    recordings) leave no empty range to allocate and walk.
    """
    first, last = grid.start + t_obs - 1, grid.end - t_after
    ranges = [np.arange(lo, hi + 1) for lo, hi in zip(first, last) if hi >= lo]
    covered = np.concatenate(ranges) if ranges else np.zeros(0, dtype=np.int64)
    return np.unique(covered, return_counts=True)


# --- The track pipeline's bookkeeping: which scenes to build in which block (memory stays
# bounded on long recordings), and which agents have too little history. --------------------
@dataclass(frozen=True)
class SceneBlock:
    """Scenes built and predicted together: every scene of ``steps``, or, for one step with more
    scenes than a block holds, only its targets ``targets`` (a slice, in agent order)."""

    steps: np.ndarray
    targets: slice | None = None


def step_blocks(grid: GridTracks, t_obs: int, steps: np.ndarray | None,
                limit: int) -> list[SceneBlock]:
    """The scenes of the last-observation steps that have any (all, or those of ``steps``), in
    step order, in blocks of about ``limit`` scenes; a step with more than ``limit`` is split by
    agent into blocks of at most ``limit``."""
    have, count = scene_steps(grid, t_obs)
    if steps is not None:
        wanted = np.isin(have, steps)
        have, count = have[wanted], count[wanted]
    blocks: list[SceneBlock] = []
    big = np.flatnonzero(count > limit)
    for lo, hi, crowded in zip(np.concatenate([[0], big + 1]), np.concatenate([big, [len(have)]]),
                               [*big.tolist(), None]):
        if hi > lo:  # steps that fit, grouped by running count
            block = (np.cumsum(count[lo:hi]) - count[lo:hi]) // limit
            blocks += [SceneBlock(part) for part in
                       np.split(have[lo:hi], np.flatnonzero(np.diff(block)) + 1)]
        if crowded is not None:
            blocks += [SceneBlock(have[crowded:crowded + 1], slice(first, first + limit))
                       for first in range(0, int(count[crowded]), limit)]
    return blocks


def short_history_agents(grid: GridTracks, t_obs: int, step: int | None) -> np.ndarray:
    """Agent codes with too little history: never T_obs consecutive grid steps, or (at ``step``)
    present then but with fewer than T_obs steps behind them."""
    every_agent = np.arange(len(grid.agent_names))
    if step is None:
        return np.setdiff1d(every_agent, grid.agent[grid.length >= t_obs])
    present = (grid.start <= step) & (grid.end >= step)
    return np.unique(grid.agent[present & (grid.start > step - t_obs + 1)])
