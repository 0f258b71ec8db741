"""The training loop: Adam with a learning-rate schedule, scale augmentation, validation selection
with early stopping, and atomic checkpoints. A warm start (``init``) first scores the pretrained
model on the run's validation split.

Runs as one process or as one rank of a torchrun world (see `distributed`); only rank 0 writes.
"""
from __future__ import annotations

import json
import math
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch
from torch.optim.swa_utils import AveragedModel
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from gcf_rt.errors import GcfError
from gcf_rt.normalize import TargetFrame
from gcf_rt.atomic import AtomicFile
from gcf_rt.scene import Scenes, normalize
from gcf_train import distributed as dist
from gcf_train import finetune_guards
from gcf_train.checkpoint import load_checkpoint, save_checkpoint
from gcf_train.config import RunConfig, TrainConfig, with_updates
from gcf_train.data.sources import load_split
from gcf_train.inference import predict_normalized
from gcf_train.losses.distill import DistillationLoss, distiller_for
from gcf_train.losses.objective import GcfObjective
from gcf_train.losses.soft_label import mode_distances
from gcf_train.metrics.min_ade import MinADE
from gcf_train.metrics.min_fde import MinFDE
from gcf_train.model import GContextFormer
from gcf_train.modes import fit_motion_modes, mode_bank_futures
from gcf_train.schedule import learning_rate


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


def motion_modes(scenes: Scenes, config: RunConfig) -> np.ndarray:
    """The K modes of a new run, from the training futures and the bank options."""
    train = config.train
    tracks = (np.concatenate([scenes.target_obs, scenes.target_future], axis=1)
              if train.mode_bank == "tutr-shifted" else None)  # the windows it re-cuts
    futures = mode_bank_futures(normalized_futures(scenes), train.mode_smoothing,
                                train.mode_segments, bank=train.mode_bank,
                                ends=train.mode_smoothing_ends, tracks=tracks)
    return fit_motion_modes(futures, config.model.k_modes, train.kmeans_seed)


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


def augmentation_scales(train: TrainConfig, rng: np.random.Generator, n: int) -> np.ndarray:
    """One scale per scene (section 3.1.3): uniform on 1 +- scale_aug, or N(1, scale_aug^2)."""
    if train.scale_aug_dist == "normal":
        return rng.normal(1.0, train.scale_aug, n)
    return 1.0 + rng.uniform(-train.scale_aug, train.scale_aug, n)


def batch_tensors(scenes: Scenes, index: np.ndarray, scale: np.ndarray, device: torch.device,
                  target_stretch: Sequence[float] = (1.0, 1.0)) -> list[torch.Tensor]:
    """Normalised, scale-augmented tensors of some scenes, on ``device``; the target's history
    and future also stretched per axis of its frame by ``target_stretch`` (along, across)."""
    norm = normalize(scenes.take(index))
    s = scale.astype(np.float32)
    target = s[:, None, None] * np.asarray(target_stretch, np.float32)
    return [torch.from_numpy(a).to(device) for a in (norm.target_obs * target,
                                                     norm.neighbor_obs * s[:, None, None, None],
                                                     norm.neighbor_mask,
                                                     norm.target_future * target)]


# The budget, and settings that change how a step is computed but not the recipe.
RESUME_MAY_CHANGE = ("epochs", "threads", "micro_batch")


def micro_batches(n: int, size: int) -> list[slice]:
    """The passes of a batch of ``n`` scenes, ``size`` at a time (0: one pass)."""
    size = size or max(n, 1)
    return [slice(lo, lo + size) for lo in range(0, n, size)] or [slice(0, 0)]


