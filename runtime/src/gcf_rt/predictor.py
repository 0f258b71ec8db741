"""`Predictor`: one onnxruntime session over a gcf export; world-frame scenes in and out."""
from __future__ import annotations

import hashlib
from collections.abc import Iterator, Sequence
from functools import cached_property
from pathlib import Path

import numpy as np

from gcf_rt.contract import (NEIGHBOR_OBS, OUTPUT_NAMES, TARGET_OBS, check_top_k, input_shapes,
                             model_feed)
from gcf_rt.errors import GcfError, one_line
from gcf_rt.explain import Explanation, explain
from gcf_rt.grid import (GridTracks, SceneBlock, prediction_time, resample, short_history_agents,
                         step_blocks)
from gcf_rt.heading import path_headings
from gcf_rt.registry import DEFAULT_MODEL, resolve_model
from gcf_rt.results import Prediction, Provenance, TensorInfo, TrackPrediction, TrackStream
from gcf_rt.scene import (Scenes, _where, build_scenes, empty_scenes, normalize, quiet_overflow,
                          require_finite, scenes_from_arrays)
from gcf_rt.session import DEFAULT_ARENA, DEFAULT_PROVIDERS, Arena, open_model, run_options
from gcf_rt.tracks import TrackTable
from gcf_rt.version import __version__

# Scenes per block and per session run. onnxruntime's arena grows ~0.8 MB per scene of one run,
# so 64 keeps a run near 50 MB (256 needed 200 MB) at the same throughput; the C++ Options
# default is the same, so both runtimes feed onnxruntime the same batches.
DEFAULT_MAX_BATCH = 64
# The float64 neighbour histories of one block (and their target-frame copies) stay within this:
# a model of a large N_max predicts a crowd a slice of agents at a time.
BLOCK_BYTES = 64 << 20
# A top-k of a softmax sums to at most 1; float32 rounding stays far below this slack.
DISTRIBUTION_SLACK = 1e-3


