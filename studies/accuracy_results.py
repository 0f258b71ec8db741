"""The accuracy study's records: one JSON per finished run, and the merged summary.

Reading never rewrites a record.
"""
from __future__ import annotations

import datetime as dt
import hashlib
import json
import shutil
from pathlib import Path

from studies.runner import RESULTS, ROOT, write_record

PER_RUN = RESULTS / "accuracy"


def record_path(name: str) -> Path:
    return PER_RUN / f"{name}.json"


def is_finished(name: str) -> bool:
    return record_path(name).exists()


def write_run(name: str, record: dict) -> Path:
    return write_record(record_path(name), record)


def load_runs() -> list[dict]:
    """Every finished run, by name."""
    return [json.loads(path.read_text()) for path in sorted(PER_RUN.glob("*.json"))]


def summary_stem(day: dt.date | None = None) -> Path:
    """``studies/results/accuracy-<date>``: the merged runs (.json) and their report (.md)."""
    return RESULTS / f"accuracy-{(day or dt.date.today()).isoformat()}"


def write_summary(runs: list[dict], stem: Path) -> Path:
    return write_record(stem.with_suffix(".json"), {"runs": runs})


ZOO = ROOT / "models" / "zoo"


def publish_zoo(run_dir_of, names: list[str]) -> tuple[Path, dict]:
    """Copy each finished run's selected checkpoint into ``models/zoo/<name>.pt`` and write
    ``models/zoo/zoo.json``: per checkpoint its SHA-256, size, test metrics and command, and the
    names still missing (published when they finish). Returns the file and its contents."""
    ZOO.mkdir(parents=True, exist_ok=True)
    entries, missing = {}, [name for name in names if not is_finished(name)]
    for name in names:
        if name in missing:
            continue
        record = json.loads(record_path(name).read_text())
        target, selected = ZOO / f"{name}.pt", run_dir_of(name) / "best.pt"
        if selected.exists():
            shutil.copyfile(selected, target)
        elif not target.exists():  # runs/ is not committed: a fresh clone has only models/zoo/
            raise SystemExit(f"{name}: its record is in, but neither {selected} nor {target} is")
        data = target.read_bytes()
        entries[name] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data),
                         "best_epoch": record["best_epoch"],
                         "test": record["test"][record["variant"]], "cv": record["test"]["cv"],
                         "command": record["command"]}
    index = {"models": entries, "missing": missing}
    return write_record(ZOO / "zoo.json", index), index
