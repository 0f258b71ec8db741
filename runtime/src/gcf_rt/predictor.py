"""`Predictor`: one onnxruntime session over a gcf export; world-frame scenes in and out."""
from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import onnxruntime as ort

from gcf_rt.errors import GcfError
from gcf_rt.metadata import ModelMetadata, read_metadata
from gcf_rt.scene import Scenes, assemble, build_scenes, empty_scenes, normalize, select_neighbors
from gcf_rt.tracks import MAX_TIME_S, GridTracks, TrackTable, grid_steps, resample

if TYPE_CHECKING:  # gcf_rt.explain builds on this module
    from gcf_rt.explain import Explanation

log = logging.getLogger(__name__)

SHIPPED_MODEL = "gcf_synth.onnx"
INPUT_NAMES = ("target_obs", "neighbor_obs", "neighbor_mask")
# A model exported with attention has more outputs after these; predict never asks for them.
OUTPUT_NAMES = ("trajectories", "probabilities", "mode_indices")
DEFAULT_MAX_BATCH = 256

# Session defaults, kept here alone so that a latency study changes them in one place.
GRAPH_OPTIMIZATION = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
EXECUTION_MODE = ort.ExecutionMode.ORT_SEQUENTIAL
DEFAULT_PROVIDERS = ("CPUExecutionProvider",)


def quiet_overflow() -> np.errstate:
    """Silence numpy overflow warnings: far-out coordinates overflow to inf, which is harmless
    (an infinite distance makes no neighbour) or refused by the finiteness checks (GcfError)."""
    return np.errstate(over="ignore", invalid="ignore")


def session_options(threads: int | None = None) -> ort.SessionOptions:
    """The options every `Predictor` session is built with; ``threads`` sets intra-op threads."""
    options = ort.SessionOptions()
    options.graph_optimization_level = GRAPH_OPTIMIZATION
    options.execution_mode = EXECUTION_MODE
    if threads is not None:
        if threads < 1:
            raise GcfError(f"threads must be at least 1, got {threads}")
        options.intra_op_num_threads = threads
    return options


@dataclass(frozen=True)
class TensorInfo:
    """Name, shape (ints, or strings for dynamic axes) and element type of a model input/output."""

    name: str
    shape: tuple[int | str, ...]
    dtype: str


@dataclass(frozen=True, eq=False)  # arrays: compare fields explicitly
class Prediction:
    """World-frame predictions for B scenes, modes ranked by probability (rank 0 = most probable).

    ``trajectories`` [B, k, T_pred, 2] float64 metres; ``probabilities`` [B, k] float64 summing
    to 1; ``mode_indices`` [B, k] int64, the model's own mode ids. When built from scenes (tracks),
    ``agent`` [B] indexes ``agent_names`` and ``step`` [B] is the grid step of the last observation
    (t0 = step * dt seconds); for plain arrays all three are None.
    """

    trajectories: np.ndarray
    probabilities: np.ndarray
    mode_indices: np.ndarray
    dt: float
    agent: np.ndarray | None = None
    step: np.ndarray | None = None
    agent_names: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.trajectories.shape[0])

    @property
    def t0(self) -> np.ndarray | None:
        """Time of each scene's last observation, seconds."""
        return None if self.step is None else self.step * self.dt

    @property
    def agent_ids(self) -> np.ndarray | None:
        """Each scene's target id as written in the source."""
        return None if self.agent is None else self.agent_names[self.agent]

    @staticmethod
    def concat(parts: Sequence[Prediction]) -> Prediction:
        """Join predictions of the same model and agent names."""
        first = parts[0]
        join = lambda name: (None if getattr(first, name) is None  # noqa: E731
                             else np.concatenate([getattr(p, name) for p in parts]))
        return Prediction(join("trajectories"), join("probabilities"), join("mode_indices"),
                          first.dt, join("agent"), join("step"), first.agent_names)


