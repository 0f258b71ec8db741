"""`OnlinePredictor`: the vehicle loop, every agent predicted at every frame from that instant.

A tracker publishes every agent at each frame (10 Hz in Autoware); at each frame the planner asks
where each agent will be, counted from that frame's time ``t``. `update` answers that at every
frame: an agent's history is its raw track resampled at ``t - (T_obs - 1) * dt, ..., t`` with the
batch formula (`interpolate_at` between bracketing samples, `is_gap` splitting runs), and its
neighbours are the agents present over that window. So each answer equals
``Predictor.predict_tracks(rows up to t, at=t)``, number for number.

Memory is bounded: an agent keeps the raw samples of its current run back to the last one at or
before its window's start (T_obs - 1 steps, a few seconds), and is forgotten after
``forget_after_s`` of silence.

A `FrameBudget` caps the model's share of a frame: at most ``max_agents`` agents, or only as many
as fit a deadline in milliseconds, nearest to the ego position first; the others get a
constant-velocity path, and `Prediction.source` says which each row got.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from gcf_rt.errors import GcfError
from gcf_rt.grid import GridTracks, grid_spans, grid_times, interpolate_runs, is_gap
from gcf_rt.heading import path_headings
from gcf_rt.predictor import Prediction, Predictor
from gcf_rt.results import SOURCE_CONSTANT_VELOCITY
from gcf_rt.scene import Scenes, build_scenes, quiet_overflow
from gcf_rt.tracks import TrackTable, table_from_arrays

# Agents per model run under a deadline: small enough to stop near the deadline, large enough
# that a run's fixed cost stays small.
DEADLINE_CHUNK = 16


@dataclass(frozen=True)
class FrameBudget:
    """How much of a frame the model may take.

    ``max_agents``: at most this many agents get the model. ``deadline_ms``: the model runs on
    agents chunk by chunk (`DEADLINE_CHUNK`) while the time spent in this frame plus the expected
    cost of the next chunk (from the frames so far) stays within the deadline. Either way agents
    go nearest to the ego position first, ties in agent id order.
    """

    max_agents: int | None = None
    deadline_ms: float | None = None

    def __post_init__(self) -> None:
        if self.max_agents is not None and not (
                isinstance(self.max_agents, (int, np.integer))
                and not isinstance(self.max_agents, bool) and self.max_agents >= 0):
            raise GcfError(f"max_agents must be a whole number >= 0, got {self.max_agents!r}",
                           field="max_agents")
        if self.deadline_ms is not None and not (math.isfinite(self.deadline_ms)
                                                 and self.deadline_ms >= 0):
            raise GcfError(f"deadline_ms must be a finite number >= 0, got {self.deadline_ms!r}",
                           field="deadline_ms")

    @property
    def limited(self) -> bool:
        return self.max_agents is not None or self.deadline_ms is not None


@dataclass
class _Run:
    """One agent's raw samples since its last gap, oldest first, pruned to what a window needs."""

    t: list[float] = field(default_factory=list)
    xy: list[np.ndarray] = field(default_factory=list)

    def add(self, t: float, xy: np.ndarray) -> None:
        self.t.append(t)
        self.xy.append(xy)

    def prune_before(self, start: float) -> None:
        """Drop samples before the last one at or before ``start``: interpolating any time from
        ``start`` on needs only it and those after it."""
        keep = next((i for i in range(len(self.t) - 1, -1, -1) if self.t[i] <= start), 0)
        if keep:
            del self.t[:keep], self.xy[:keep]


