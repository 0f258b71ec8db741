"""The training recipe's options: schedule, early stopping, mode bank, augmentation, precision,
device, and the config checks that refuse values that mean nothing."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from gcf_rt.errors import GcfError
from gcf_rt.registry import registered
from gcf_train import distributed as dist
from gcf_train.checkpoint import load_checkpoint
from gcf_train.config import PRESETS, TrainConfig, load_config
from gcf_train.data.sources import load_split
from gcf_train.modes import mode_bank_futures, smooth, stretched_prefix
from gcf_train.schedule import learning_rate
from gcf_train.train import (PRETRAINED_SCORE, SCENE_FIELDS, WEIGHT_FIELDS, RunState,
                             augmentation_scales, micro_batches, patience_epochs, train)
from gcf_train.shipped import checkpoint_path

CONFIGS = Path(str(PRESETS))


def test_constant_schedule_with_linear_warm_up():
    cfg = TrainConfig(lr=1e-3, warmup_epochs=2.0, lr_schedule="constant")
    assert learning_rate(cfg, 0.0) == pytest.approx(1e-5)  # never a zero step
    assert learning_rate(cfg, 1.0) == pytest.approx(5e-4)
    assert learning_rate(cfg, 2.0) == learning_rate(cfg, 7.3) == pytest.approx(1e-3)


def test_cosine_schedule_runs_from_lr_to_the_floor_at_the_budget():
    cfg = TrainConfig(lr=1e-3, epochs=11, warmup_epochs=1.0, lr_schedule="cosine",
                      lr_min_ratio=0.1)
    assert learning_rate(cfg, 1.0) == pytest.approx(1e-3)
    assert learning_rate(cfg, 6.0) == pytest.approx(1e-4 + 0.5 * 9e-4)  # half-way
    assert learning_rate(cfg, 11.0) == pytest.approx(1e-4)
    rates = [learning_rate(cfg, e) for e in np.linspace(1, 11, 41)]
    assert all(a >= b for a, b in zip(rates, rates[1:]))


def test_step_schedule_halves_every_step():
    cfg = TrainConfig(lr=1e-3, lr_schedule="step", lr_step_epochs=4, lr_gamma=0.5,
                      warmup_epochs=0.0)
    assert [learning_rate(cfg, e) for e in (0, 3.9, 4, 8.5)] == pytest.approx(
        [1e-3, 1e-3, 5e-4, 2.5e-4])


def test_early_stopping_counts_epochs_after_the_best():
    state = RunState(core=None, optimizer=None, best_epoch=3)  # 0-based epoch 3 was best
    assert not state.stalled(5, patience=2)  # only epoch 4 has run since the best
    assert state.stalled(6, patience=2)  # epochs 4 and 5 brought nothing better
    assert not state.stalled(100, patience=0)
    assert not RunState(core=None, optimizer=None).stalled(10, patience=1)  # nothing trained
    # a plateau before min_epochs is not read: the run goes on until 8 epochs have run
    assert not state.stalled(7, patience=2, min_epochs=8)
    assert state.stalled(8, patience=2, min_epochs=8)


def steps_per_epoch(windows: int, batch_size: int = 256) -> int:
    return len(dist.EpochSampler(windows, batch_size, 0, dist.World()))


@pytest.mark.parametrize("preset, windows", [
    ("highway-large", 13_335), ("pedestrian-large", 30_553),
    ("univ", 9_874)])  # the fewest training windows of the scene presets
def test_patience_in_steps_leaves_the_full_size_presets_as_recorded(preset, windows):
    """Their patience in epochs already spans more than train.patience_steps, so the stops the
    studies recorded under patience in epochs alone are the stops the presets make now."""
    recipe = load_config(preset).train
    assert patience_epochs(recipe, steps_per_epoch(windows)) == recipe.patience


def test_patience_in_steps_outlasts_a_small_sets_noisy_epochs():
    recipe = load_config("highway-large").train  # patience 5 epochs, at least 250 steps
    # the 1,800 training windows: 8 steps an epoch, so 5 epochs are only 40 steps
    assert steps_per_epoch(1_800) == 8 and patience_epochs(recipe, 8) == 32
    assert patience_epochs(TrainConfig(patience=5, patience_steps=0), 8) == 5  # epochs only
    assert patience_epochs(TrainConfig(patience=0, patience_steps=250), 8) == 0  # never stops
    assert patience_epochs(TrainConfig(patience=2, patience_steps=21), 10) == 3  # rounds up
    assert TrainConfig().patience_steps == recipe.patience_steps  # the default is synth's


def test_smoothing_keeps_lines_and_length():
    line = np.arange(1, 13, dtype=np.float64)[None, :, None] * np.array([1.0, 0.5])
    assert smooth(line, 1) is line
    smoothed = smooth(line, 5)
    assert smoothed.shape == line.shape
    np.testing.assert_allclose(smoothed[:, 2:-2], line[:, 2:-2])  # a line is its own average
    jitter = line + np.array([0.0, 0.3])[None, None] * (-1) ** np.arange(12)[None, :, None]
    assert np.abs(smooth(jitter, 3) - line)[:, 1:-1].max() < 0.11  # 0.3 -> 0.1


def test_stretched_prefix_is_the_same_path_at_a_fraction_of_the_speed():
    steps = np.arange(1, 13, dtype=np.float64)
    walk = np.stack([steps * 1.2, np.zeros(12)], -1)[None]
    half = stretched_prefix(walk, 0.5)
    np.testing.assert_allclose(half[0, :, 0], steps * 0.6)
    np.testing.assert_allclose(half[0, -1], walk[0, 5])  # ends where the 6th step was
    bank = mode_bank_futures(np.repeat(walk, 4, 0), smoothing=3, segments=[0.25, 0.5])
    assert bank.shape == (12, 12, 2)


def test_normal_augmentation_has_the_configured_spread():
    rng = np.random.default_rng(0)
    normal = augmentation_scales(TrainConfig(scale_aug=0.05, scale_aug_dist="normal"), rng, 20000)
    assert abs(normal.mean() - 1) < 2e-3 and abs(normal.std() - 0.05) < 2e-3
    uniform = augmentation_scales(TrainConfig(scale_aug=0.05), rng, 20000)
    assert uniform.min() >= 0.95 and uniform.max() <= 1.05


def test_the_target_stretch_scales_the_targets_axes_and_no_preset_sets_it():
    """TUTR's eth-only stretch (train.target_stretch): the target's history and future per axis
    of its frame, the neighbours untouched; identity by default, in every shipped preset."""
    from gcf_train.train import batch_tensors

    config = load_config(CONFIGS / "smoke.toml")
    scenes = load_split(config.data, config.scene, "train")
    index, scale = np.arange(4), np.full(4, 1.1)
    plain = batch_tensors(scenes, index, scale, torch.device("cpu"))
    stretched = batch_tensors(scenes, index, scale, torch.device("cpu"), [1.9, 0.4])
    for i in (0, 3):  # target history, target future
        torch.testing.assert_close(stretched[i], plain[i] * torch.tensor([1.9, 0.4]))
    for i in (1, 2):  # neighbours and their mask
        assert torch.equal(stretched[i], plain[i])
    for preset in sorted(p.stem for p in CONFIGS.glob("*.toml")):
        assert load_config(preset).train.target_stretch == [1.0, 1.0], preset
    for bad in ("[1.9]", "[1.9, 0.0]", '["a", 1.0]'):
        with pytest.raises(GcfError, match="train.target_stretch="):
            load_config(CONFIGS / "smoke.toml", [f"train.target_stretch={bad}"])


@pytest.mark.parametrize("override, message", [
    ("train.lr_schedule=linear", "train.lr_schedule='linear' is not one of"),
    ("train.precision=fp16", "train.precision='fp16' is not one of"),
    ("train.device=tpu", "train.device='tpu' is not one of"),
    ("model.mae_attention=bilinear", "model.mae_attention='bilinear' is not one of"),
    ("model.hid_context_norm=batchnorm", "is not one of"),
    ("train.mode_smoothing=4", "train.mode_smoothing=4 is out of range"),
    ("train.mode_segments=[0.5, 1.0]", "train.mode_segments=[0.5, 1.0] is out of range"),
    ("train.patience=-1", "train.patience=-1 is out of range"),
    ("train.min_epochs=-1", "train.min_epochs=-1 is out of range"),
    ("train.patience_steps=-1", "train.patience_steps=-1 is out of range"),
    ("train.lr_gamma=0", "train.lr_gamma=0 is out of range"),
    ("train.warmup_epochs=-1.0", "train.warmup_epochs=-1.0 is out of range"),
    ("train.micro_batch=-8", "train.micro_batch=-8 is out of range"),
    ("distill.temperature=0", "distill.temperature=0 is out of range"),
    ("distill.cls_weight=-1", "distill.cls_weight=-1 is out of range"),
    ("distill.tacher=highway", "did you mean 'teacher'"),
])
def test_recipe_values_that_mean_nothing_are_refused(override, message):
    with pytest.raises(GcfError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_config(CONFIGS / "smoke.toml", [override])


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_is_refused_clearly_without_a_gpu():
    with pytest.raises(GcfError, match="train.device='cuda' but torch sees no CUDA device"):
        dist.resolve_device("cuda")
    assert dist.resolve_device("auto") == torch.device("cpu") == dist.resolve_device("cpu")


def test_single_process_wrap_keeps_the_model_on_its_device():
    model = torch.nn.Linear(2, 2)
    assert dist.wrap(dist.World(), model, torch.device("cpu")) is model
    assert dist.init_world("gloo", torch.device("cpu")) == dist.World()


def test_native_bf16_is_read_from_the_cpu_flags(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("flags\t\t: fpu sse2 avx2 fma\n")
    assert not dist.native_bf16(torch.device("cpu"), cpuinfo)
    cpuinfo.write_text("flags\t\t: fpu avx512f avx512_bf16 amx_tile\n")
    assert dist.native_bf16(torch.device("cpu"), cpuinfo)
    assert dist.native_bf16(torch.device("cpu"), tmp_path / "absent")  # nothing claimed


def test_schedule_and_early_stopping(tmp_path):
    """The logged rate follows the cosine schedule; a learning rate too small to move any weight
    never improves on epoch 1, so patience 1 stops the run after epoch 2 of 5 (or after epoch 3,
    the first that min_epochs 3 lets it judge, or after epoch 4 when the patience must span more
    steps than two epochs have)."""
    overrides = ["train.epochs=5", "train.lr=1e-12", "train.lr_schedule=cosine",
                 "train.patience=1", "train.patience_steps=0", "model.mae_attention=dot",
                 "model.hid_context_norm=layernorm", "train.mode_smoothing=3",
                 "train.mode_segments=[0.5]"]
    config = load_config(CONFIGS / "smoke.toml", overrides)
    train(config, tmp_path, show_progress=False)
    records = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in records] == [1, 2] and [r["best"] for r in records] == [True, False]
    # the last step of epoch 2 lies between the schedule's values at epochs 1 and 2
    assert learning_rate(config.train, 2.0) < records[1]["lr"] < learning_rate(config.train, 1.0)
    # with min_epochs 3 the same plateau is read only after epoch 3
    train(load_config(CONFIGS / "smoke.toml", overrides + ["train.min_epochs=3"]),
          tmp_path / "min3", show_progress=False)
    assert len((tmp_path / "min3" / "metrics.jsonl").read_text().splitlines()) == 3
    # patience counted in steps: one step more than two epochs have stretches it to 3 epochs
    steps = steps_per_epoch(len(load_split(config.data, config.scene, "train")),
                            config.train.batch_size)
    train(load_config(CONFIGS / "smoke.toml", overrides + [f"train.patience_steps={2 * steps + 1}"]),
          tmp_path / "steps", show_progress=False)
    assert len((tmp_path / "steps" / "metrics.jsonl").read_text().splitlines()) == 4


def test_micro_batches_cover_the_batch_once():
    assert micro_batches(10, 4) == [slice(0, 4), slice(4, 8), slice(8, 12)]
    assert micro_batches(10, 0) == [slice(0, 10)] and micro_batches(10, 64) == [slice(0, 64)]
    assert micro_batches(0, 4) == [slice(0, 0)]  # an empty shard still joins the step


def test_micro_batches_give_the_whole_batch_step(tmp_path):
    """Passes of 7 scenes (uneven: batches of 32 leave a short last pass) give the same epoch as
    whole batches: the same loss and the same weights up to float summation order."""
    base = ["train.epochs=1", "model.dropout=0.0", "train.batch_size=32", "data.duration_s=40.0"]
    for name, extra in (("whole", []), ("micro", ["train.micro_batch=7"])):
        train(load_config(CONFIGS / "smoke.toml", base + extra), tmp_path / name,
              show_progress=False)
    whole, micro = ([json.loads(line) for line in (tmp_path / name / "metrics.jsonl")
                     .read_text().splitlines()][0] for name in ("whole", "micro"))
    assert micro["train_loss"] == pytest.approx(whole["train_loss"], rel=1e-5)
    assert micro["val_minFDE"] == pytest.approx(whole["val_minFDE"], rel=1e-4)
    flat = [torch.cat([t.reshape(-1).double() for t in load_checkpoint(
        tmp_path / name / "last.pt").model.state_dict().values()]) for name in ("whole", "micro")]
    assert float((flat[1] - flat[0]).norm() / flat[0].norm()) < 1e-5


def test_bf16_autocast_trains_to_a_finite_loss(tmp_path):
    # One short epoch: a CPU without native bf16 emulates it, many times slower than fp32.
    config = load_config(CONFIGS / "smoke.toml", ["train.precision=bf16", "data.duration_s=30",
                                                  "model.mae_attention=dot"])
    train(config, tmp_path, show_progress=False)
    (record,) = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert math.isfinite(record["train_loss"]) and math.isfinite(record["val_minFDE"])


def test_init_carries_weights_and_modes_but_not_the_optimizer(smoke_run, tmp_path):
    source = load_checkpoint(smoke_run / "best.pt")
    config = load_config(CONFIGS / "smoke.toml", ["train.lr=1e-12", "data.train_seeds=[3]"])
    train(config, tmp_path, init=smoke_run / "best.pt", show_progress=False)
    tuned = load_checkpoint(tmp_path / "last.pt")
    torch.testing.assert_close(tuned.model.modes, source.model.modes, rtol=0, atol=0)
    for name, weight in source.model.state_dict().items():  # a 1e-12 rate moves nothing
        torch.testing.assert_close(tuned.model.state_dict()[name], weight)
    # a fresh Adam: its step count is this run's one epoch, not the source's on top
    n_train = len(load_split(config.data, config.scene, "train"))
    batches = len(dist.EpochSampler(n_train, config.train.batch_size, 0, dist.World()))
    assert {int(s["step"]) for s in tuned.raw["optimizer"]["state"].values()} == {batches}
    assert tuned.config.data.train_seeds == [3]  # the new run's data, not the checkpoint's
    # scored before training as an epoch is: with weights that do not move, the same numbers
    score = json.loads((tmp_path / PRETRAINED_SCORE).read_text())
    (epoch,) = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert score["val"]["minFDE"] == pytest.approx(epoch["val_minFDE"], rel=1e-6)
    assert score["init"] == str(smoke_run / "best.pt") and score["val_scenes"] > 0


def test_init_refuses_a_checkpoint_of_another_shape(smoke_run, tmp_path):
    config = load_config(CONFIGS / "smoke.toml", ["model.d_model=64"])
    with pytest.raises(GcfError, match=r"--init: the checkpoint has model.d_model=32, the "
                                       r"config 64"):
        train(config, tmp_path, init=smoke_run / "best.pt", show_progress=False)


@pytest.mark.parametrize("preset, shipped", [("finetune-highway", "highway"),
                                             ("finetune-pedestrian", "pedestrian")])
def test_fine_tuning_presets_keep_the_shipped_models_shape(preset, shipped):
    """--init refuses a config of another shape; each fine-tuning preset fits its model (the
    preset that makes it, and its checkpoint where it ships), at a tenth of the rate and without
    warm-up."""
    config = load_config(preset)
    sources = [load_config(registered(shipped).preset)]
    if checkpoint_path(shipped).is_file():
        sources.append(load_checkpoint(checkpoint_path(shipped)).config)
    for source in sources:
        for section, names in (("model", WEIGHT_FIELDS), ("scene", SCENE_FIELDS)):
            assert {n: getattr(getattr(config, section), n) for n in names} == \
                {n: getattr(getattr(source, section), n) for n in names}
    assert config.train.lr == sources[0].train.lr / 10 and config.train.warmup_epochs == 0
    assert config.data.source == "csv"


def test_distillation_takes_the_teachers_modes_and_adds_its_terms(smoke_run, tmp_path):
    teacher = load_checkpoint(smoke_run / "best.pt")
    config = load_config(CONFIGS / "smoke.toml", ["model.d_model=16",
                                                  f'distill.teacher="{smoke_run / "best.pt"}"'])
    train(config, tmp_path / "taught", show_progress=False)
    student = load_checkpoint(tmp_path / "taught" / "last.pt")
    torch.testing.assert_close(student.model.modes, teacher.model.modes, rtol=0, atol=0)
    assert student.config.distill.teacher == str(smoke_run / "best.pt")
    # the same student without a teacher: the loss it reports lacks the teacher's terms
    train(load_config(CONFIGS / "smoke.toml", ["model.d_model=16"]), tmp_path / "alone",
          show_progress=False)
    losses = [json.loads((tmp_path / run / "metrics.jsonl").read_text())
              for run in ("taught", "alone")]
    assert losses[0]["train_loss"] > losses[0]["train_reg"] + losses[0]["train_cls"] - 1e-6
    assert losses[1]["train_loss"] == pytest.approx(losses[1]["train_reg"]
                                                    + losses[1]["train_cls"], rel=1e-5)


def test_distillation_loss_vanishes_when_the_student_is_the_teacher(smoke_run):
    from gcf_train.config import DistillConfig
    from gcf_train.losses.distill import DistillationLoss

    model = load_checkpoint(smoke_run / "best.pt").model.eval()
    loss = DistillationLoss(model, DistillConfig(temperature=2.0), smooth_l1_beta=1.0)
    rng = torch.Generator().manual_seed(0)
    obs = torch.randn(4, model.spec.t_obs, 2, generator=rng).cumsum(1)
    nbr = torch.randn(4, 3, model.spec.t_obs, 2, generator=rng)
    mask = torch.ones(4, 3, dtype=torch.bool)
    index = torch.arange(4)
    trajectory, scores = model(obs, nbr, mask, index)
    same = loss(trajectory, scores, obs, nbr, mask, index)
    assert float(same["kd_cls"]) == pytest.approx(0.0, abs=1e-6)
    assert float(same["kd_reg"]) == pytest.approx(0.0, abs=1e-6)
    other = loss(trajectory + 1.0, scores.flip(-1), obs, nbr, mask, index)
    assert float(other["kd_cls"]) > 0.01 and float(other["kd_reg"]) > 0.1


def test_distillation_refuses_a_teacher_of_other_modes(smoke_run, tmp_path):
    config = load_config(CONFIGS / "smoke.toml", ["model.k_modes=12",
                                                  f'distill.teacher="{smoke_run / "best.pt"}"'])
    with pytest.raises(GcfError, match=r"distill.teacher has model.k_modes=10, this run 12"):
        train(config, tmp_path, show_progress=False)
