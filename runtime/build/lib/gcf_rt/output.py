"""Prediction writers: CSV (one row per predicted point) and JSON (one object per scene).

Times are written in the input's own time units: ``t0 = step * dt / time_unit`` and
``t = t0 + s * dt / time_unit`` for predicted step ``s`` = 1..T_pred. Rows are ordered by t0, then
agent (code order), then mode rank, then step. The C++ CLI writes the same CSV, so the two diff.
"""
from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import IO, Any, Iterator

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.predictor import Prediction

CSV_HEADER = ("agent_id", "t0", "mode", "probability", "step", "t", "x", "y")
FORMATS = (".csv", ".json")


def format_number(value: float) -> str:
    """The one float format of every text output (shared with the C++ CLI)."""
    return "%.10g" % value


def write_prediction(prediction: Prediction, path: str | Path | None, time_unit: float) -> None:
    """Write to ``path`` as CSV or JSON by its extension, or CSV to stdout when None."""
    if path is None:
        write_csv(prediction, sys.stdout, time_unit)
        return
    path = Path(path)
    check_output_path(path)
    try:
        with path.open("w", newline="", encoding="utf-8") as stream:
            (write_json if path.suffix.lower() == ".json" else write_csv)(
                prediction, stream, time_unit)
    except OSError as err:
        raise GcfError(f"cannot write: {err.strerror}", path=str(path)) from None


def check_output_path(path: str | Path) -> None:
    """Refuse an output name whose extension picks no format (before any work is done)."""
    if Path(path).suffix.lower() not in FORMATS:
        raise GcfError(f"unknown output format; use one of {', '.join(FORMATS)}", path=str(path))


def write_csv(prediction: Prediction, stream: IO[str], time_unit: float) -> None:
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(CSV_HEADER)
    for scene in _scenes(prediction, time_unit):
        agent_id, t0 = scene["agent_id"], format_number(scene["t0"])
        for mode in scene["modes"]:
            rank, probability = mode["mode"], format_number(mode["probability"])
            for step, (t, x, y) in enumerate(zip(mode["t"], mode["x"], mode["y"]), start=1):
                writer.writerow((agent_id, t0, rank, probability, step, format_number(t),
                                 format_number(x), format_number(y)))


def write_json(prediction: Prediction, stream: IO[str], time_unit: float) -> None:
    document = {"time_unit": time_unit, "dt": prediction.dt,
                "predictions": list(_scenes(prediction, time_unit))}
    json.dump(document, stream, indent=1)
    stream.write("\n")


def _scenes(prediction: Prediction, time_unit: float) -> Iterator[dict[str, Any]]:
    """Each scene in output order, times in input units: agent_id, t0, and per mode its rank,
    probability, model mode index and the t/x/y of every predicted step."""
    if prediction.agent is None:
        raise GcfError("only predictions made from tracks carry agent ids and times to write")
    dt = prediction.dt
    t_pred = prediction.trajectories.shape[2]
    offsets = [s * dt / time_unit for s in range(1, t_pred + 1)]
    for row in np.lexsort((prediction.agent, prediction.step)):
        t0 = int(prediction.step[row]) * dt / time_unit
        modes = []
        for rank in range(prediction.trajectories.shape[1]):
            xy = prediction.trajectories[row, rank]
            modes.append({"mode": rank, "probability": float(prediction.probabilities[row, rank]),
                          "mode_index": int(prediction.mode_indices[row, rank]),
                          "t": [t0 + offset for offset in offsets],
                          "x": xy[:, 0].tolist(), "y": xy[:, 1].tolist()})
        yield {"agent_id": str(prediction.agent_names[prediction.agent[row]]), "t0": t0,
               "modes": modes}
