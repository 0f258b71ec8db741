"""Declarative run configuration: TOML presets under ``configs/`` plus ``--set key=value`` overrides.

Every section is a frozen dataclass; an unknown section or key fails with a close-match hint, and
override values are parsed as TOML literals (``model.encoder="standard"``, ``train.epochs=3``).
"""
from __future__ import annotations

import difflib
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

from gcf_rt.contract import VARIANTS, check_top_k
from gcf_rt.errors import GcfError
from gcf_rt.spec import SceneSpec


@dataclass(frozen=True)
class DataConfig:
    """Where scenes come from. ``source``: "synth", "eth_ucy" or "csv"."""

    source: str = "synth"
    name: str = "synth"
    # eth_ucy: the held-out scene; its files live under $GCF_DATA_DIR/eth_ucy/<scene>/.
    scene: str = "zara1"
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
    time_col: str = "t"
    id_col: str = "agent_id"
    x_col: str = "x"
    y_col: str = "y"
    time_unit: float = 1.0
    dt_in: float = 0.0  # 0: infer from the data
    # Keep every n-th last-observation step of the training split (1 = all windows).
    train_stride: int = 1
    eval_stride: int = 1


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
    epochs: int = 30
    batch_size: int = 256
    lr: float = 1e-3
    scale_aug: float = 0.05
    seed: int = 0
    threads: int = 2
    kmeans_seed: int = 0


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
        _check_choice("data.source", self.data.source, ("synth", "eth_ucy", "csv"))
        _check_choice("model.encoder", self.model.encoder, ("standard", "mae"))
        _check_choice("model.decoder", self.model.decoder, ("standard", "hid"))
        _check_choice("model.gate", self.model.gate, ("scalar", "vector"))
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
        cls = _CLASSES[section]
        known = {f.name: f for f in fields(cls)}
        for key in body:
            if key not in known:
                raise GcfError(f"unknown config key {section}.{key}"
                               f"{_hint(key, known)}")
        sections[section] = cls(**body)
    return RunConfig(**sections)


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


def load_config(path: str | Path | None, overrides: list[str] = (),
                variant: str | None = None) -> RunConfig:
    """Read a TOML preset (or the defaults), apply a variant and ``--set`` overrides."""
    values: dict[str, dict[str, Any]] = {}
    if path is not None:
        try:
            values = tomllib.loads(Path(path).read_text())
        except FileNotFoundError:
            raise GcfError("no such config file", path=str(path)) from None
        except tomllib.TOMLDecodeError as err:
            raise GcfError(f"not valid TOML: {err}", path=str(path)) from None
    if variant is not None:
        if variant not in VARIANTS:
            raise GcfError(f"unknown variant {variant!r}{_hint(variant, VARIANTS)}; "
                           f"choose from {list(VARIANTS)}")
        encoder, decoder = VARIANTS[variant]
        values.setdefault("model", {}).update(encoder=encoder, decoder=decoder)
    for text in overrides:
        section, key, value = parse_override(text)
        values.setdefault(section, {})[key] = value
    return from_dict(values)


def with_updates(config: RunConfig, **sections: dict[str, Any]) -> RunConfig:
    """A copy of ``config`` with some keys of some sections replaced."""
    return replace(config, **{name: replace(getattr(config, name), **body)
                              for name, body in sections.items()})