class Predictor:
    """A gcf ONNX export ready to predict, world frame in and out.

    ``model`` is an ONNX file or a registered name (`gcf_rt.registry`: ``"highway"``,
    ``"pedestrian"``, ``"highway-int8"``...); None is the default ``"highway"``. Holds one
    onnxruntime session and the model's metadata, both fixed after loading, so one
    instance serves concurrent `predict` calls from several threads.
    """

    def __init__(self, model: str | Path | None = None, threads: int | None = None, *,
                 providers: Sequence[str] = DEFAULT_PROVIDERS,
                 max_batch: int = DEFAULT_MAX_BATCH, arena: Arena | str = DEFAULT_ARENA) -> None:
        if max_batch < 1:
            raise GcfError(f"max_batch must be at least 1, got {max_batch}")
        self.max_batch = max_batch
        self._run_options = run_options(arena)
        path = resolve_model(model)
        self.model_name = DEFAULT_MODEL if model is None else str(model)  # as asked for
        self.model_path = str(path)
        self.metadata, self._session, run_limit = open_model(path, threads, providers, arena)
        self._run_batch = run_limit or max_batch  # scenes per session run

    @cached_property
    def provenance(self) -> Provenance:
        """What a prediction file says made it (`Provenance`): the file's SHA-256 is read once."""
        digest = hashlib.sha256(Path(self.model_path).read_bytes()).hexdigest()
        return Provenance(self.model_name, digest, self.metadata.checkpoint_sha256, __version__)

    @property
    def inputs(self) -> tuple[TensorInfo, ...]:
        return tuple(TensorInfo.of(arg) for arg in self._session.get_inputs())

    @property
    def outputs(self) -> tuple[TensorInfo, ...]:
        return tuple(TensorInfo.of(arg) for arg in self._session.get_outputs())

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
        if isinstance(scenes, Scenes):
            if neighbors is not None or neighbor_mask is not None:
                raise GcfError("neighbours come inside a Scenes batch; pass them only with plain "
                               "target arrays")
            self._check_scenes(scenes)
            return self._predict(scenes, top_k, (), with_ids=True)[0]
        # Scenes built here have the model's shapes and were checked finite as they were built.
        return self._predict(self.scenes_from_arrays(scenes, neighbors, neighbor_mask), top_k,
                             (), with_ids=False)[0]

    def predict_with_outputs(self, scenes: Scenes, outputs: Sequence[str], *,
                             top_k: int | None = None) -> tuple[Prediction, dict[str, np.ndarray]]:
        """`predict` a `Scenes` batch and also fetch the named extra ``outputs`` (such as the
        attention maps of `attention_names`), raw: all of the model's top-k rows."""
        self._check_scenes(scenes)
        return self._predict(scenes, top_k, outputs, with_ids=True)

    def explain(self, scenes: Scenes, *, top_k: int | None = None) -> Explanation:
        """`predict` a `Scenes` batch and keep the attention maps behind each prediction.

        Needs an export made with ``--with-attention``; see `gcf_rt.explain.Explanation`.
        """
        return explain(self, scenes, top_k=top_k)

    def scenes_from_arrays(self, target_obs: np.ndarray, neighbors: np.ndarray | None = None,
                           neighbor_mask: np.ndarray | None = None) -> Scenes:
        """World-frame `Scenes` from plain arrays, choosing each target's neighbours among its own
        candidates with `select_neighbors` (nearest first within the model's radius)."""
        return scenes_from_arrays(self.metadata.spec, target_obs, neighbors, neighbor_mask)

    def predict_tracks(self, tracks: TrackTable, at: float | None = None,
                       top_k: int | None = None, *, dt_in: float | None = None) -> TrackPrediction:
        """Resample a track table to the model step and predict every agent with enough history.

        ``at`` (seconds, any time) predicts only from that instant: each history is the track
        resampled at ``at - (T_obs - 1) * dt, ..., at`` and the neighbours are the agents present
        over that window. By default every step of the grid ``n * dt`` is used. ``dt_in`` is
        the input sampling interval, inferred when None. Agents that never have T_obs
        consecutive grid steps (or, with ``at``, are present then without enough history) are
        skipped and returned by id. `stream_tracks` gives the same block by block.
        """
        stream = self.stream_tracks(tracks, at, top_k, dt_in=dt_in)
        empty = empty_scenes(self.metadata.spec, tracks.agent_names,
                             time_origin=0.0 if at is None else prediction_time(at))
        parts = list(stream.blocks) or [self.predict(empty, top_k=top_k)]
        return TrackPrediction(Prediction.concat(parts), stream.skipped_agents)

    def stream_tracks(self, tracks: TrackTable, at: float | None = None,
                      top_k: int | None = None, *, dt_in: float | None = None) -> TrackStream:
        """`predict_tracks` one block of about ``max_batch`` scenes at a time, in step order: the
        input is checked now, each block is built and predicted only when the iteration asks, so
        memory is bounded by a block, not by the recording."""
        spec = self.metadata.spec
        origin = 0.0 if at is None else prediction_time(at)
        grid = resample(tracks, spec.dt, dt_in=dt_in, time_origin=origin)
        steps = None if at is None else np.array([0])  # the grid is anchored at `at`
        self._top_k(top_k)
        skipped = short_history_agents(grid, spec.t_obs, None if steps is None else steps[0])
        blocks = step_blocks(grid, spec.t_obs, steps, self.block_scenes)
        return TrackStream(self._predict_blocks(grid, blocks, top_k),
                           tuple(str(name) for name in grid.agent_names[skipped]), len(blocks))

    @property
    def block_scenes(self) -> int:
        """Scenes per block of `stream_tracks`: `max_batch`, fewer where the model's N_max would
        make a block's neighbour histories outgrow `BLOCK_BYTES`."""
        spec = self.metadata.spec
        per_scene = spec.n_max * spec.t_obs * 2 * np.dtype(np.float64).itemsize
        return max(1, min(self.max_batch, BLOCK_BYTES // per_scene))

    def _predict_blocks(self, grid: GridTracks, blocks: list[SceneBlock],
                        top_k: int | None) -> Iterator[Prediction]:
        for block in blocks:
            with quiet_overflow():
                scenes = build_scenes(grid, self.metadata.spec, steps=block.steps,
                                      target_slice=block.targets)
                prediction = self.predict(scenes, top_k=top_k)
            yield prediction

    def _predict(self, scenes: Scenes, top_k: int | None, extra: Sequence[str], *,
                 with_ids: bool) -> tuple[Prediction, dict[str, np.ndarray]]:
        """Run checked scenes in chunks of ``max_batch``; also fetch the ``extra`` outputs."""
        k = self._top_k(top_k)
        n = len(scenes)
        with quiet_overflow():
            if n <= self._run_batch:  # one run (batch 1 among them): its arrays as they come
                trajectories, probabilities, modes, chunk = self._run(scenes, k, extra)
                maps = dict(zip(extra, chunk))
            else:
                trajectories, probabilities, modes, maps = self._run_chunks(scenes, k, extra)
        headings = path_headings(scenes.target_obs, trajectories)
        if not with_ids or (scenes.agent < 0).any():  # no agent ids to report
            return Prediction(trajectories, probabilities, modes, self.metadata.dt,
                              headings=headings), maps
        return Prediction(trajectories, probabilities, modes, self.metadata.dt, scenes.agent,
                          scenes.step, scenes.agent_names, scenes.time_origin, headings), maps

    def _run_chunks(self, scenes: Scenes, k: int, extra: Sequence[str]
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        n = len(scenes)
        trajectories = np.empty((n, k, self.metadata.t_pred, 2))
        probabilities = np.empty((n, k))
        modes = np.empty((n, k), dtype=np.int64)
        chunks = []
        for lo in range(0, n, self._run_batch):
            rows = slice(lo, lo + self._run_batch)
            trajectories[rows], probabilities[rows], modes[rows], maps = self._run(
                scenes.take(rows), k, extra)
            chunks.append(maps)
        return trajectories, probabilities, modes, {
            name: np.concatenate([chunk[i] for chunk in chunks]) for i, name in enumerate(extra)}

    def _check_outputs(self, n: int, k: int, trajectories: np.ndarray, probabilities: np.ndarray,
                       modes: np.ndarray) -> None:
        """Refuse outputs of another shape than the inputs imply: one row per scene given (never
        one scene's answer spread over the others), at least k modes of t_pred points."""
        t_pred = self.metadata.t_pred
        modes_out = trajectories.shape[1] if trajectories.ndim == 4 else 0
        if trajectories.ndim == 4 and modes_out < k:
            raise GcfError(f"model returned {modes_out} modes, metadata promises "
                           f"{self.metadata.top_k}", path=self.model_path)
        want = {"trajectories": (trajectories, (n, modes_out, t_pred, 2)),
                "probabilities": (probabilities, (n, modes_out)),
                "mode_indices": (modes, (n, modes_out))}
        for name, (array, shape) in want.items():
            if array.shape != shape:
                raise GcfError(f"model output {name} is {list(array.shape)} for {n} scenes; the "
                               f"contract needs {list(shape)}", path=self.model_path)

    def resolve_top_k(self, top_k: int | None) -> int:
        """The modes a prediction keeps: ``top_k`` if valid (1..the model's), else GcfError;
        the model's own top-k for None."""
        return self._top_k(top_k)

    def _top_k(self, top_k: int | None) -> int:
        if top_k is None:
            return self.metadata.top_k
        check_top_k(top_k, self.metadata.top_k,
                    "top_k must be between 1 and the model's {limit}, got {top_k}")
        return top_k

    def _check_scenes(self, scenes: Scenes) -> None:
        spec = self.metadata.spec
        n = len(scenes)
        for name, dims in input_shapes(spec.t_obs, spec.n_max).items():
            shape = (n, *dims)
            if getattr(scenes, name).shape != shape:
                raise GcfError(f"scenes.{name} must be {list(shape)} for this model, got "
                               f"{list(getattr(scenes, name).shape)}")
        require_finite(scenes.target_obs, "target histories")
        require_finite(scenes.neighbor_obs[scenes.neighbor_mask.astype(bool)],
                       "neighbour histories")

    def _run(self, scenes: Scenes, k: int, extra: Sequence[str]
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
        """One session run: normalise, infer, keep the first k modes, back to the world frame;
        the ``extra`` outputs come back as the model wrote them."""
        if len(scenes) == 0:
            t_pred = self.metadata.t_pred
            return (np.zeros((0, k, t_pred, 2)), np.zeros((0, k)), np.zeros((0, k), np.int64),
                    [])
        dt = self.metadata.dt
        inputs = normalize(scenes)
        feed = model_feed(inputs)
        # Far-out histories can overflow float32 in the target frame; refuse rather than guess.
        for name in (TARGET_OBS, NEIGHBOR_OBS):
            require_finite(feed[name], f"{name} in the target frame (float32)", scenes, dt)
        try:
            trajectories, probabilities, modes, *maps = self._session.run(
                [*OUTPUT_NAMES, *extra], feed, self._run_options)
        except MemoryError:
            raise
        except Exception as err:  # onnxruntime's own types: Fail, RuntimeException, ...
            # most often an allocation the model's sizes (N_max, batch) cannot get
            raise GcfError(f"onnxruntime could not run a batch of {len(scenes)} scenes: "
                           f"{one_line(str(err))}", path=self.model_path) from None
        self._check_outputs(len(scenes), k, trajectories, probabilities, modes)
        require_finite(trajectories, "model trajectories", scenes, dt)
        require_finite(probabilities, "model probabilities", scenes, dt)
        require_distribution(probabilities, scenes, dt)
        probabilities = probabilities[:, :k].astype(np.float64)
        probabilities /= probabilities.sum(axis=1, keepdims=True)
        return inputs.frame.inverse(trajectories[:, :k]), probabilities, modes[:, :k], maps


def require_distribution(probabilities: np.ndarray, scenes: Scenes, dt: float) -> None:
    """Refuse model probabilities [B, K] (finite) that are no top of a distribution: each in
    [0, 1], summing to at most 1, and not all zero (renormalising them would divide by 0)."""
    total = probabilities.astype(np.float64).sum(axis=1)
    bad = ((probabilities < 0) | (probabilities > 1)).any(axis=1)
    bad |= (total > 1 + DISTRIBUTION_SLACK) | (probabilities[:, 0] <= 0)
    if bad.any():
        raise GcfError("model probabilities are not a distribution (each in [0, 1], summing to "
                       f"at most 1, the first above 0){_where(bad, scenes, dt)}")
