"""The attention behind a prediction (paper section 3.4.1, Figs. 8-10) and its JSON document.

A model exported with ``gcf export --with-attention`` outputs, after the three contract outputs,
``attn_encoder{i}_{map}`` and ``attn_decoder{j}_{map}`` per layer. Encoder maps are over all K
motion modes, indexed by mode id; decoder maps with a mode axis follow the output order of
``trajectories`` (ranked by probability; the ids are ``mode_indices``) and their neighbour axis is
the scene's slots (slot 0 = the target itself when ``target_as_neighbor``). Which maps exist
depends on the variant: MAE and HID layers have all of theirs, standard layers only
``self_attention`` (encoder) or ``cross_standard`` (decoder).
"""
from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from gcf_rt.contract import (ATTENTION_AXES, ATTENTION_PREFIX, CROSS_ENHANCED, CROSS_STANDARD,
                             DECODER, ENCODER, GATE, ModelMetadata)
from gcf_rt.errors import GcfError
from gcf_rt.grid import GridTracks, grid_times, prediction_time, resample
from gcf_rt.atomic import AtomicFile
from gcf_rt.results import Prediction
from gcf_rt.scene import Scenes, build_scenes
from gcf_rt.spec import SceneSpec
from gcf_rt.tracks import TrackTable

EXPLANATION_JSON = "explanation.json"
NO_ATTENTION = ("model has no attention outputs; export one with "
                "`gcf export --ckpt best.pt --with-attention --out model.attn.onnx`")
_OUTPUT_NAME = re.compile(rf"{ATTENTION_PREFIX}({ENCODER}|{DECODER})(\d+)_(\w+)")


@dataclass(frozen=True, eq=False)  # arrays: compare fields explicitly
class EncoderAttention:
    """One encoder layer's maps over all K modes, by mode id, per head (None: not in the variant).

    ``alpha`` [B, h, K]: the mode-context weights of eq. (7); ``context_weight`` [B, h, K]: the
    context-aware transformation weights softmax(s) of eqs. (9-10) read literally;
    ``context_attention`` [B, h, K, K]: the same under a pairwise reading (row k: how mode k
    weighs every mode j); ``self_attention`` [B, h, K, K]: a standard encoder's pairwise weights.
    """

    alpha: np.ndarray | None = None
    context_weight: np.ndarray | None = None
    context_attention: np.ndarray | None = None
    self_attention: np.ndarray | None = None

    def mean_over_heads(self) -> EncoderAttention:
        return _mean_over_heads(self)


@dataclass(frozen=True, eq=False)  # arrays: compare fields explicitly
class DecoderAttention:
    """One decoder layer's maps, per head (None: not in the variant); rows are the kept modes.

    ``beta`` [B, h, N]: neighbour-context weights of eq. (14); ``gate`` [B, k, 1] (or [B, k, d]
    for a vector gate): g of eq. (17), no head axis; ``cross_standard`` / ``cross_enhanced``
    [B, h, k, N]: the cross-attention of eqs. (12) and (16). Masked slots weigh exactly zero.
    """

    beta: np.ndarray | None = None
    gate: np.ndarray | None = None
    cross_standard: np.ndarray | None = None
    cross_enhanced: np.ndarray | None = None

    def mean_over_heads(self) -> DecoderAttention:
        return _mean_over_heads(self)


def _mean_over_heads(layer):
    """The same maps averaged over heads (axis 1); the gate, which has no head axis, as is."""
    return replace(layer, **{f.name: getattr(layer, f.name).mean(axis=1) for f in fields(layer)
                             if f.name != GATE and getattr(layer, f.name) is not None})


