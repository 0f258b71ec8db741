"""The target frame: one reversible normalisation per scene (paper section 2.1.2)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Name and version of the frame convention; exported into every model's metadata.
CONVENTION = "gcf-target-frame"
CONVENTION_VERSION = 1
# A target that moved less than this (metres) over its history has no heading: rotation 0.
STATIONARY_EPS = 1e-3


@dataclass(frozen=True)
class TargetFrame:
    """Per-scene translation and rotation into the target's frame, and back.

    Forward: subtract the target's last observed point (the origin, float64 so that UTM-scale
    coordinates keep centimetre precision), then rotate by ``-theta`` so that the first observed
    point lies on +x. The paper's matrix R(theta), applied literally, would rotate by +theta and
    double the angle; we implement the stated intent. ``inverse`` undoes both in reverse order.
    """

    origin: np.ndarray  # [B, 2] float64, world metres
    cos: np.ndarray  # [B] float64
    sin: np.ndarray  # [B] float64

    @classmethod
    def fit(cls, target_obs: np.ndarray) -> TargetFrame:
        """Frame of each scene from its target history ``[B, T_obs, 2]`` (world, float64)."""
        obs = np.asarray(target_obs, dtype=np.float64)
        origin = obs[:, -1, :].copy()
        first = obs[:, 0, :] - origin
        stationary = np.hypot(first[:, 0], first[:, 1]) < STATIONARY_EPS
        theta = np.where(stationary, 0.0, np.arctan2(first[:, 1], first[:, 0]))
        return cls(origin, np.cos(theta), np.sin(theta))

    def _broadcast(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        extra = (1,) * (points.ndim - 2)
        shape = (self.origin.shape[0],) + extra
        return (self.origin.reshape(shape + (2,)), self.cos.reshape(shape),
                self.sin.reshape(shape))

    def forward(self, points: np.ndarray) -> np.ndarray:
        """World ``[B, ..., 2]`` to target frame (float64)."""
        origin, c, s = self._broadcast(points)
        d = np.asarray(points, dtype=np.float64) - origin
        out = np.empty_like(d)  # filled in place: no stack of temporaries on the batch-1 path
        out[..., 0] = c * d[..., 0] + s * d[..., 1]
        out[..., 1] = -s * d[..., 0] + c * d[..., 1]
        return out

    def inverse(self, points: np.ndarray) -> np.ndarray:
        """Target frame ``[B, ..., 2]`` back to world (float64)."""
        origin, c, s = self._broadcast(points)
        q = np.asarray(points, dtype=np.float64)
        out = np.empty(q.shape)
        out[..., 0] = c * q[..., 0] - s * q[..., 1]
        out[..., 1] = s * q[..., 0] + c * q[..., 1]
        out += origin
        return out

    def __getitem__(self, index) -> TargetFrame:
        return TargetFrame(self.origin[index], self.cos[index], self.sin[index])
