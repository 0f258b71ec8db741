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
    if not bad.any():
        return
    where = ""
    if scenes is not None:
        row = int(np.flatnonzero(bad.reshape(bad.shape[0], -1).any(axis=1))[0])
        if scenes.agent[row] >= 0:
            where = (f" for agent {str(scenes.agent_names[scenes.agent[row]])!r} at t0 "
                     f"{scenes.step[row] * dt:g} s; its track is probably corrupt")
    raise GcfError(f"{what} are not finite{where}")
