"""What a `Predictor` returns: world-frame predictions, track results and tensor descriptions."""
from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gcf_rt.grid import grid_times

if TYPE_CHECKING:
    import onnxruntime as ort

# What made a prediction row: the model, or the constant-velocity fallback of a frame budget.
SOURCE_MODEL, SOURCE_CONSTANT_VELOCITY = 0, 1
SOURCES = ("model", "constant-velocity")


@dataclass(frozen=True)
class TensorInfo:
    """Name, shape (ints, or strings for dynamic axes) and element type of a model input/output."""

    name: str
    shape: tuple[int | str, ...]
    dtype: str

    @classmethod
    def of(cls, arg: ort.NodeArg) -> TensorInfo:
        dtype = arg.type.removeprefix("tensor(").removesuffix(")")
        return cls(arg.name, tuple(arg.shape), "float32" if dtype == "float" else dtype)


@dataclass(frozen=True)
class Provenance:
    """Which model made a prediction file, so that a user can tell two files apart even when a
    name was re-trained: the name or path it was asked for, the SHA-256 of the ONNX file, the
    checkpoint it was exported from, and the runtime's package version."""

    model: str
    model_sha256: str
    checkpoint_sha256: str
    package_version: str

    def to_dict(self) -> dict[str, str]:
        return {"model": self.model, "model_sha256": self.model_sha256,
                "checkpoint_sha256": self.checkpoint_sha256,
                "package_version": self.package_version}


@dataclass(frozen=True, eq=False)  # arrays: compare fields explicitly
class Prediction:
    """World-frame predictions for B scenes, modes ranked by probability (rank 0 = most probable).

    ``trajectories`` [B, k, T_pred, 2] float64 metres; ``probabilities`` [B, k] float64 summing
    to 1; ``mode_indices`` [B, k] int64, the model's own mode ids (-1 for a mode no model
    made). When built from scenes (tracks), ``agent`` [B] indexes ``agent_names`` and ``step``
    [B] is the grid step of the last observation (t0 = time_origin + step * dt seconds); for plain
    arrays all three are None. ``headings`` [B, k, T_pred] (radians, world frame, from +x towards
    +y) is each point's direction of travel (`gcf_rt.heading`). ``source`` [B] says what made each
    row: `SOURCE_MODEL`, or `SOURCE_CONSTANT_VELOCITY` for an agent a frame budget left out.
    """

    trajectories: np.ndarray
    probabilities: np.ndarray
    mode_indices: np.ndarray
    dt: float
    agent: np.ndarray | None = None
    step: np.ndarray | None = None
    agent_names: np.ndarray | None = None
    time_origin: float = 0.0
    headings: np.ndarray | None = None
    source: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.source is None:  # every row the model's unless said otherwise
            object.__setattr__(self, "source", np.zeros(len(self), dtype=np.int8))

    def __len__(self) -> int:
        return int(self.trajectories.shape[0])

    @property
    def t0(self) -> np.ndarray | None:
        """Time of each scene's last observation, seconds."""
        return None if self.step is None else grid_times(self.step, self.dt, self.time_origin)

    @property
    def source_names(self) -> np.ndarray:
        """`source` as words: "model" or "constant-velocity"."""
        return np.asarray(SOURCES, dtype=object)[self.source]

    @property
    def agent_ids(self) -> np.ndarray | None:
        """Each scene's target id as written in the source."""
        return None if self.agent is None else self.agent_names[self.agent]

    def take(self, index: np.ndarray | slice) -> Prediction:
        """The scenes at ``index``."""
        pick = lambda a: None if a is None else a[index]  # noqa: E731
        return Prediction(self.trajectories[index], self.probabilities[index],
                          self.mode_indices[index], self.dt, pick(self.agent), pick(self.step),
                          self.agent_names, self.time_origin, pick(self.headings),
                          self.source[index])

    @staticmethod
    def concat(parts: Sequence[Prediction]) -> Prediction:
        """Join predictions of the same model and agent names."""
        first = parts[0]
        join = lambda name: (None if getattr(first, name) is None  # noqa: E731
                             else np.concatenate([getattr(p, name) for p in parts]))
        return Prediction(join("trajectories"), join("probabilities"), join("mode_indices"),
                          first.dt, join("agent"), join("step"), first.agent_names,
                          first.time_origin, join("headings"), join("source"))


@dataclass(frozen=True)
class TrackStream:
    """`Predictor.stream_tracks` result: predictions block by block (each in step, then agent
    order; blocks in step order), and the agents left out for too little history."""

    blocks: Iterator[Prediction]
    skipped_agents: tuple[str, ...]
    n_blocks: int  # how many `blocks` yields, for a progress bar


@dataclass(frozen=True, eq=False)  # arrays: compare fields explicitly
class TrackPrediction:
    """`Predictor.predict_tracks` result: the predictions, and the agents left out for too little
    history (ids as written in the source)."""

    prediction: Prediction
    skipped_agents: tuple[str, ...]

    @property
    def n_skipped(self) -> int:
        return len(self.skipped_agents)
