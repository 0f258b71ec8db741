"""Declarative run configuration: TOML presets under ``configs/`` plus ``--set key=value`` overrides.

Every section is a frozen dataclass; an unknown section or key fails with a close-match hint, and
override values are parsed as TOML literals (``model.encoder="standard"``, ``train.epochs=3``).
"""
from __future__ import annotations

import difflib
import tomllib
from dataclasses import asdict, dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, Mapping

from gcf_rt.contract import VARIANTS, ColumnMap, check_top_k
from gcf_rt.errors import GcfError
from gcf_rt.spec import SceneSpec
from gcf_train.modules.hid import HID_CONTEXT_NORMS
from gcf_train.modules.mae import MAE_ATTENTION_FORMS

LR_SCHEDULES = ("constant", "cosine", "step")
# What each source's tracks are; a csv file could hold anything, so it says "unknown" until the
# config names it (data.agent_type).
SOURCE_AGENT_TYPES = {"synth": "vehicle", "eth_ucy": "pedestrian", "csv": "unknown"}


@dataclass(frozen=True)
class DataConfig:
    """Where scenes come from. ``source``: "synth", "eth_ucy" or "csv"."""

    source: str = "synth"
    name: str = "synth"
    # What the agents are ("vehicle", "pedestrian", "cyclist", ...), carried into the export's
    # metadata; None: the source's (SOURCE_AGENT_TYPES), see `resolved_agent_type`.
    agent_type: str | None = None
    # eth_ucy: the scene held out for validation and test (leave-one-scene-out); its files live
    # under $GCF_DATA_DIR/eth_ucy/<scene>/. "all": train and validate on every recording.
    held_out_scene: str = "zara1"
    # synth: scenario and the seeds that make each split (test seeds never train).
    scenario: str = "mixed"
    train_seeds: list[int] = field(default_factory=lambda: [1, 2])
    val_seeds: list[int] = field(default_factory=lambda: [101])
    test_seeds: list[int] = field(default_factory=lambda: [201])
    duration_s: float = 600.0
    # csv: one or more files per split, with their column mapping and time unit.
    train_files: list[str] = field(default_factory=list)
    val_files: list[str] = field(default_factory=list)
    test_files: list[str] = field(default_factory=list)
    columns: ColumnMap = field(default_factory=ColumnMap)
    time_unit: float = 1.0
    dt_in: float | None = None  # input sampling interval, seconds; None: infer from the data
    # Keep every n-th last-observation step of the training split (1 = all windows).
    train_stride: int = 1
    eval_stride: int = 1

    @property
    def resolved_agent_type(self) -> str:
        """``agent_type``, or the source's when the config leaves it unset."""
        return self.agent_type or SOURCE_AGENT_TYPES[self.source]


@dataclass(frozen=True)
class ModelConfig:
    encoder: str = "mae"  # "standard" (TUTR-style self-attention) | "mae" (eqs. 4-10)
    decoder: str = "hid"  # "standard" (cross-attention) | "hid" (eqs. 11-19)
    d_model: int = 128
    heads: int = 4
    encoder_layers: int = 2
    decoder_layers: int = 1
    ffn_mult: int = 2
    dropout: float = 0.1
    k_modes: int = 100
    top_k: int = 20
    # Bounds of the learnable fusion weight lambda of eq. (15); the paper gives no values.
    lambda_min: float = 0.0
    lambda_max: float = 1.0
    # Gate of eq. (17): one scalar per mode ("scalar") or one per channel ("vector").
    gate: str = "scalar"
    # Defaults of keys added after the first release reproduce the models trained before them;
    # the presets under configs/ carry the values chosen by validation (README, "Choices").
    # Reading of eqs. (9)-(10): "literal" | "pairwise" | "dot" (modules/mae.py).
    mae_attention: str = "literal"
    # G^neig of eq. (13) as written ("none") or LayerNorm-ed onto c_k's scale ("layernorm").
    hid_context_norm: str = "none"

    @property
    def variant(self) -> str:
        return next(k for k, v in VARIANTS.items() if v == (self.encoder, self.decoder))


@dataclass(frozen=True)
class LossConfig:
    cls_weight: float = 1.0
    reg_weight: float = 1.0
    # Eq. (23) writes the norm but calls it squared: "norm" (default) or "squared".
    soft_label_distance: str = "norm"
    smooth_l1_beta: float = 1.0