@dataclass(frozen=True, eq=False)  # arrays: compare fields explicitly
class Explanation:
    """Predictions of B scenes with the attention maps behind them, raw per head.

    ``prediction`` is world frame, as from `Predictor.predict`; ``scenes`` are the inputs (world
    frame); ``encoder`` and ``decoder`` hold one entry per layer, decoder rows cut to the kept k.
    """

    prediction: Prediction
    scenes: Scenes
    encoder: tuple[EncoderAttention, ...]
    decoder: tuple[DecoderAttention, ...]
    metadata: ModelMetadata

    @classmethod
    def from_outputs(cls, prediction: Prediction, scenes: Scenes,
                     outputs: Mapping[str, np.ndarray], metadata: ModelMetadata) -> Explanation:
        """Group raw attention outputs (by output name) into layers; keep the first k rows."""
        layers: dict[str, dict[int, dict[str, np.ndarray]]] = {ENCODER: {}, DECODER: {}}
        for name, values in outputs.items():
            match = _OUTPUT_NAME.fullmatch(name)
            if match is None or match[3] not in ATTENTION_AXES:
                raise GcfError(f"unknown attention output {name!r}; this runtime reads "
                               f"{sorted(ATTENTION_AXES)}")
            layers[match[1]].setdefault(int(match[2]), {})[match[3]] = values
        k = prediction.trajectories.shape[1]
        rows = {GATE: np.s_[:, :k], CROSS_STANDARD: np.s_[:, :, :k],
                CROSS_ENHANCED: np.s_[:, :, :k]}
        decoder = {i: {name: maps[name][rows[name]] if name in rows else maps[name]
                       for name in maps} for i, maps in layers[DECODER].items()}
        return cls(prediction, scenes, _in_layer_order(EncoderAttention, layers[ENCODER]),
                   _in_layer_order(DecoderAttention, decoder), metadata)

    def __len__(self) -> int:
        return len(self.prediction)

    def mode_weights(self, name: str) -> np.ndarray | None:
        """Head-averaged ``alpha``, ``context_weight`` or ``context_attention`` of each encoder
        layer, [L, B, K] ([L, B, K, K] for the last), or None if some layer lacks it;
        ``.mean(0)`` is the aggregate over layers (Fig. 8e-f)."""
        maps = [getattr(layer, name) for layer in self.encoder]
        if not maps or any(m is None for m in maps):
            return None
        return np.stack([m.mean(axis=1) for m in maps])

    def valid_slots(self, row: int) -> np.ndarray:
        """Indices of scene ``row``'s real neighbour slots (slot 0 = target, if the model says)."""
        return np.flatnonzero(self.scenes.neighbor_mask[row])

    def slot_agent(self, row: int, slot: int) -> str | None:
        """The agent id in a slot as written in the source; None for scenes from plain arrays."""
        code = int(self.scenes.neighbor_agent[row, slot])
        return str(self.scenes.agent_names[code]) if code >= 0 else None

    def is_target_slot(self, slot: int) -> bool:
        return slot == 0 and self.metadata.target_as_neighbor


class AttentionModel(Protocol):
    """What `explain` needs of a `gcf_rt.Predictor` (which imports this module, not back)."""

    model_path: str
    metadata: ModelMetadata

    @property
    def attention_names(self) -> tuple[str, ...]: ...

    def predict_with_outputs(self, scenes: Scenes, outputs: Sequence[str], *,
                             top_k: int | None = None
                             ) -> tuple[Prediction, dict[str, np.ndarray]]: ...


def require_attention(predictor: AttentionModel) -> None:
    """Refuse a model without attention outputs, saying how to export one."""
    if not predictor.attention_names:
        raise GcfError(NO_ATTENTION, path=predictor.model_path)


def explain(predictor: AttentionModel, scenes: Scenes, *, top_k: int | None = None
            ) -> Explanation:
    """`predict` a `Scenes` batch and keep the attention maps behind each prediction."""
    require_attention(predictor)
    if len(scenes) == 0:
        raise GcfError("no scenes to explain")
    prediction, maps = predictor.predict_with_outputs(scenes, predictor.attention_names,
                                                      top_k=top_k)
    return Explanation.from_outputs(prediction, scenes, maps, predictor.metadata)


def _in_layer_order(layer_type: type, by_index: dict[int, dict[str, np.ndarray]]) -> tuple:
    if sorted(by_index) != list(range(len(by_index))):
        raise GcfError(f"attention layers {sorted(by_index)} are not numbered 0..n-1")
    return tuple(layer_type(**by_index[i]) for i in range(len(by_index)))


