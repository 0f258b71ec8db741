"""`gcf eval`: world-frame metrics of a checkpoint, always beside constant velocity."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.scene import normalize
from gcf_train.checkpoint import Checkpoint
from gcf_train.config import DataConfig
from gcf_train.data import eth_ucy
from gcf_train.data.sources import load_split
from gcf_train.inference import INFERENCE_BATCH, constant_velocity, predict_normalized
from gcf_train.metrics import calibration_metrics, results, standard_metrics, update_all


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


# Scenes scored at a time: memory stays bounded by the chunk, not by the split (69k scenes of the
# synthetic test split would hold GBs of predictions at once).
CHUNK = 8 * INFERENCE_BATCH


def evaluate(checkpoint: Checkpoint, source: str | None = None, split: str = "test",
             top_k: int | None = None, chunk: int = CHUNK) -> dict:
    """Metrics per predictor (``{variant: {...}, "cv": {...}}``, the model's with closest-mode NLL
    and top-mode ECE) plus the sample count, scored
    ``chunk`` scenes at a time (a multiple of the inference batch, so that the predictions are
    those of one pass over the whole split)."""
    if chunk % INFERENCE_BATCH:
        raise GcfError(f"evaluation chunk {chunk} is not a multiple of {INFERENCE_BATCH}")
    data, forced_split = resolve_source(checkpoint.config.data, source)
    split = forced_split or split
    spec = checkpoint.spec
    scenes = load_split(replace(data, eval_stride=1), spec, split)
    k = top_k or checkpoint.config.model.top_k
    # Calibration only for the model: constant velocity's one mode is always the closest.
    model_metrics, cv_metrics = {**standard_metrics(), **calibration_metrics()}, standard_metrics()
    for lo in range(0, len(scenes), chunk):
        part = scenes.take(np.arange(lo, min(lo + chunk, len(scenes))))
        norm = normalize(part)
        traj, prob, _ = predict_normalized(checkpoint.model, norm, k)
        update_all(model_metrics, norm.frame.inverse(traj), prob, part.target_future)
        cv = constant_velocity(part.target_obs, spec.t_pred)
        update_all(cv_metrics, cv, np.ones((len(cv), 1)), part.target_future)
    return {checkpoint.config.model.variant: results(model_metrics),
            "cv": results(cv_metrics), "samples": len(scenes), "data": data.name,
            "split": split, "top_k": k}