@dataclass(frozen=True)
class TrainConfig:
    # The most epochs; with `patience` > 0 training stops earlier on a validation plateau.
    epochs: int = 30
    batch_size: int = 256
    # Scenes per forward/backward pass (0: the whole batch). The optimizer still steps once per
    # batch on the batch's mean gradient, so this bounds activation memory without changing the
    # recipe: 64 takes the synth preset's step from 2.07 to 0.83 GB peak RSS.
    micro_batch: int = 0
    lr: float = 1e-3
    # Learning rate per step: "constant" | "cosine" (to lr * lr_min_ratio at `epochs`) | "step"
    # (times lr_gamma every lr_step_epochs), after a linear warm-up over warmup_epochs.
    lr_schedule: str = "constant"
    warmup_epochs: float = 0.0
    lr_min_ratio: float = 0.01
    lr_step_epochs: int = 10
    lr_gamma: float = 0.5
    # Stop after this many epochs without a better validation minFDE (0: run every epoch).
    patience: int = 0
    # Early stopping never ends a run before this many epochs, so that under a decaying schedule
    # a plateau is judged only once the small steps have come (0: from the first epoch).
    min_epochs: int = 0
    # Scale augmentation (section 3.1.3): "uniform" on 1 +- scale_aug, or "normal" N(1, scale_aug^2).
    scale_aug: float = 0.05
    scale_aug_dist: str = "uniform"
    # Motion-mode bank (eq. 1): k-means over the training futures, each first smoothed by a
    # centred moving average of mode_smoothing steps (1: none), plus, for each fraction f in
    # mode_segments, its first f of the horizon stretched over the whole horizon (slower and
    # stopping versions of the same path).
    mode_smoothing: int = 1
    mode_segments: list[float] = field(default_factory=list)
    kmeans_seed: int = 0
    seed: int = 0
    threads: int = 2
    # bf16 autocast for the forward pass on CPU (AMX) or GPU; weights and optimizer stay fp32.
    precision: str = "fp32"
    # "cpu" | "cuda" | "auto" (cuda when available); each torchrun rank takes its LOCAL_RANK GPU.
    device: str = "cpu"

    def check(self) -> None:
        """Refuse values that mean nothing, naming the key."""
        bounds = {"epochs": self.epochs >= 1, "batch_size": self.batch_size >= 1,
                  "micro_batch": self.micro_batch >= 0,
                  "lr": self.lr > 0, "warmup_epochs": self.warmup_epochs >= 0,
                  "lr_min_ratio": 0 <= self.lr_min_ratio <= 1,
                  "lr_step_epochs": self.lr_step_epochs >= 1, "lr_gamma": 0 < self.lr_gamma <= 1,
                  "patience": self.patience >= 0, "min_epochs": self.min_epochs >= 0,
                  "scale_aug": 0 <= self.scale_aug < 1,
                  "threads": self.threads >= 1,
                  # an even window has no centre, so it would shift the smoothed path in time
                  "mode_smoothing": self.mode_smoothing >= 1 and self.mode_smoothing % 2 == 1,
                  "mode_segments": all(0 < f < 1 for f in self.mode_segments)}
        for key, ok in bounds.items():
            if not ok:
                raise GcfError(f"train.{key}={getattr(self, key)!r} is out of range")


@dataclass(frozen=True)
class RunConfig:
    data: DataConfig = field(default_factory=DataConfig)
    scene: SceneSpec = field(default_factory=SceneSpec)
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def __post_init__(self) -> None:
        _check_choice("data.source", self.data.source, tuple(SOURCE_AGENT_TYPES))
        agent_type = self.data.agent_type
        if agent_type is not None and not (isinstance(agent_type, str) and agent_type.strip()):
            raise GcfError(f"data.agent_type={agent_type!r} must be a non-empty string")
        _check_choice("model.encoder", self.model.encoder, ("standard", "mae"))
        _check_choice("model.decoder", self.model.decoder, ("standard", "hid"))
        _check_choice("model.gate", self.model.gate, ("scalar", "vector"))
        _check_choice("model.mae_attention", self.model.mae_attention, MAE_ATTENTION_FORMS)
        _check_choice("model.hid_context_norm", self.model.hid_context_norm, HID_CONTEXT_NORMS)
        _check_choice("train.lr_schedule", self.train.lr_schedule, LR_SCHEDULES)
        _check_choice("train.scale_aug_dist", self.train.scale_aug_dist, ("uniform", "normal"))
        _check_choice("train.precision", self.train.precision, ("fp32", "bf16"))
        _check_choice("train.device", self.train.device, ("cpu", "cuda", "auto"))
        self.train.check()
        _check_choice("loss.soft_label_distance", self.loss.soft_label_distance,
                      ("norm", "squared"))
        check_top_k(self.model.top_k, self.model.k_modes,
                    "model.top_k={top_k} must be in 1..k_modes={limit}")
        if self.model.d_model % self.model.heads:
            raise GcfError(f"model.d_model={self.model.d_model} is not divisible by "
                           f"model.heads={self.model.heads}")


_CLASSES = {"data": DataConfig, "scene": SceneSpec, "model": ModelConfig, "loss": LossConfig,
            "train": TrainConfig}