def agent_scene(tracks: TrackTable, spec: SceneSpec, agent_id: str, at: float, *,
                dt_in: float | None = None) -> Scenes:
    """The scene of ``agent_id`` whose last observation is at ``at`` (seconds, any time), built
    exactly as `Predictor.predict_tracks` builds it."""
    code = tracks.agent_code(agent_id)
    at = prediction_time(at)
    grid = resample(tracks, spec.dt, dt_in=dt_in, time_origin=at)
    scenes = build_scenes(grid, spec, steps=np.array([0]))
    rows = np.flatnonzero(scenes.agent == code)
    if rows.size == 0:
        raise GcfError(_no_history_reason(grid, grid.agent == code, spec, agent_id), field="at")
    return scenes.take(rows)


def _no_history_reason(grid: GridTracks, own: np.ndarray, spec: SceneSpec, agent_id: str) -> str:
    """Why the agent's segments (``own`` of the grid's) give no scene ending at the grid's
    step 0, its prediction instant."""
    dt, at = spec.dt, grid.time_origin
    time = lambda step: float(grid_times([step], dt, at)[0])  # noqa: E731
    covering = np.flatnonzero(own & (grid.start <= 0) & (grid.end >= 0))
    if covering.size:
        first = int(grid.start[covering[0]])
        return (f"agent {agent_id!r} has {1 - first} of the {spec.t_obs} steps of history "
                f"({dt:g} s apart) it needs at t0 = {at:g} s; its track starts at {time(first):g} s")
    spans = ", ".join(f"{time(s):g}-{time(e):g} s"
                      for s, e in zip(grid.start[own], grid.end[own]))
    return f"agent {agent_id!r} is not observed at t0 = {at:g} s (observed {spans})"


def explanation_document(explanation: Explanation, row: int,
                         time_unit: float = 1.0) -> dict[str, Any]:
    """Scene ``row`` as JSON-ready data: inputs, predictions and every raw map with its axes.

    Times are in the input's time units (as the prediction CSV); positions are world metres.
    """
    prediction, scenes, meta = explanation.prediction, explanation.scenes, explanation.metadata
    slots = explanation.valid_slots(row)
    scene_part: dict[str, Any] = {"target_history": scenes.target_obs[row].tolist(),
                                  "slots": [{"slot": int(s),
                                             "agent_id": explanation.slot_agent(row, int(s)),
                                             "is_target": explanation.is_target_slot(int(s)),
                                             "history": scenes.neighbor_obs[row, s].tolist()}
                                            for s in slots]}
    if prediction.agent is not None:
        scene_part = {"agent_id": str(prediction.agent_ids[row]),
                      "t0": float(prediction.t0[row] / time_unit), **scene_part}
    layers = {kind: [{"layer": i, **{name: {"axes": ATTENTION_AXES[name],
                                            "values": _rounded(values[row])}
                                     for name, values in _present(layer).items()}}
                     for i, layer in enumerate(getattr(explanation, kind))]
              for kind in (ENCODER, DECODER)}
    return {"variant": meta.variant, "checkpoint_sha256": meta.checkpoint_sha256,
            "time_unit": time_unit, "dt": meta.dt,
            "target_as_neighbor": meta.target_as_neighbor, **scene_part,
            "prediction": {"probabilities": prediction.probabilities[row].tolist(),
                           "mode_indices": prediction.mode_indices[row].tolist(),
                           "trajectories": prediction.trajectories[row].tolist()},
            **layers}


def write_explanation_json(explanation: Explanation, row: int, path: str | Path,
                           time_unit: float = 1.0) -> None:
    try:
        with AtomicFile(Path(path)) as stream:  # a write cut off leaves no half document
            json.dump(explanation_document(explanation, row, time_unit), stream, indent=1)
            stream.write("\n")
    except OSError as err:
        raise GcfError(f"cannot write: {err.strerror}", path=str(path)) from None


def _present(layer: EncoderAttention | DecoderAttention) -> dict[str, np.ndarray]:
    return {f.name: getattr(layer, f.name) for f in fields(layer)
            if getattr(layer, f.name) is not None}


def _rounded(values: np.ndarray) -> list:
    """Nested lists at float32's 7 significant digits: the model's precision, half the text."""
    flat = np.array([float(f"{v:.7g}") for v in values.ravel()])
    return flat.reshape(values.shape).tolist()
