"""The track pipeline's bookkeeping: which scenes to build in which block, and who is left out.

`Predictor.predict_tracks` resamples a table, builds its scenes block by block (memory stays
bounded on long recordings) and names the agents with too little history.
"""
from __future__ import annotations

import numpy as np

from gcf_rt.tracks import GridTracks, scene_steps


def step_blocks(grid: GridTracks, t_obs: int, steps: np.ndarray | None,
                limit: int) -> list[np.ndarray]:
    """Last-observation steps that have scenes (all, or those of ``steps``), split so that each
    block holds about ``limit`` scenes."""
    have, count = scene_steps(grid, t_obs)
    if steps is not None:
        wanted = np.isin(have, steps)
        have, count = have[wanted], count[wanted]
    if have.size == 0:
        return []
    block = (np.cumsum(count) - count) // limit
    return np.split(have, np.flatnonzero(np.diff(block)) + 1)


def short_history_agents(grid: GridTracks, t_obs: int, step: int | None) -> np.ndarray:
    """Agent codes with too little history: never T_obs consecutive grid steps, or (at ``step``)
    present then but with fewer than T_obs steps behind them."""
    every_agent = np.arange(len(grid.agent_names))
    if step is None:
        return np.setdiff1d(every_agent, grid.agent[grid.length >= t_obs])
    present = (grid.start <= step) & (grid.end >= step)
    return np.unique(grid.agent[present & (grid.start > step - t_obs + 1)])
