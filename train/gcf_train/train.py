"""The training loop: Adam, scale augmentation, validation selection, atomic checkpoints.

Runs as one process or as one rank of a torchrun world (see `distributed`); only rank 0 writes.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from gcf_rt.errors import GcfError
from gcf_rt.normalize import TargetFrame
from gcf_rt.scene import Scenes, normalize
from gcf_train import distributed as dist
from gcf_train.checkpoint import load_checkpoint, save_checkpoint
from gcf_train.config import RunConfig, with_updates
from gcf_train.data.sources import load_split
from gcf_train.inference import predict_normalized
from gcf_train.losses.objective import GcfObjective
from gcf_train.losses.soft_label import mode_distances
from gcf_train.metrics.min_ade import MinADE
from gcf_train.metrics.min_fde import MinFDE
from gcf_train.model import GContextFormer
from gcf_train.modes import fit_motion_modes


def load_splits(config: RunConfig, world: dist.World) -> tuple[Scenes, Scenes]:
    """Train and val scenes (world frame, memory-mapped); rank 0 builds the caches first."""
    if not world.is_main:
        dist.barrier(world)
    train, val = (load_split(config.data, config.scene, s) for s in ("train", "val"))
    if world.is_main:
        dist.barrier(world)
    return train, val


def normalized_futures(scenes: Scenes) -> np.ndarray:
    """Training futures in their target frames: what the motion modes cluster (eq. 1)."""
    return TargetFrame.fit(scenes.target_obs).forward(scenes.target_future).astype(np.float32)


def validate(model: GContextFormer, val: Scenes, top_k: int,
             world: dist.World) -> dict[str, float]:
    """minADE/minFDE@top_k on the validation split (target frame = world metres, rigid);
    each rank scores its shard and the sums are all-reduced."""
    part = normalize(val.take(dist.shard(world, np.arange(len(val)))))
    traj, prob, _ = predict_normalized(model, part, top_k)
    sums = [float(m.per_scene(traj, prob, part.target_future).sum())
            for m in (MinADE(), MinFDE())]
    ade, fde, count = dist.all_reduce_sum(world, sums + [float(len(traj))])
    return {"minADE": ade / count, "minFDE": fde / count}


def batch_tensors(scenes: Scenes, index: np.ndarray, scale: np.ndarray) -> list[torch.Tensor]:
    """Normalised, scale-augmented (section 3.1.3: 1 +- scale_aug) tensors of some scenes."""
    norm = normalize(scenes.take(index))
    s = scale.astype(np.float32)
    return [torch.from_numpy(a) for a in (norm.target_obs * s[:, None, None],
                                          norm.neighbor_obs * s[:, None, None, None],
                                          norm.neighbor_mask,
                                          norm.target_future * s[:, None, None])]


def _train_epoch(model, core: GContextFormer, objective, optimizer, data: Scenes,
                 config: RunConfig, sampler: dist.EpochSampler, world: dist.World,
                 on_batch) -> dict[str, float]:
    model.train()
    sums = np.zeros(3)
    seen = 0
    for batch in sampler:
        scale = 1.0 + sampler.rng.uniform(-config.train.scale_aug, config.train.scale_aug,
                                          len(batch))
        mine = dist.shard(world, np.arange(len(batch)))
        obs, nbr, mask, future = batch_tensors(data, batch[mine], scale[mine])
        distances = mode_distances(future, core.modes)
        trajectory, scores = model(obs, nbr, mask, distances.argmin(-1))
        parts = objective(trajectory, scores, future, distances)
        # DDP averages gradients over ranks; weighting by shard size makes that the gradient of
        # the global batch's mean loss even when the shards differ by one scene.
        weight = len(mine) * world.size / len(batch)
        optimizer.zero_grad(set_to_none=True)
        (parts["loss"] * weight).backward()
        optimizer.step()
        sums += np.array([parts[k].item() for k in ("loss", "reg", "cls")]) * len(mine)
        seen += len(mine)
        on_batch(len(batch), parts["loss"].item())
    *totals, count = dist.all_reduce_sum(world, list(sums) + [float(seen)])
    return dict(zip(("loss", "reg", "cls"), (t / max(count, 1) for t in totals)))


def train(config: RunConfig, out_dir: Path, *, resume: bool = False, show_progress: bool = True,
          backend: str = "auto") -> dict[str, float]:
    """Train one model; returns the best validation metrics. Rank 0 writes best.pt, last.pt,
    config.json and metrics.jsonl in ``out_dir``; with ``resume`` it continues from last.pt."""
    world = dist.init_world(backend)
    try:
        return _train(config, out_dir, resume, show_progress and world.is_main, world)
    finally:
        dist.close_world(world)


def _train(config: RunConfig, out_dir: Path, resume: bool, show_progress: bool,
           world: dist.World) -> dict[str, float]:
    torch.set_num_threads(max(1, config.train.threads // world.local_size))
    torch.manual_seed(config.train.seed)
    if world.is_main:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=1) + "\n")
    train_scenes, val_scenes = load_splits(config, world)
    if len(train_scenes) == 0 or len(val_scenes) == 0:
        raise GcfError(f"no scenes to train on (train {len(train_scenes)}, val "
                       f"{len(val_scenes)}); check the data section")
    if world.is_main:
        dropped = np.asarray(train_scenes.n_dropped)
        print(f"{len(train_scenes)} training and {len(val_scenes)} validation scenes; "
              f"{(dropped > 0).mean():.2%} of training scenes had more neighbours within "
              f"{config.scene.radius:g} m than N_max={config.scene.n_max} slots (at most "
              f"{dropped.max()} dropped)", flush=True)
    start_epoch, best, best_metrics = 0, float("inf"), {}
    last = out_dir / "last.pt"
    if resume and last.is_file():
        state = load_checkpoint(last)
        # Only the epoch budget may grow on resume; anything else would mix two experiments.
        if with_updates(state.config, train={"epochs": config.train.epochs}) != config:
            raise GcfError("--resume with a different config than the run's last.pt "
                           "(only train.epochs may change)", path=str(last))
        core = state.model
        optimizer = torch.optim.Adam(core.parameters(), lr=config.train.lr)
        optimizer.load_state_dict(state.raw["optimizer"])
        start_epoch = state.epoch + 1
        best, best_metrics = state.raw["best_val_minFDE"], state.raw["best_val_metrics"]
    else:
        shape = (config.model.k_modes, config.scene.t_pred, 2)
        modes = fit_motion_modes(normalized_futures(train_scenes), config.model.k_modes,
                                 config.train.kmeans_seed) if world.is_main else None
        modes = dist.broadcast_modes(world, modes, shape)
        core = GContextFormer(config.model, config.scene, torch.from_numpy(modes))
        optimizer = torch.optim.Adam(core.parameters(), lr=config.train.lr)
        if world.is_main:
            (out_dir / "metrics.jsonl").write_text("")
    model = dist.wrap(world, core)
    objective = GcfObjective(config.loss)
    n_train = len(train_scenes)
    sampler = dist.EpochSampler(n_train, config.train.batch_size, config.train.seed, world)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                  TimeRemainingColumn(), TextColumn("{task.fields[status]}"),
                  disable=not show_progress) as progress:
        task = progress.add_task("train", total=n_train * (config.train.epochs - start_epoch),
                                 status="")
        for epoch in range(start_epoch, config.train.epochs):
            # Seeded per epoch, so that a resumed run draws what an uninterrupted one would.
            sampler.set_epoch(epoch)
            torch.manual_seed(config.train.seed * 100003 + epoch + 7919 * world.rank)
            tic = time.perf_counter()
            losses = _train_epoch(
                model, core, objective, optimizer, train_scenes, config, sampler, world,
                lambda n, loss: progress.update(task, advance=n,
                                                status=f"epoch {epoch + 1} loss {loss:.3f}"))
            train_s = time.perf_counter() - tic
            val = validate(core, val_scenes, config.model.top_k, world)
            divergence = dist.replica_divergence(world, core)
            improved = val["minFDE"] < best
            if improved:
                best, best_metrics = val["minFDE"], val
            if world.is_main:
                record = {"epoch": epoch + 1, **{f"train_{k}": v for k, v in losses.items()},
                          **{f"val_{k}": v for k, v in val.items()}, "train_s": train_s,
                          "samples_per_s": n_train / train_s, "world_size": world.size,
                          "replica_max_abs_diff": divergence, "best": improved}
                with open(out_dir / "metrics.jsonl", "a") as log:
                    log.write(json.dumps(record) + "\n")
                progress.console.print(
                    f"epoch {epoch + 1}/{config.train.epochs}  loss {losses['loss']:.4f}  "
                    f"val minADE {val['minADE']:.3f}  minFDE {val['minFDE']:.3f}"
                    f"{'  *' if improved else ''}  ({n_train / train_s:.0f} samples/s)")
                summary = {"best_val_minFDE": best, "best_val_metrics": best_metrics}
                if improved:  # best.pt stays small: no optimizer state
                    save_checkpoint(out_dir / "best.pt", core, config, epoch, val, summary)
                save_checkpoint(last, core, config, epoch, val,
                                {**summary, "optimizer": optimizer.state_dict()})
            dist.barrier(world)
    return best_metrics