@dataclass(frozen=True)
class TrackStream:
    """`Predictor.stream_tracks` result: predictions block by block (each in step, then agent
    order; blocks in step order), and the agents left out for too little history."""

    blocks: Iterator[Prediction]
    skipped_agents: tuple[str, ...]


@dataclass(frozen=True, eq=False)  # arrays: compare fields explicitly
class TrackPrediction:
    """`Predictor.predict_tracks` result: the predictions, and the agents left out for too little
    history (ids as written in the source)."""

    prediction: Prediction
    skipped_agents: tuple[str, ...]

    @property
    def n_skipped(self) -> int:
        return len(self.skipped_agents)


class Predictor:
    """A gcf ONNX export ready to predict, world frame in and out.

    Holds one onnxruntime session and the model's metadata, both fixed after loading, so one
    instance serves concurrent `predict` calls from several threads.
    """

    def __init__(self, model: str | Path | None = None, threads: int | None = None, *,
                 providers: Sequence[str] = DEFAULT_PROVIDERS,
                 max_batch: int = DEFAULT_MAX_BATCH) -> None:
        if max_batch < 1:
            raise GcfError(f"max_batch must be at least 1, got {max_batch}")
        self.max_batch = max_batch
        if model is None:
            with resources.as_file(resources.files("gcf_rt") / "models" / SHIPPED_MODEL) as path:
                self.model_path = str(path)
                self.metadata, self._session = _open(path, threads, providers)
        else:
            self.model_path = str(model)
            self.metadata, self._session = _open(Path(model), threads, providers)

    @property
    def inputs(self) -> tuple[TensorInfo, ...]:
        return tuple(_tensor_info(arg) for arg in self._session.get_inputs())

    @property
    def outputs(self) -> tuple[TensorInfo, ...]:
        return tuple(_tensor_info(arg) for arg in self._session.get_outputs())

    @property
    def providers(self) -> list[str]:
        """Execution providers the session actually runs on, in priority order."""
        return self._session.get_providers()

    @property
    def attention_names(self) -> tuple[str, ...]:
        """The attention maps a ``--with-attention`` export outputs after the contract's three;
        empty for a plain export."""
        return tuple(arg.name for arg in self._session.get_outputs()[len(OUTPUT_NAMES):])

    def predict(self, scenes: Scenes | np.ndarray, neighbors: np.ndarray | None = None,
                neighbor_mask: np.ndarray | None = None, *, top_k: int | None = None) -> Prediction:
        """Predict a batch of world-frame scenes.

        ``scenes`` is a `Scenes` batch, or plain target histories [B, T_obs, 2] with optional
        neighbour histories [B, M, T_obs, 2] (other agents only) and mask [B, M]; neighbours of
        plain arrays are selected and padded as in `scenes_from_arrays`. ``top_k`` (at most the
        model's) keeps the k most probable modes and renormalises their probabilities.
        """
        from_arrays = not isinstance(scenes, Scenes)
        if from_arrays:
            scenes = self.scenes_from_arrays(scenes, neighbors, neighbor_mask)
        elif neighbors is not None or neighbor_mask is not None:
            raise GcfError("neighbours come inside a Scenes batch; pass them only with plain "
                           "target arrays")
        return self._predict(scenes, top_k, (), with_ids=not from_arrays)[0]

    def explain(self, scenes: Scenes, *, top_k: int | None = None) -> Explanation:
        """`predict` a `Scenes` batch and keep the attention maps behind each prediction.

        Needs an export made with ``--with-attention``; see `gcf_rt.explain.Explanation`.
        """
        from gcf_rt.explain import Explanation, require_attention

        require_attention(self)
        if len(scenes) == 0:
            raise GcfError("no scenes to explain")
        prediction, maps = self._predict(scenes, top_k, self.attention_names, with_ids=True)
        return Explanation.from_outputs(prediction, scenes, maps, self.metadata)

    def _predict(self, scenes: Scenes, top_k: int | None, attention: Sequence[str], *,
                 with_ids: bool) -> tuple[Prediction, dict[str, np.ndarray]]:
        """Run checked scenes in chunks of ``max_batch``; also fetch the ``attention`` outputs,
        raw (all of the model's top-k rows)."""
        self._check_scenes(scenes)
        k = self._top_k(top_k)
        n = len(scenes)
        trajectories = np.empty((n, k, self.metadata.t_pred, 2))
        probabilities = np.empty((n, k))
        modes = np.empty((n, k), dtype=np.int64)
        chunks = []
        with quiet_overflow():
            for lo in range(0, n, self.max_batch):
                rows = slice(lo, lo + self.max_batch)
                trajectories[rows], probabilities[rows], modes[rows], maps = self._run(
                    scenes.take(rows), k, attention)
                chunks.append(maps)
        maps = {name: np.concatenate([chunk[i] for chunk in chunks])
                for i, name in enumerate(attention)}
        if not with_ids or (scenes.agent < 0).any():  # no agent ids to report
            return Prediction(trajectories, probabilities, modes, self.metadata.dt), maps
        return Prediction(trajectories, probabilities, modes, self.metadata.dt, scenes.agent,
                          scenes.step, scenes.agent_names), maps

    def scenes_from_arrays(self, target_obs: np.ndarray, neighbors: np.ndarray | None = None,
                           neighbor_mask: np.ndarray | None = None) -> Scenes:
        """World-frame `Scenes` from plain arrays, choosing each target's neighbours among its own
        candidates with `select_neighbors` (nearest first within the model's radius)."""
        spec = self.metadata.spec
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
        _require_finite(target_obs, "target histories")
        _require_finite(neighbors[mask], "neighbour histories")
        if n == 0:
            return empty_scenes(spec, np.array([], dtype=str))
        slots = np.zeros((n, spec.n_max, spec.t_obs, 2))
        slot_mask = np.zeros((n, spec.n_max), dtype=bool)
        dropped = np.zeros(n, dtype=np.int64)
        no_self = np.array([-1])
        with quiet_overflow():
            for b in range(n):  # each target has its own candidates
                target, candidates = target_obs[b:b + 1], neighbors[b][mask[b]]
                chosen, n_dropped = select_neighbors(target, candidates, no_self, spec)
                slots[b:b + 1], slot_mask[b:b + 1] = assemble(target, candidates, chosen, spec)
                dropped[b] = n_dropped[0]
        unknown = np.full(n, -1, dtype=np.int64)
        return Scenes(target_obs, slots, slot_mask, None, unknown,
                      np.full((n, spec.n_max), -1, dtype=np.int64), unknown, dropped,
                      np.array([], dtype=str))

    def predict_tracks(self, tracks: TrackTable, at: float | None = None,
                       top_k: int | None = None, *, dt_in: float | None = None) -> TrackPrediction:
        """Resample a track table to the model step and predict every agent with enough history.

        ``at`` (seconds, on the model grid) predicts only from that time; by default every grid
        step is used. ``dt_in`` is the input sampling interval, inferred when None. Agents that
        never have T_obs consecutive grid steps (or, with ``at``, are present then without enough
        history) are skipped and returned by id. `stream_tracks` gives the same block by block.
        """
        stream = self.stream_tracks(tracks, at, top_k, dt_in=dt_in)
        parts = list(stream.blocks) or [self.predict(empty_scenes(self.metadata.spec,
                                                                  tracks.agent_names), top_k=top_k)]
        return TrackPrediction(Prediction.concat(parts), stream.skipped_agents)

    def stream_tracks(self, tracks: TrackTable, at: float | None = None,
                      top_k: int | None = None, *, dt_in: float | None = None) -> TrackStream:
        """`predict_tracks` one block of about ``max_batch`` scenes at a time, in step order: the
        input is checked now, each block is built and predicted only when the iteration asks."""
        spec = self.metadata.spec
        grid = resample(tracks, spec.dt, dt_in=dt_in)
        steps = None if at is None else np.array([grid_step(at, spec.dt)])
        self._top_k(top_k)
        skipped = _short_history_agents(grid, spec.t_obs, None if steps is None else steps[0])
        blocks = _step_blocks(grid, spec.t_obs, steps, self.max_batch)
        return TrackStream(self._predict_blocks(grid, blocks, top_k),
                           tuple(str(name) for name in grid.agent_names[skipped]))

    def _predict_blocks(self, grid: GridTracks, blocks: list[np.ndarray],
                        top_k: int | None) -> Iterator[Prediction]:
        for block in blocks:
            with quiet_overflow():
                prediction = self.predict(build_scenes(grid, self.metadata.spec, steps=block),
                                          top_k=top_k)
            yield prediction

    def _top_k(self, top_k: int | None) -> int:
        if top_k is None:
            return self.metadata.top_k
        if not 1 <= top_k <= self.metadata.top_k:
            raise GcfError(f"top_k must be between 1 and the model's {self.metadata.top_k}, "
                           f"got {top_k}")
        return top_k

    def _check_scenes(self, scenes: Scenes) -> None:
        spec = self.metadata.spec
        n = len(scenes)
        expected = {"target_obs": (n, spec.t_obs, 2),
                    "neighbor_obs": (n, spec.n_max, spec.t_obs, 2),
                    "neighbor_mask": (n, spec.n_max)}
        for name, shape in expected.items():
            if getattr(scenes, name).shape != shape:
                raise GcfError(f"scenes.{name} must be {list(shape)} for this model, got "
                               f"{list(getattr(scenes, name).shape)}")
        _require_finite(scenes.target_obs, "target histories")
        _require_finite(scenes.neighbor_obs[scenes.neighbor_mask.astype(bool)],
                        "neighbour histories")

    def _run(self, scenes: Scenes, k: int, attention: Sequence[str]
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
        """One session run: normalise, infer, keep the first k modes, back to the world frame;
        the ``attention`` outputs come back as the model wrote them."""
        if len(scenes) == 0:
            t_pred = self.metadata.t_pred
            return (np.zeros((0, k, t_pred, 2)), np.zeros((0, k)), np.zeros((0, k), np.int64),
                    [])
        dt = self.metadata.dt
        inputs = normalize(scenes)
        feed = {"target_obs": inputs.target_obs, "neighbor_obs": inputs.neighbor_obs,
                "neighbor_mask": inputs.neighbor_mask.astype(bool)}
        # Far-out histories can overflow float32 in the target frame; refuse rather than guess.
        for name in ("target_obs", "neighbor_obs"):
            _require_finite(feed[name], f"{name} in the target frame (float32)", scenes, dt)
        trajectories, probabilities, modes, *maps = self._session.run(
            [*OUTPUT_NAMES, *attention], feed)
        if trajectories.shape[1] < k:
            raise GcfError(f"model returned {trajectories.shape[1]} modes, metadata promises "
                           f"{self.metadata.top_k}", path=self.model_path)
        _require_finite(trajectories, "model trajectories", scenes, dt)
        _require_finite(probabilities, "model probabilities", scenes, dt)
        probabilities = probabilities[:, :k].astype(np.float64)
        probabilities /= probabilities.sum(axis=1, keepdims=True)
        return inputs.frame.inverse(trajectories[:, :k]), probabilities, modes[:, :k], maps


def _open(path: Path, threads: int | None,
          providers: Sequence[str]) -> tuple[ModelMetadata, ort.InferenceSession]:
    """Metadata (checked first, so a foreign file fails fast) and the inference session."""
    if not path.is_file():
        raise GcfError("no such model file", path=str(path))
    metadata = read_metadata(str(path))
    available = ort.get_available_providers()
    usable = [p for p in providers if p in available]
    try:
        session = ort.InferenceSession(str(path), session_options(threads),
                                       providers=usable or list(DEFAULT_PROVIDERS))
    except Exception as err:  # onnxruntime raises several unrelated types for a bad file
        raise GcfError(f"cannot load ONNX model: {str(err).splitlines()[0]}", path=str(path)) \
            from None
    fallen = [p for p in providers if p not in session.get_providers()]
    if fallen:
        log.warning("execution providers %s are not usable here; running on %s", fallen,
                    session.get_providers())
    _check_io(session, metadata, str(path))
    return metadata, session


def _check_io(session: ort.InferenceSession, metadata: ModelMetadata, source: str) -> None:
    """Refuse a model whose inputs/outputs differ from the export contract or its own metadata."""
    inputs = {arg.name: arg for arg in session.get_inputs()}
    outputs = [arg.name for arg in session.get_outputs()]
    if set(inputs) != set(INPUT_NAMES) or tuple(outputs[:len(OUTPUT_NAMES)]) != OUTPUT_NAMES:
        raise GcfError(f"model I/O {sorted(inputs)} -> {outputs} is not the gcf contract "
                       f"{list(INPUT_NAMES)} -> {list(OUTPUT_NAMES)}", path=source)
    expected = {"target_obs": (metadata.t_obs, 2),
                "neighbor_obs": (metadata.n_max, metadata.t_obs, 2),
                "neighbor_mask": (metadata.n_max,)}
    for name, dims in expected.items():
        shape = tuple(inputs[name].shape[1:])
        fixed_mismatch = any(isinstance(d, int) and d != e for d, e in zip(shape, dims))
        if len(shape) != len(dims) or fixed_mismatch:
            raise GcfError(f"input {name} has shape {inputs[name].shape}, metadata implies "
                           f"[B, {', '.join(map(str, dims))}]", path=source)


def _tensor_info(arg: ort.NodeArg) -> TensorInfo:
    dtype = arg.type.removeprefix("tensor(").removesuffix(")")
    return TensorInfo(arg.name, tuple(arg.shape), "float32" if dtype == "float" else dtype)


def _require_finite(values: np.ndarray, what: str, scenes: Scenes | None = None,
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


def grid_step(at: float, dt: float) -> int:
    """The grid step of time ``at`` (seconds); refuse a time between grid points."""
    steps = grid_steps(at, at, dt) if abs(at) <= MAX_TIME_S else range(0)  # NaN too
    if len(steps) != 1:
        raise GcfError(f"prediction time {at:g} s is not on the model grid (multiples of {dt:g} s)",
                       field="at")
    return steps[0]


def _step_blocks(grid: GridTracks, t_obs: int, steps: np.ndarray | None,
                 limit: int) -> list[np.ndarray]:
    """Last-observation steps that have scenes (all, or those of ``steps``), split so that each
    block holds about ``limit`` scenes: scenes are built block by block, keeping memory bounded
    on long recordings. Only covered steps are listed, however far apart the tracks lie in time."""
    long = np.flatnonzero(grid.length >= t_obs)
    # A segment gives one scene per step from its T_obs-th point to its end.
    covered = [np.arange(grid.start[s] + t_obs - 1, grid.end[s] + 1) for s in long]
    have, count = np.unique(np.concatenate(covered) if covered else np.zeros(0, dtype=np.int64),
                            return_counts=True)
    if steps is not None:
        wanted = np.isin(have, steps)
        have, count = have[wanted], count[wanted]
    if have.size == 0:
        return []
    block = (np.cumsum(count) - count) // limit
    return np.split(have, np.flatnonzero(np.diff(block)) + 1)


def _short_history_agents(grid: GridTracks, t_obs: int, step: int | None) -> np.ndarray:
    """Agent codes with too little history: never T_obs consecutive grid steps, or (at ``step``)
    present then but with fewer than T_obs steps behind them."""
    every_agent = np.arange(len(grid.agent_names))
    if step is None:
        return np.setdiff1d(every_agent, grid.agent[grid.length >= t_obs])
    present = (grid.start <= step) & (grid.end >= step)
    return np.unique(grid.agent[present & (grid.start > step - t_obs + 1)])
