"""The checkpoints of the shipped models (`gcf_rt.registry` names them), which this package
carries so that ``gcf train --init highway`` works wherever gcf is installed.

``python -m gcf_train.shipped NAME`` prints ``<preset> <models folder> <split>`` for
scripts/ship_model.sh: the preset that makes the model, the folder of the package that ships its
ONNX files, and the split its figures are scored on (test, or validation where the preset trains
on every recording and so has no test split).
"""
from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path

from gcf_rt.errors import GcfError
from gcf_rt.registry import REGISTRY, RENAMED, registered

CHECKPOINTS = resources.files("gcf_train").joinpath("checkpoints")


def checkpoint_path(name: str) -> Path:
    """The checkpoint a registered model was exported from (GcfError for another name)."""
    return Path(str(CHECKPOINTS.joinpath(f"{registered(name).name}.pt")))


def is_shipped_name(value: str | Path) -> bool:
    """A registered name, or one from before 0.2.0 (`registered` warns and renames it)."""
    return str(value) in {entry.name for entry in REGISTRY} | set(RENAMED)


def resolve_checkpoint(value: str | Path) -> Path:
    """A checkpoint file, or a shipped model's name (``highway``) for its checkpoint."""
    return checkpoint_path(str(value)) if is_shipped_name(value) else Path(value)


def existing_checkpoint(value: str | Path) -> Path:
    """`resolve_checkpoint`, refused with GcfError (naming the shipped names) when there is no
    such file: what every command taking ``--ckpt`` or ``--init`` checks before any work."""
    path = resolve_checkpoint(value)
    if not path.is_file():
        raise GcfError(f"no such checkpoint, nor a shipped model's name "
                       f"({', '.join(entry.name for entry in REGISTRY)})", path=str(value))
    return path


def score_split(name: str) -> str:
    from gcf_train.config import load_config

    data = load_config(registered(name).preset).data
    return "val" if data.source == "eth_ucy" and data.held_out_scene == "all" else "test"


if __name__ == "__main__":
    entry = registered(sys.argv[1])
    print(entry.preset, entry.models_dir(), score_split(entry.name))