class OnlinePredictor:
    """Feed frames with `update`; get the prediction from each frame's time for every agent with a
    full history then.

    ``predictor``: a `Predictor`, or the model file or registered name to open one over.
    ``forget_after_s``: agents unseen this long are dropped from memory (it must exceed the gap
    limit, or an agent the batch path still interpolates across would be forgotten).
    ``budget``: a `FrameBudget`, or None for the model on every agent.
    """

    def __init__(self, predictor: Predictor | str | Path, forget_after_s: float = 2.0,
                 top_k: int | None = None, *, budget: FrameBudget | None = None) -> None:
        self.predictor = predictor if isinstance(predictor, Predictor) else Predictor(predictor)
        self.spec = self.predictor.metadata.spec
        if not is_gap(forget_after_s, self.spec.dt):
            raise GcfError(f"forget_after_s={forget_after_s:g} must exceed the gap limit of the "
                           f"{self.spec.dt:g} s model step")
        self.forget_after_s = forget_after_s
        self.top_k = top_k
        self.k = self.predictor.resolve_top_k(top_k)  # refused now, not at the first prediction
        self.budget = budget or FrameBudget()
        self._runs: dict[str, _Run] = {}
        self._t_now = -np.inf
        self._seconds_per_agent: float | None = None  # the model's cost so far, for a deadline

    @property
    def tracked_agents(self) -> tuple[str, ...]:
        return tuple(sorted(self._runs))

    @property
    def buffered_samples(self) -> int:
        """Raw samples held over all agents (a window's worth per agent)."""
        return sum(len(run.t) for run in self._runs.values())

    def update(self, t: float, ids: ArrayLike, xy: ArrayLike, *,
               ego: ArrayLike | None = None) -> Prediction | None:
        """Add the frame at time ``t`` (seconds; frames strictly in time order) with agent ``ids``
        and world positions ``xy`` [n, 2], and predict from ``t``: every agent with a full history
        then, in agent id order, or None when none has. ``ego`` (world xy) ranks the agents for a
        limited `FrameBudget`, which needs it."""
        started = time.perf_counter()
        ego_xy = self._checked_ego(ego)  # refused before the frame changes any state
        scenes = self.observe(t, ids, xy)
        if scenes is None:
            return None
        model_rows = self._model_rows(scenes, ego_xy)
        return self._predict(scenes, model_rows, started)

    def _checked_ego(self, ego: ArrayLike | None) -> np.ndarray | None:
        """The ego position as a finite (x, y), which a limited budget needs; None without one."""
        if not self.budget.limited:
            return None
        if ego is None:
            raise GcfError("a frame budget (max_agents or deadline_ms) ranks agents by their "
                           "distance to the ego position; pass ego=(x, y)", field="ego")
        ego_xy = np.asarray(ego, dtype=np.float64).reshape(-1)
        if ego_xy.shape != (2,) or not np.isfinite(ego_xy).all():
            raise GcfError(f"ego must be a finite (x, y), got {ego!r}", field="ego")
        return ego_xy

    def observe(self, t: float, ids: ArrayLike, xy: ArrayLike) -> Scenes | None:
        """`update` without the model: the world-frame scenes from ``t``."""
        t = float(t)
        frame = self._validated_frame(t, ids, xy)
        dt, t_obs = self.spec.dt, self.spec.t_obs
        for name, point in zip(frame.agent_names[frame.agent], frame.xy):
            run = self._runs.get(str(name))
            if run is None or is_gap(t - run.t[-1], dt):
                run = self._runs[str(name)] = _Run()
            run.add(t, point)
        window_start = float(grid_times([1 - t_obs], dt, t)[0])
        for name, run in list(self._runs.items()):
            if t - run.t[-1] >= self.forget_after_s:
                del self._runs[name]
            else:
                run.prune_before(window_start)
        with quiet_overflow():
            return self._scenes_at(t)

    def _validated_frame(self, t: float, ids: ArrayLike, xy: ArrayLike) -> TrackTable:
        if not np.isfinite(t) or t <= self._t_now:
            raise GcfError(f"frame time {t!r} must be finite and later than the previous frame "
                           f"({self._t_now:g} s)")
        ids = np.asarray(ids).reshape(-1)
        # The batch loader's checks: NaN/inf and one position per agent.
        frame = table_from_arrays(np.full(ids.shape[0], t), ids, xy, source=f"frame t={t:g}")
        self._t_now = t
        return frame

    def _scenes_at(self, t: float) -> Scenes | None:
        """The scenes from ``t`` of every agent whose run covers its whole window (`to_grid`'s
        rule, up to its rounding slack), all agents at once."""
        names = sorted(self._runs)  # agent code order, as the batch path sorts ids
        if not names:
            return None
        runs = [self._runs[name] for name in names]
        dt, t_obs = self.spec.dt, self.spec.t_obs
        first, last = grid_spans(np.array([run.t[0] for run in runs]),
                                 np.array([run.t[-1] for run in runs]), dt, t)
        covered = np.flatnonzero((first <= 1 - t_obs) & (last >= 0))
        if covered.size == 0:
            return None
        length = np.array([len(runs[i].t) for i in covered])
        times = np.zeros((covered.size, length.max()))
        points = np.zeros((covered.size, length.max(), 2))
        for row, i in enumerate(covered):
            times[row, :length[row]] = runs[i].t
            points[row, :length[row]] = runs[i].xy
        windows = interpolate_runs(times, points, length, grid_times(range(1 - t_obs, 1), dt, t))
        count = covered.size
        grid = GridTracks(dt=dt, agent=np.arange(count), start=np.full(count, 1 - t_obs),
                          length=np.full(count, t_obs), offset=np.arange(count) * t_obs,
                          xy=windows.reshape(-1, 2), agent_names=np.array(names)[covered],
                          time_origin=t)
        return build_scenes(grid, self.spec, steps=np.array([0]))

    def _model_rows(self, scenes: Scenes, ego_xy: np.ndarray | None) -> np.ndarray:
        """The rows the model may take by ``max_agents``, in priority order: nearest to the ego
        first (ties in agent order)."""
        if ego_xy is None:
            return np.arange(len(scenes))
        now = scenes.target_obs[:, -1]
        order = np.argsort(np.hypot(*(now - ego_xy).T), kind="stable")
        return order if self.budget.max_agents is None else order[:self.budget.max_agents]

    def _predict(self, scenes: Scenes, rows: np.ndarray, started: float) -> Prediction:
        """The model on ``rows`` (in order, until the deadline), constant velocity on the rest."""
        if not self.budget.limited:
            return self.predictor.predict(scenes, top_k=self.top_k)
        result = constant_velocity(scenes, self.predictor.metadata.t_pred, self.k,
                                   self.predictor.metadata.dt)
        deadline = self.budget.deadline_ms
        chunk = len(rows) if deadline is None else DEADLINE_CHUNK
        for lo in range(0, len(rows), max(chunk, 1)):
            part = rows[lo:lo + chunk]
            if deadline is not None and not self._fits(part.size, started, deadline):
                break
            run_started = time.perf_counter()
            made = self.predictor.predict(scenes.take(part), top_k=self.top_k)
            self._learn_cost(part.size, time.perf_counter() - run_started)
            for name in ("trajectories", "probabilities", "mode_indices", "headings", "source"):
                getattr(result, name)[part] = getattr(made, name)
        return result

    def _fits(self, agents: int, started: float, deadline_ms: float) -> bool:
        spent = time.perf_counter() - started
        expected = 0.0 if self._seconds_per_agent is None else self._seconds_per_agent * agents
        return (spent + expected) * 1e3 <= deadline_ms

    def _learn_cost(self, agents: int, seconds: float) -> None:
        """A running mean of the model's seconds per agent, weighted to the recent frames."""
        per_agent = seconds / max(agents, 1)
        old = self._seconds_per_agent
        self._seconds_per_agent = per_agent if old is None else 0.8 * old + 0.2 * per_agent


def constant_velocity(scenes: Scenes, t_pred: int, k: int, dt: float) -> Prediction:
    """Each scene's constant-velocity path from its last two history points, as a `Prediction`
    of ``k`` modes (the path with probability 1, then copies with probability 0 and mode index
    -1) whose `source` is `SOURCE_CONSTANT_VELOCITY`."""
    history = scenes.target_obs
    velocity = (history[:, -1] - history[:, -2]) / dt
    ahead = np.arange(1, t_pred + 1) * dt
    path = history[:, -1, None, :] + velocity[:, None, :] * ahead[None, :, None]
    trajectories = np.repeat(path[:, None], k, axis=1)
    probabilities = np.zeros((len(scenes), k))
    probabilities[:, 0] = 1.0
    return Prediction(trajectories, probabilities, np.full((len(scenes), k), -1, np.int64), dt,
                      scenes.agent, scenes.step, scenes.agent_names, scenes.time_origin,
                      path_headings(history, trajectories),
                      np.full(len(scenes), SOURCE_CONSTANT_VELOCITY, np.int8))
