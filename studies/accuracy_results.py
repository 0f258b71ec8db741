"""The accuracy study's records: one JSON per finished run, and the merged summary.

Reading never rewrites a record.
"""
from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

from studies.runner import RESULTS, write_record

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
