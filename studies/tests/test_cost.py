"""The cost study's bookkeeping: timing runs of one day kept apart, each ratio within its run."""
from __future__ import annotations

import datetime as dt
import json

from studies import cost


def _cost(ms: float) -> dict:
    return {"mflops_per_agent": 1.0, "train_samples_per_s": 1.0,
            "cpp_ms_per_agent": {"b64_t1": ms}}


def _write(path, run: str, points: dict[str, float]) -> None:
    path.write_text(json.dumps({"date": run[:10], "run": run,
                                "points": {k: _cost(v) for k, v in points.items()}}))


def test_a_days_later_timing_run_gets_its_own_file_and_wins(tmp_path, monkeypatch):
    monkeypatch.setattr(cost, "RECORDS", tmp_path)
    today, small, kept = cost.reference_name("synth"), "synth-gcf-small", "synth-gcf-kept"
    first = dt.datetime(2026, 12, 23, 9, 5)
    assert cost.timing_path(first).name == "timing-2026-12-23.json"
    _write(cost.timing_path(first), cost.run_name(first), {today: 4.0, small: 2.0, kept: 1.0})
    later = dt.datetime(2026, 12, 23, 21, 30)
    assert cost.timing_path(later).name == "timing-2026-12-23T2130.json"
    _write(cost.timing_path(later), cost.run_name(later), {today: 2.0, small: 0.5})

    timed = cost.timings()
    assert timed[small].date == "2026-12-23T2130"
    assert timed[small].cost["cpp_ms_per_agent"]["b64_t1"] == 0.5
    assert timed[small].reference["cpp_ms_per_agent"]["b64_t1"] == 2.0  # the same run's
    # a point the later run did not time keeps its own run, and that run's reference
    assert timed[kept].date == "2026-12-23T0905"
    assert timed[kept].reference["cpp_ms_per_agent"]["b64_t1"] == 4.0