@dataclass
class RunState:
    """What a run carries from epoch to epoch, and what resuming restores."""

    core: GContextFormer
    optimizer: torch.optim.Optimizer
    start_epoch: int = 0
    best: float = float("inf")
    best_epoch: int = -1
    best_metrics: dict[str, float] | None = None
    average: AveragedModel | None = None  # train.ema_decay > 0: the averaged weights

    @property
    def evaluated(self) -> GContextFormer:
        """The weights that are validated and saved as best.pt: the average, if there is one."""
        return self.core if self.average is None else self.average.module

    def stalled(self, epoch: int, patience: int, min_epochs: int = 0) -> bool:
        """Early stopping before ``epoch`` (0-based): the ``patience`` epochs after the best one
        brought nothing better (never with patience 0, nor before ``min_epochs`` have run)."""
        return (patience > 0 and epoch >= min_epochs and self.best_epoch >= 0
                and epoch - 1 - self.best_epoch >= patience)


def patience_epochs(train: TrainConfig, steps_per_epoch: int) -> int:
    """The early-stopping patience in epochs: ``patience``, stretched to span at least
    ``patience_steps`` optimizer steps of ``steps_per_epoch`` (patience 0 stays 0: never stop)."""
    if train.patience == 0:
        return 0
    return max(train.patience, math.ceil(train.patience_steps / max(steps_per_epoch, 1)))


# What a warm start must share with its checkpoint: the fields that shape the weights or change
# what they compute. Everything else (data, budget, recipe, dropout, top-k) is the new run's own.
WEIGHT_FIELDS = ("encoder", "decoder", "d_model", "heads", "encoder_layers", "decoder_layers",
                 "ffn_mult", "k_modes", "preselect", "gate", "mae_attention", "hid_context_norm",
                 "regression_head", "decoder_query_key")
SCENE_FIELDS = ("t_obs", "t_pred")


def warm_start(config: RunConfig, init: Path, device: torch.device) -> GContextFormer:
    """``--init``: a new model with the config's settings and the weights and motion modes of
    the checkpoint at ``init``; refuses a checkpoint of another shape, naming the field."""
    source = load_checkpoint(init)
    pairs = [(f"model.{name}", getattr(source.config.model, name), getattr(config.model, name))
             for name in WEIGHT_FIELDS]
    pairs += [(f"scene.{name}", getattr(source.spec, name), getattr(config.scene, name))
              for name in SCENE_FIELDS]
    for key, theirs, ours in pairs:
        if theirs != ours:
            raise GcfError(f"--init: the checkpoint has {key}={theirs!r}, the config "
                           f"{ours!r}; set --set {key}={theirs!r} or train from scratch",
                           path=str(init))
    model = GContextFormer(config.model, config.scene, source.model.modes)
    model.load_state_dict(source.model.state_dict())
    return model.to(device)


# The pretrained model's validation metrics, in the run folder of a warm start.
PRETRAINED_SCORE = "pretrained.json"


def _score_pretrained(state: RunState, val: Scenes, config: RunConfig, init: Path,
                      out_dir: Path, world: dist.World) -> None:
    """Before a warm start trains: the pretrained model on this run's validation split, scored
    as every epoch is, so that fine-tuning can be judged against keeping it."""
    score = validate(state.core, val, config.model.top_k, world)
    if world.is_main:
        with AtomicFile(out_dir / PRETRAINED_SCORE) as stream:
            json.dump({"init": str(init), "val_scenes": len(val), "val": score}, stream,
                      indent=1)
        print(f"pretrained model on this run's validation split ({len(val)} scenes): minADE "
              f"{score['minADE']:.4f}  minFDE {score['minFDE']:.4f}", flush=True)


def _keep_logged_epochs(log: Path, epochs_done: int) -> None:
    """On resume, keep the epoch records that last.pt holds: a run cut off after logging an epoch
    but before saving last.pt trains that epoch again, and must not log it twice (nor keep a
    record cut off mid-line)."""
    kept = []
    for line in log.read_text().splitlines() if log.is_file() else []:
        try:
            if json.loads(line)["epoch"] > epochs_done:
                break
        except json.JSONDecodeError:  # only the last line can be cut off
            break
        kept.append(line + "\n")
    with AtomicFile(log) as stream:  # a rewrite cut off must not lose the run's log
        stream.writelines(kept)


