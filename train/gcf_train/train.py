"""The training loop: Adam, scale augmentation, validation selection, atomic checkpoints."""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from gcf_rt.errors import GcfError
from gcf_rt.scene import NormalizedScenes, normalize
from gcf_train.checkpoint import load_checkpoint, save_checkpoint
from gcf_train.config import RunConfig, with_updates
from gcf_train.data.sources import load_split
from gcf_train.inference import predict_normalized
from gcf_train.losses.objective import GcfObjective
from gcf_train.losses.soft_label import mode_distances
from gcf_train.metrics import MinADE, MinFDE, compute_all
from gcf_train.model import GContextFormer
from gcf_train.modes import fit_motion_modes


@dataclass
class TrainingData:
    train: NormalizedScenes
    val: NormalizedScenes


def load_training_data(config: RunConfig) -> TrainingData:
    spec = config.scene
    return TrainingData(normalize(load_split(config.data, spec, "train")),
                        normalize(load_split(config.data, spec, "val")))


def validate(model: GContextFormer, val: NormalizedScenes, top_k: int) -> dict[str, float]:
    """minADE/minFDE@top_k on the validation split (target frame = world metres, rigid)."""
    traj, prob, _ = predict_normalized(model, val, top_k)
    return compute_all({"minADE": MinADE(), "minFDE": MinFDE()}, traj, prob, val.target_future)


def _batches(n: int, batch_size: int, rng: np.random.Generator):
    order = rng.permutation(n)
    for lo in range(0, n, batch_size):
        yield order[lo:lo + batch_size]


def _train_epoch(model, objective, optimizer, data: NormalizedScenes, config: RunConfig,
                 rng: np.random.Generator, on_batch) -> dict[str, float]:
    model.train()
    sums = {"loss": 0.0, "reg": 0.0, "cls": 0.0}
    seen = 0
    tensors = [torch.from_numpy(a) for a in (data.target_obs, data.neighbor_obs,
                                              data.neighbor_mask, data.target_future)]
    for index in _batches(len(data.target_obs), config.train.batch_size, rng):
        obs, nbr, mask, future = (t[torch.from_numpy(index)] for t in tensors)
        # Section 3.1.3: mild random scaling of the whole scene, 1 +- scale_aug.
        scale = torch.from_numpy(1.0 + rng.uniform(-config.train.scale_aug,
                                                   config.train.scale_aug, len(index))).float()
        obs, future = obs * scale[:, None, None], future * scale[:, None, None]
        nbr = nbr * scale[:, None, None, None]
        distances = mode_distances(future, model.modes)
        trajectory, scores = model(obs, nbr, mask, distances.argmin(-1))
        parts = objective(trajectory, scores, future, distances)
        optimizer.zero_grad(set_to_none=True)
        parts["loss"].backward()
        optimizer.step()
        for key in sums:
            sums[key] += parts[key].item() * len(index)
        seen += len(index)
        on_batch(len(index), parts["loss"].item())
    return {key: value / max(seen, 1) for key, value in sums.items()}


def train(config: RunConfig, out_dir: Path, *, resume: bool = False,
          show_progress: bool = True) -> dict[str, float]:
    """Train one model; returns the best validation metrics. Writes best.pt, last.pt and
    metrics.jsonl in ``out_dir``; with ``resume`` it continues from last.pt."""
    torch.set_num_threads(config.train.threads)
    torch.manual_seed(config.train.seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=1) + "\n")
    data = load_training_data(config)
    if len(data.train.target_obs) == 0 or len(data.val.target_obs) == 0:
        raise GcfError(f"no scenes to train on (train {len(data.train.target_obs)}, "
                       f"val {len(data.val.target_obs)}); check the data section")
    start_epoch, best, best_metrics = 0, float("inf"), {}
    last = out_dir / "last.pt"
    if resume and last.is_file():
        state = load_checkpoint(last)
        # Only the epoch budget may grow on resume; anything else would mix two experiments.
        if with_updates(state.config, train={"epochs": config.train.epochs}) != config:
            raise GcfError("--resume with a different config than the run's last.pt "
                           "(only train.epochs may change)", path=str(last))
        model = state.model
        optimizer = torch.optim.Adam(model.parameters(), lr=config.train.lr)
        optimizer.load_state_dict(state.raw["optimizer"])
        start_epoch = state.epoch + 1
        best, best_metrics = state.raw["best_val_minFDE"], state.raw["best_val_metrics"]
    else:
        modes = fit_motion_modes(data.train.target_future, config.model.k_modes,
                                 config.train.kmeans_seed)
        model = GContextFormer(config.model, config.scene, torch.from_numpy(modes))
        optimizer = torch.optim.Adam(model.parameters(), lr=config.train.lr)
        (out_dir / "metrics.jsonl").write_text("")
    objective = GcfObjective(config.loss)
    n_train = len(data.train.target_obs)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                  TimeRemainingColumn(), TextColumn("{task.fields[status]}"),
                  disable=not show_progress) as progress:
        task = progress.add_task("train", total=n_train * (config.train.epochs - start_epoch),
                                 status="")
        for epoch in range(start_epoch, config.train.epochs):
            # Seeded per epoch, so that a resumed run draws what an uninterrupted one would.
            rng = np.random.default_rng([config.train.seed, epoch])
            torch.manual_seed(config.train.seed * 100003 + epoch)
            tic = time.perf_counter()
            losses = _train_epoch(
                model, objective, optimizer, data.train, config, rng,
                lambda n, loss: progress.update(task, advance=n,
                                                status=f"epoch {epoch + 1} loss {loss:.3f}"))
            train_s = time.perf_counter() - tic
            val = validate(model, data.val, config.model.top_k)
            improved = val["minFDE"] < best
            if improved:
                best, best_metrics = val["minFDE"], val
            record = {"epoch": epoch + 1, **{f"train_{k}": v for k, v in losses.items()},
                      **{f"val_{k}": v for k, v in val.items()}, "train_s": train_s,
                      "samples_per_s": n_train / train_s, "best": improved}
            with open(out_dir / "metrics.jsonl", "a") as log:
                log.write(json.dumps(record) + "\n")
            progress.console.print(
                f"epoch {epoch + 1}/{config.train.epochs}  loss {losses['loss']:.4f}  "
                f"val minADE {val['minADE']:.3f}  minFDE {val['minFDE']:.3f}"
                f"{'  *' if improved else ''}  ({n_train / train_s:.0f} samples/s)")
            summary = {"best_val_minFDE": best, "best_val_metrics": best_metrics}
            if improved:  # best.pt stays small: no optimizer state
                save_checkpoint(out_dir / "best.pt", model, config, epoch, val, summary)
            save_checkpoint(last, model, config, epoch, val,
                            {**summary, "optimizer": optimizer.state_dict()})
    return best_metrics