def _check_choice(key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise GcfError(f"{key}={value!r} is not one of {list(allowed)}")


def _hint(name: str, options) -> str:
    close = difflib.get_close_matches(name, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def from_dict(values: Mapping[str, Any]) -> RunConfig:
    """Build a config from nested dicts, rejecting unknown sections and keys."""
    sections = {}
    for section, body in values.items():
        if section not in _CLASSES:
            raise GcfError(f"unknown config section {section!r}{_hint(section, _CLASSES)}")
        sections[section] = _build(_CLASSES[section], body, section)
    return RunConfig(**sections)


def _build(cls: type, body: Mapping[str, Any], where: str) -> Any:
    """``cls`` from a table; a key whose default is a dataclass (``data.columns``) takes a table."""
    known = {f.name: f for f in fields(cls)}
    values = {}
    for key, value in body.items():
        if key not in known:
            raise GcfError(f"unknown config key {where}.{key}{_hint(key, known)}")
        nested = known[key].default_factory
        if is_dataclass(nested):
            if not isinstance(value, Mapping):
                names = sorted(f.name for f in fields(nested))
                raise GcfError(f"{where}.{key} must be a table of {names}")
            value = _build(nested, value, f"{where}.{key}")
        values[key] = value
    return cls(**values)


# Data keys renamed since checkpoints were first written; `upgrade_saved` reads the old ones.
_RENAMED_DATA_KEYS = {"scene": "held_out_scene"}
_OLD_COLUMN_KEYS = {"time_col": "time", "id_col": "agent", "x_col": "x", "y_col": "y"}


def upgrade_saved(values: Mapping[str, Any]) -> dict[str, Any]:
    """A saved config (checkpoint) in today's keys: ``data.scene`` -> ``data.held_out_scene``,
    ``data.*_col`` -> ``data.columns``, ``data.dt_in = 0`` (the old "infer") -> None."""
    data = {_RENAMED_DATA_KEYS.get(k, k): v for k, v in values.get("data", {}).items()
            if k not in _OLD_COLUMN_KEYS}
    old_columns = {new: values["data"][old] for old, new in _OLD_COLUMN_KEYS.items()
                   if old in values.get("data", {})}
    if old_columns:
        data["columns"] = old_columns
    if data.get("dt_in") == 0:
        data["dt_in"] = None
    return {**values, "data": data}


def parse_override(text: str) -> tuple[str, str, Any]:
    """``section.key=value`` with a TOML literal value (bare words are taken as strings)."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise GcfError(f"override {text!r} is not of the form section.key=value")
    path, raw = text.split("=", 1)
    section, key = path.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return section, key, value


def read_preset(path: Path, _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A preset's tables; a top-level ``base = "other.toml"`` (relative to this file) is read
    first and this file's keys override it, table by table, so that presets sharing a recipe
    state it once."""
    if path.resolve() in _seen:
        raise GcfError("presets include each other in a loop", path=str(path))
    try:
        values = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise GcfError("no such config file", path=str(path)) from None
    except tomllib.TOMLDecodeError as err:
        raise GcfError(f"not valid TOML: {err}", path=str(path)) from None
    base = values.pop("base", None)
    if base is None:
        return values
    if not isinstance(base, str):
        raise GcfError(f"base = {base!r} must be the file name of another preset",
                       path=str(path))
    merged = read_preset(path.parent / base, _seen + (path.resolve(),))
    for section, body in values.items():  # a non-table is left for from_dict to refuse
        merged[section] = {**merged.get(section, {}), **body} if isinstance(body, dict) else body
    return merged


def load_config(path: str | Path | None, overrides: list[str] = (),
                variant: str | None = None) -> RunConfig:
    """Read a TOML preset (or the defaults), apply a variant and ``--set`` overrides."""
    values = {} if path is None else read_preset(Path(path))
    if variant is not None:
        if variant not in VARIANTS:
            raise GcfError(f"unknown variant {variant!r}{_hint(variant, VARIANTS)}; "
                           f"choose from {list(VARIANTS)}")
        encoder, decoder = VARIANTS[variant]
        values.setdefault("model", {}).update(encoder=encoder, decoder=decoder)
    for text in overrides:
        section, key, value = parse_override(text)
        *tables, last = key.split(".")  # data.columns.time=frame sets one key of a table
        body = values.setdefault(section, {})
        for table in tables:
            body = body.setdefault(table, {})
            if not isinstance(body, dict):
                raise GcfError(f"override {text!r}: {section}.{table} is not a table")
        body[last] = value
    return from_dict(values)


def with_updates(config: RunConfig, **sections: dict[str, Any]) -> RunConfig:
    """A copy of ``config`` with some keys of some sections replaced."""
    return replace(config, **{name: replace(getattr(config, name), **body)
                              for name, body in sections.items()})
