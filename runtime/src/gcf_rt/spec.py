"""`SceneSpec`: the facts that define a scene, shared by training, export and both runtimes."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from gcf_rt.errors import GcfError


@dataclass(frozen=True)
class SceneSpec:
    """Time base and neighbourhood of one prediction scene (paper section 2.1).

    Units: seconds and metres. ``n_max`` counts neighbour slots, including slot 0 for the target
    itself when ``target_as_neighbor`` is set (as TUTR and the paper's Fig. 10 do).
    """

    dt: float = 0.4
    t_obs: int = 8
    t_pred: int = 12
    n_max: int = 32
    radius: float = 30.0
    target_as_neighbor: bool = True

    def __post_init__(self) -> None:
        if not (self.dt > 0 and math.isfinite(self.dt) and self.t_obs >= 2 and self.t_pred >= 1 and self.radius > 0):
            raise GcfError(f"invalid scene spec {self}")
        if self.n_max < (2 if self.target_as_neighbor else 1):
            raise GcfError(f"n_max={self.n_max} leaves no neighbour slot")

    @property
    def neighbor_slots(self) -> int:
        """Slots left for other agents once the target takes slot 0."""
        return self.n_max - 1 if self.target_as_neighbor else self.n_max

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SceneSpec:
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise GcfError(f"unknown scene spec keys {sorted(unknown)}; expected {sorted(known)}")
        return cls(**values)
