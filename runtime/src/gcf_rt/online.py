"""`OnlinePredictor`: frame-by-frame prediction that matches the batch path number for number.

Raw frames arrive at any rate; each agent's samples are resampled onto the model grid
``n * dt`` with the batch formula (`interpolate_at` between consecutive samples, `is_gap` to split
runs), so an agent keeps only its newest raw sample and the grid points still needed.

A grid step is *complete* once every agent's presence at it is known: the agent has a sample at
or after it, its run has ended (its silence already exceeds the gap limit), or it is too young to
have a full history there. Only then are the candidate neighbours those of the batch path; an
agent that drops out therefore delays the output by at most about one model step.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from gcf_rt.errors import GcfError
from gcf_rt.predictor import Prediction, Predictor
from gcf_rt.scene import Scenes, build_scenes, quiet_overflow
from gcf_rt.tracks import (GridTracks, TrackTable, grid_steps, interpolate_at, is_gap,
                           table_from_arrays)


@dataclass
class _AgentTrack:
    """One agent: its newest raw sample and its grid points (step -> xy) still needed.

    Runs split by gaps share ``points``: two runs always leave at least one grid step between
    them, so a window of consecutive steps never spans two runs.
    """

    t: float
    xy: np.ndarray
    run_start: int
    last_step: int  # newest grid step with a point in the current run (run_start - 1 if none)
    ended: bool = False
    points: dict[int, np.ndarray] = field(default_factory=dict)

    def add(self, step: int, xy: np.ndarray) -> None:
        self.points[step] = xy
        self.last_step = step

    def window(self, step: int, t_obs: int) -> np.ndarray | None:
        """The T_obs points ending at ``step``, or None without a full history there."""
        steps = range(step - t_obs + 1, step + 1)
        if any(n not in self.points for n in steps):
            return None
        return np.stack([self.points[n] for n in steps])


class OnlinePredictor:
    """Feed frames with `update`; get predictions at each newly completed grid step.

    ``predictor``: a `Predictor`, or the model file or registered name to open one over.
    ``forget_after_s``: agents unseen this long are dropped from memory (it must exceed the gap
    limit, or an agent the batch path still interpolates across would be forgotten).
    """

    def __init__(self, predictor: Predictor | str | Path, forget_after_s: float = 2.0,
                 top_k: int | None = None) -> None:
        self.predictor = predictor if isinstance(predictor, Predictor) else Predictor(predictor)
        self.spec = self.predictor.metadata.spec
        if not is_gap(forget_after_s, self.spec.dt):
            raise GcfError(f"forget_after_s={forget_after_s:g} must exceed the gap limit of the "
                           f"{self.spec.dt:g} s model step")
        self.forget_after_s = forget_after_s
        self.predictor.resolve_top_k(top_k)  # refused now, not at the first prediction
        self.top_k = top_k
        self._agents: dict[str, _AgentTrack] = {}
        self._t_now = -np.inf
        self._last_emitted: int | None = None

    @property
    def tracked_agents(self) -> tuple[str, ...]:
        return tuple(sorted(self._agents))

    @property
    def buffered_points(self) -> int:
        """Grid points held over all agents (bounded by about T_obs per agent)."""
        return sum(len(a.points) for a in self._agents.values())

    def update(self, t: float, ids: ArrayLike, xy: ArrayLike) -> Prediction | None:
        """Add the frame at time ``t`` (seconds; frames strictly in time order) with agent ``ids``
        and world positions ``xy`` [n, 2]. Returns predictions for every agent with a full history
        at the newest complete grid step, or None when this frame completes no new step."""
        scenes = self.observe(t, ids, xy)
        return None if scenes is None else self.predictor.predict(scenes, top_k=self.top_k)

    def observe(self, t: float, ids: ArrayLike, xy: ArrayLike) -> Scenes | None:
        """`update` without the model: the world-frame scenes at the newly completed step."""
        t = float(t)
        frame = self._validated_frame(t, ids, xy)
        dt = self.spec.dt
        for name, point in zip(frame.agent_names[frame.agent], frame.xy):
            self._add_sample(str(name), t, point)
        for agent in self._agents.values():
            if not agent.ended and is_gap(t - agent.t, dt):
                self._end_run(agent)
        step = self._newest_complete_step(t)
        scenes = None
        if self._last_emitted is None or step > self._last_emitted:
            self._last_emitted = step
            with quiet_overflow():
                scenes = self._scenes_at(step)
        self._prune(step, t)
        return scenes

    def _validated_frame(self, t: float, ids: ArrayLike, xy: ArrayLike) -> TrackTable:
        if not np.isfinite(t) or t <= self._t_now:
            raise GcfError(f"frame time {t!r} must be finite and later than the previous frame "
                           f"({self._t_now:g} s)")
        ids = np.asarray(ids).reshape(-1)
        # The batch loader's checks: NaN/inf and one position per agent.
        frame = table_from_arrays(np.full(ids.shape[0], t), ids, xy, source=f"frame t={t:g}")
        self._t_now = t
        return frame

    def _add_sample(self, name: str, t: float, xy: np.ndarray) -> None:
        dt = self.spec.dt
        agent = self._agents.get(name)
        if agent is None or agent.ended or is_gap(t - agent.t, dt):
            if agent is not None and not agent.ended:
                self._end_run(agent)
            self._start_run(name, agent, t, xy)
            return
        times, points = np.array([agent.t, t]), np.stack([agent.xy, xy])
        newest = grid_steps(t, t, dt).stop  # past the last grid point within slack of t
        new_steps = [n for n in range(agent.last_step + 1, newest) if n * dt <= t]
        if new_steps:
            grid_t = np.array(new_steps) * dt
            for n, point in zip(new_steps, interpolate_at(times, points, grid_t)):
                agent.add(n, point)
        agent.t, agent.xy = t, xy

    def _start_run(self, name: str, previous: _AgentTrack | None, t: float,
                   xy: np.ndarray) -> None:
        steps = grid_steps(t, t, self.spec.dt)  # grid points within rounding slack of t
        agent = _AgentTrack(t, xy, steps.start, steps.start - 1,
                            points={} if previous is None else previous.points)
        for n in steps:
            if n * self.spec.dt <= t:  # later ones wait: the next sample may interpolate them
                agent.add(n, xy)
        self._agents[name] = agent

    def _end_run(self, agent: _AgentTrack) -> None:
        """Close a run: grid points within rounding slack after its last sample take that sample,
        as the batch resampler clamps them."""
        for n in grid_steps(agent.t, agent.t, self.spec.dt):
            if n > agent.last_step:
                agent.add(n, agent.xy)
        agent.ended = True

    def _newest_complete_step(self, t: float) -> int:
        """Largest step at or before ``t`` at which every agent's presence is known."""
        step = grid_steps(t, t, self.spec.dt).stop - 1
        for agent in self._agents.values():
            if not agent.ended:
                too_young = agent.run_start + self.spec.t_obs - 2
                step = min(step, max(agent.last_step, too_young))
        return step

    def _scenes_at(self, step: int) -> Scenes | None:
        names, windows = [], []
        for name in sorted(self._agents):  # agent code order, as the batch path sorts ids
            window = self._agents[name].window(step, self.spec.t_obs)
            if window is not None:
                names.append(name)
                windows.append(window)
        if not names:
            return None
        count, t_obs = len(names), self.spec.t_obs
        grid = GridTracks(dt=self.spec.dt, agent=np.arange(count),
                          start=np.full(count, step - t_obs + 1), length=np.full(count, t_obs),
                          offset=np.arange(count) * t_obs, xy=np.concatenate(windows),
                          agent_names=np.array(names))
        return build_scenes(grid, self.spec, steps=np.array([step]))

    def _prune(self, step: int, t: float) -> None:
        """Keep only points a later step's window can use; forget long-silent agents whose points
        are all at or before the newest complete step."""
        keep_from = step - self.spec.t_obs + 2
        for name, agent in list(self._agents.items()):
            for n in [n for n in agent.points if n < keep_from]:
                del agent.points[n]
            silent = t - agent.t >= self.forget_after_s
            if silent and agent.ended and agent.last_step <= step:
                del self._agents[name]
