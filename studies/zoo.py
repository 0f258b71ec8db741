"""models/zoo/: the published leave-one-scene-out checkpoints, one per ETH/UCY scene held out
(``models/zoo/<scene>.pt``), and their index ``models/zoo/zoo.json``: per checkpoint its SHA-256,
size, best epoch, test metrics beside constant velocity, and the commands that made and scored
it. A study that trains them (``python -m studies.fidelity --zoo``) publishes through here; the
`pedestrian` card's held-out table is generated from the index (scripts/model_card_tables.py).
"""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import NamedTuple

from studies.runner import ROOT, write_record

ZOO = ROOT / "models" / "zoo"
INDEX = "zoo.json"


class Finished(NamedTuple):
    """What the study knows of one finished model."""

    checkpoint: Path  # the run's selected checkpoint; absent on a fresh clone (runs/ is not kept)
    best_epoch: int
    test: dict  # `gcf eval --json`'s record: the model's metrics and constant velocity's
    command: str  # the training command
    test_command: str


def publish(finished: dict[str, Finished], owed: list[str]) -> tuple[Path, dict]:
    """Copy each finished checkpoint to ``models/zoo/<name>.pt`` (keeping a published one whose
    run folder is gone) and write the index; ``owed`` lists the names still to finish."""
    ZOO.mkdir(parents=True, exist_ok=True)
    entries = {}
    for name, done in finished.items():
        target = ZOO / f"{name}.pt"
        if done.checkpoint.is_file():
            shutil.copyfile(done.checkpoint, target)
        elif not target.is_file():
            raise SystemExit(f"{name}: finished, but neither {done.checkpoint} nor {target} is")
        data = target.read_bytes()
        entries[name] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data),
                         "best_epoch": done.best_epoch, "test": done.test["gcf"],  # GCF only
                         "cv": done.test["cv"], "command": done.command,
                         "test_command": done.test_command}
    stale = sorted(p.name for p in ZOO.glob("*.pt") if p.stem not in entries)
    for name in stale:  # a checkpoint the index no longer names would pass for a published one
        (ZOO / name).unlink()
    index = {"models": entries, "missing": owed}
    return write_record(ZOO / INDEX, index), index


def load() -> dict:
    return json.loads((ZOO / INDEX).read_text())
