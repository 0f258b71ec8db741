"""Self-contained checkpoints: everything export and evaluation need, written atomically."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from gcf_rt.atomic import atomic_path
from gcf_rt.errors import GcfError
from gcf_rt.normalize import CONVENTION, CONVENTION_VERSION, STATIONARY_EPS
from gcf_rt.spec import SceneSpec
from gcf_train import __version__
from gcf_train.config import RunConfig, from_dict, upgrade_saved
from gcf_train.model import GContextFormer

SCHEMA = 1


@dataclass
class Checkpoint:
    """A loaded checkpoint: the rebuilt model plus its provenance."""

    model: GContextFormer
    config: RunConfig
    epoch: int
    val_metrics: dict[str, float]
    sha256: str
    raw: dict[str, Any]

    @property
    def spec(self) -> SceneSpec:
        return self.config.scene


def convention() -> dict[str, Any]:
    return {"name": CONVENTION, "version": CONVENTION_VERSION, "stationary_eps": STATIONARY_EPS}


def save_checkpoint(path: Path, model: GContextFormer, config: RunConfig, epoch: int,
                    val_metrics: dict[str, float], extra: dict[str, Any] | None = None) -> None:
    """Written through `atomic_path`, so that a crash never leaves a truncated checkpoint."""
    payload = {"schema": SCHEMA, "package_version": __version__, "config": config.to_dict(),
               "convention": convention(), "model": model.state_dict(), "epoch": epoch,
               "val_metrics": val_metrics, **(extra or {})}
    with atomic_path(path) as temp:
        torch.save(payload, temp)


def _release(version: object) -> tuple[int, ...]:
    """``"0.2.0"`` -> (0, 2, 0); anything unreadable sorts as the oldest."""
    try:
        return tuple(int(part) for part in str(version).split("."))
    except ValueError:
        return (0,)


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Load and check a checkpoint; refuse other schemas, versions and conventions."""
    path = Path(path)
    try:
        blob = path.read_bytes()
    except FileNotFoundError:
        raise GcfError("no such checkpoint", path=str(path)) from None
    except OSError as err:
        raise GcfError(f"cannot read checkpoint: {err}", path=str(path)) from None
    try:
        import io

        raw = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt file
        raise GcfError(f"not a readable checkpoint ({type(err).__name__})", path=str(path)) \
            from None
    if not isinstance(raw, dict) or raw.get("schema") != SCHEMA:
        raise GcfError(f"checkpoint schema {raw.get('schema') if isinstance(raw, dict) else '?'}"
                       f" is not the supported {SCHEMA}", path=str(path))
    if _release(raw.get("package_version")) > _release(__version__):
        # an older gcf's checkpoint is read through `upgrade_saved`; a newer one may hold keys
        # or layers this version does not know
        raise GcfError(f"checkpoint is from gcf {raw.get('package_version')}, newer than this "
                       f"gcf {__version__}; upgrade gcf", path=str(path))
    if raw.get("convention") != convention():
        raise GcfError(f"checkpoint convention {raw.get('convention')} differs from "
                       f"{convention()}", path=str(path))
    config = from_dict(upgrade_saved(raw["config"]))
    model = GContextFormer(config.model, config.scene, raw["model"]["modes"])
    model.load_state_dict(raw["model"])
    model.eval()
    return Checkpoint(model, config, raw["epoch"], raw["val_metrics"],
                      hashlib.sha256(blob).hexdigest(), raw)
