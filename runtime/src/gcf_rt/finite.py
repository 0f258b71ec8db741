"""Overflow and finiteness: far-out coordinates overflow to inf, which the checks here refuse."""
from __future__ import annotations

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.scene import Scenes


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


# A top-k of a softmax sums to at most 1; float32 rounding stays far below this slack.
DISTRIBUTION_SLACK = 1e-3


def require_distribution(probabilities: np.ndarray, scenes: Scenes, dt: float) -> None:
    """Refuse model probabilities [B, K] (finite) that are no top of a distribution: each in
    [0, 1], summing to at most 1, and not all zero (renormalising them would divide by 0)."""
    total = probabilities.astype(np.float64).sum(axis=1)
    bad = ((probabilities < 0) | (probabilities > 1)).any(axis=1)
    bad |= (total > 1 + DISTRIBUTION_SLACK) | (probabilities[:, 0] <= 0)
    if bad.any():
        raise GcfError("model probabilities are not a distribution (each in [0, 1], summing to "
                       f"at most 1, the first above 0){_where(bad, scenes, dt)}")


def _where(bad: np.ndarray, scenes: Scenes | None, dt: float | None) -> str:
    """Names the agent of the first bad row of ``bad`` [B, ...], for scenes from tracks."""
    if scenes is None:
        return ""
    row = int(np.flatnonzero(bad.reshape(bad.shape[0], -1).any(axis=1))[0])
    if scenes.agent[row] < 0:
        return ""
    return (f" for agent {str(scenes.agent_names[scenes.agent[row]])!r} at t0 "
            f"{scenes.step[row] * dt:g} s; its track is probably corrupt")