def _start(config: RunConfig, out_dir: Path, resume: bool, init: Path | None,
           train_scenes: Scenes, world: dist.World, device: torch.device,
           teacher: GContextFormer | None) -> RunState:
    """The state of OUT/last.pt (``resume``), or a new run: fresh optimizer, and either the
    weights and modes of ``init`` or fresh weights with the teacher's motion modes, or modes
    fitted to the data."""
    last = out_dir / "last.pt"
    if resume and last.is_file():
        saved = load_checkpoint(last)
        # Only the epoch budget and how the steps are computed may change on resume; anything
        # else would mix two experiments.
        allowed = {key: getattr(config.train, key) for key in RESUME_MAY_CHANGE}
        if with_updates(saved.config, train=allowed) != config:
            raise GcfError("--resume with a different config than the run's last.pt (only "
                           f"{', '.join('train.' + key for key in RESUME_MAY_CHANGE)} may "
                           "change)", path=str(last))
        core = saved.model.to(device)
        optimizer = torch.optim.Adam(core.parameters(), lr=config.train.lr)
        optimizer.load_state_dict(saved.raw["optimizer"])
        if world.is_main:
            _keep_logged_epochs(out_dir / "metrics.jsonl", saved.epoch + 1)
        return RunState(core, optimizer, saved.epoch + 1, saved.raw["best_val_minFDE"],
                        saved.raw.get("best_epoch", saved.epoch), saved.raw["best_val_metrics"],
                        weight_average(config.train, core, saved.raw.get(AVERAGE_KEY)))
    if init is not None:  # every rank reads the same file: nothing to broadcast
        core = warm_start(config, init, device)
        if teacher is not None and not torch.equal(core.modes, teacher.modes):
            raise GcfError("--init and distill.teacher have different motion modes, so the "
                           "teacher's mode probabilities cannot teach this model", path=str(init))
    elif teacher is not None:  # the same file on every rank, too
        core = GContextFormer(config.model, config.scene, teacher.modes.cpu()).to(device)
    else:
        shape = (config.model.k_modes, config.scene.t_pred, 2)
        modes = motion_modes(train_scenes, config) if world.is_main else None
        modes = dist.broadcast_modes(world, modes, shape)
        core = GContextFormer(config.model, config.scene, torch.from_numpy(modes)).to(device)
    if world.is_main:
        (out_dir / "metrics.jsonl").write_text("")
    return RunState(core, torch.optim.Adam(core.parameters(), lr=config.train.lr),
                    average=weight_average(config.train, core))


# last.pt's key for the averaged weights (train.ema_decay > 0).
AVERAGE_KEY = "weight_average"


def weight_average(train: TrainConfig, core: GContextFormer,
                   saved: dict | None = None) -> AveragedModel | None:
    """The exponential moving average of ``core``'s parameters (None when train.ema_decay is 0),
    restored from last.pt's ``saved`` state on resume. The motion modes are a buffer, fixed in
    training, so the average's copy of them is the model's.

    The decay warms up as min(decay, (1 + n) / (10 + n)) after n updates: at a fixed 0.999 the
    random initial weights would still hold 37 % of the average after 1,000 steps (9 epochs of
    zara1), and an average of weights that far apart predicts nothing like either."""
    if train.ema_decay == 0:
        return None

    def average_step(averaged: torch.Tensor, current: torch.Tensor,
                     n_averaged: torch.Tensor) -> torch.Tensor:
        decay = torch.clamp((1 + n_averaged) / (10 + n_averaged), max=train.ema_decay)
        return decay * averaged + (1 - decay) * current

    average = AveragedModel(core, avg_fn=average_step)
    if saved is not None:
        average.load_state_dict(saved)
    return average


