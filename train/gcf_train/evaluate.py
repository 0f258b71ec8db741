"""`gcf eval`: world-frame metrics of a checkpoint, always beside constant velocity."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from gcf_rt.scene import normalize
from gcf_train.checkpoint import Checkpoint
from gcf_train.config import DataConfig
from gcf_train.data import eth_ucy
from gcf_train.data.sources import load_split
from gcf_train.inference import constant_velocity, predict_normalized
from gcf_train.metrics import compute_all, standard_metrics


def resolve_source(data: DataConfig, source: str | None) -> tuple[DataConfig, str | None]:
    """The data config for ``--data``: an ETH/UCY scene, ``synth``, or a track CSV (whole file).

    Returns the config and the split to read, or None for a CSV, which is evaluated whole.
    """
    if source is None:
        return data, None
    if source in eth_ucy.SCENES:
        return replace(data, source="eth_ucy", held_out_scene=source, name=source), None
    if source == "synth":
        return replace(data, source="synth", name="synth"), None
    return replace(data, source="csv", name=Path(source).name, test_files=[source]), "test"


def evaluate(checkpoint: Checkpoint, source: str | None = None, split: str = "test",
             top_k: int | None = None) -> dict:
    """Metrics per predictor (``{variant: {...}, "cv": {...}}``) plus the sample count."""
    data, forced_split = resolve_source(checkpoint.config.data, source)
    split = forced_split or split
    spec = checkpoint.spec
    scenes = load_split(replace(data, eval_stride=1), spec, split)
    norm = normalize(scenes)
    k = top_k or checkpoint.config.model.top_k
    traj, prob, _ = predict_normalized(checkpoint.model, norm, k)
    world = norm.frame.inverse(traj)
    model_metrics = compute_all(standard_metrics(), world, prob, scenes.target_future)
    cv = constant_velocity(scenes.target_obs, spec.t_pred)
    cv_metrics = compute_all(standard_metrics(), cv, np.ones((len(cv), 1)), scenes.target_future)
    return {checkpoint.config.model.variant: model_metrics, "cv": cv_metrics,
            "samples": len(scenes), "data": data.name, "split": split, "top_k": k}