def _train_epoch(model, state: RunState, objective, distiller: DistillationLoss | None,
                 penalty: finetune_guards.L2SP | None, data: Scenes, config: RunConfig,
                 epoch: int, sampler: dist.EpochSampler, world: dist.World, device: torch.device,
                 on_batch: Callable[[int, float], None]) -> dict[str, float]:
    model.train()
    core, optimizer = state.core, state.optimizer
    sums = np.zeros(3)
    seen, n_batches = 0, len(sampler)
    bf16 = config.train.precision == "bf16"
    for step, batch in enumerate(sampler):
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(config.train, epoch + step / n_batches)
        scale = augmentation_scales(config.train, sampler.rng, len(batch))
        mine = dist.shard(world, np.arange(len(batch)))
        optimizer.zero_grad(set_to_none=True)
        chunks = micro_batches(len(mine), config.train.micro_batch)
        batch_sums = np.zeros(3)
        for i, part in enumerate(chunks):
            rows = mine[part]
            obs, nbr, mask, future = batch_tensors(data, batch[rows], scale[rows], device,
                                                   config.train.target_stretch)
            distances = mode_distances(future, core.modes)
            # DDP all-reduces the gradients on the last pass only.
            last = i == len(chunks) - 1
            with model.no_sync() if world.distributed and not last else nullcontext():
                mode_index = distances.argmin(-1)
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
                    trajectory, scores = model(obs, nbr, mask, mode_index)
                    if distiller is not None:
                        taught = distiller(trajectory, scores, obs, nbr, mask, mode_index)
                parts = objective(trajectory.float(), scores.float(), future, distances)
                if distiller is not None:
                    parts["loss"] = parts["loss"] + taught["distill"].float()
                if penalty is not None:  # once per batch: the passes' shares sum to one
                    parts["loss"] = parts["loss"] + penalty()
                # DDP averages gradients over ranks; weighting each pass by its share of the
                # global batch makes the sum the gradient of the global batch's mean loss, even
                # when the shards differ by one scene.
                (parts["loss"] * (len(rows) * world.size / len(batch))).backward()
            batch_sums += np.array([parts[k].item() for k in ("loss", "reg", "cls")]) * len(rows)
        optimizer.step()
        if state.average is not None:
            state.average.update_parameters(core)
        sums += batch_sums
        seen += len(mine)
        on_batch(len(batch), batch_sums[0] / max(len(mine), 1))
    *totals, count = dist.all_reduce_sum(world, list(sums) + [float(seen)])
    return dict(zip(("loss", "reg", "cls"), (t / max(count, 1) for t in totals)))


def _save_epoch(out_dir: Path, state: RunState, config: RunConfig, epoch: int,
                val: dict[str, float], record: dict, improved: bool) -> None:
    """Rank 0: append the epoch's record, write best.pt if it improved, and always last.pt."""
    with open(out_dir / "metrics.jsonl", "a") as log:
        log.write(json.dumps(record) + "\n")
    summary = {"best_val_minFDE": state.best, "best_val_metrics": state.best_metrics,
               "best_epoch": state.best_epoch}
    if improved:  # best.pt stays small: no optimizer state
        save_checkpoint(out_dir / "best.pt", state.evaluated, config, epoch, val, summary)
    average = {} if state.average is None else {AVERAGE_KEY: state.average.state_dict()}
    save_checkpoint(out_dir / "last.pt", state.core, config, epoch, val,
                    {**summary, "optimizer": state.optimizer.state_dict(), **average})


def train(config: RunConfig, out_dir: Path, *, resume: bool = False, init: Path | None = None,
          show_progress: bool = True, backend: str = "auto") -> dict[str, float]:
    """Train one model; returns the best validation metrics. Rank 0 writes best.pt, last.pt,
    config.json and metrics.jsonl in ``out_dir``; with ``resume`` it continues from last.pt;
    ``init`` warm-starts a new run from another checkpoint's weights and motion modes."""
    device = dist.resolve_device(config.train.device)
    world = dist.init_world(backend, device)
    try:
        return _train(config, out_dir, resume, init, show_progress and world.is_main, world,
                      device)
    finally:
        dist.close_world(world)


def _train(config: RunConfig, out_dir: Path, resume: bool, init: Path | None,
           show_progress: bool, world: dist.World, device: torch.device) -> dict[str, float]:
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
        if config.train.precision == "bf16" and not dist.native_bf16(device):
            print("warning: train.precision=bf16 on a device without native bf16 (no "
                  f"{' or '.join(dist.NATIVE_BF16_FLAGS)}): autocast is emulated and slower "
                  "than fp32", flush=True)
    distiller = distiller_for(config, device)
    state = _start(config, out_dir, resume, init, train_scenes, world, device,
                   None if distiller is None else distiller.teacher)
    if init is not None and state.start_epoch == 0:  # a resumed warm start has its score
        _score_pretrained(state, val_scenes, config, init, out_dir, world)
    penalty = finetune_guards.apply(config.train, state.core, init)
    model = dist.wrap(world, state.core, device)
    objective = GcfObjective(config.loss)
    n_train, epochs = len(train_scenes), config.train.epochs
    sampler = dist.EpochSampler(n_train, config.train.batch_size, config.train.seed, world)
    patience = patience_epochs(config.train, len(sampler))
    if world.is_main and patience != config.train.patience:
        # a run can stop only before an epoch that has patience + 1 epochs before it
        budget = ": the budget ends first" if patience >= epochs - 1 else ""
        print(f"early stopping: patience {config.train.patience} epochs of {len(sampler)} "
              f"steps stretched to {patience} epochs (train.patience_steps="
              f"{config.train.patience_steps}){budget}", flush=True)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                  TimeRemainingColumn(), TextColumn("{task.fields[status]}"),
                  disable=not show_progress) as progress:
        task = progress.add_task("train", total=n_train * (epochs - state.start_epoch),
                                 status="")
        for epoch in range(state.start_epoch, epochs):
            if state.stalled(epoch, patience, config.train.min_epochs):
                if world.is_main:
                    progress.console.print(f"early stop after epoch {epoch}: no better "
                                           f"validation minFDE since epoch "
                                           f"{state.best_epoch + 1}")
                break
            # Seeded per epoch, so that a resumed run draws what an uninterrupted one would.
            sampler.set_epoch(epoch)
            torch.manual_seed(config.train.seed * 100003 + epoch + 7919 * world.rank)
            tic = time.perf_counter()
            losses = _train_epoch(
                model, state, objective, distiller, penalty, train_scenes, config, epoch,
                sampler, world, device,
                lambda n, loss: progress.update(task, advance=n,
                                                status=f"epoch {epoch + 1} loss {loss:.3f}"))
            train_s = time.perf_counter() - tic
            val = validate(state.evaluated, val_scenes, config.model.top_k, world)
            divergence = dist.replica_divergence(world, state.core)
            improved = val["minFDE"] < state.best
            if improved:
                state.best, state.best_epoch, state.best_metrics = val["minFDE"], epoch, val
            if world.is_main:
                record = {"epoch": epoch + 1, **{f"train_{k}": v for k, v in losses.items()},
                          **{f"val_{k}": v for k, v in val.items()}, "train_s": train_s,
                          "samples_per_s": n_train / train_s, "world_size": world.size,
                          "lr": state.optimizer.param_groups[0]["lr"],
                          "replica_max_abs_diff": divergence, "best": improved}
                _save_epoch(out_dir, state, config, epoch, val, record, improved)
                progress.console.print(
                    f"epoch {epoch + 1}/{epochs}  loss {losses['loss']:.4f}  "
                    f"val minADE {val['minADE']:.3f}  minFDE {val['minFDE']:.3f}"
                    f"{'  *' if improved else ''}  ({n_train / train_s:.0f} samples/s)")
            dist.barrier(world)
    return state.best_metrics or {}
