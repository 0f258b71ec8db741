"""Helpers for the runtime tests: CLI runners, file writers, model metadata surgery."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnxruntime as ort
from typer.testing import CliRunner

from gcf_rt import TrackTable
from gcf_rt.cli import app


def run_cli(*args: object) -> subprocess.CompletedProcess[str]:
    """Run ``gcf-rt`` in a fresh interpreter, as a user would (what a user sees on failure)."""
    return subprocess.run([sys.executable, "-m", "gcf_rt.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def invoke_cli(*args: object) -> subprocess.CompletedProcess[str]:
    """Run ``gcf-rt`` in this process (faster); an unexpected exception fails the test."""
    result = CliRunner().invoke(app, [str(a) for a in args])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return subprocess.CompletedProcess(args, result.exit_code, result.stdout, result.stderr)


def write_csv(path: Path, header: list[str], rows: list[list[object]]) -> Path:
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def table_rows(table: TrackTable) -> list[list[object]]:
    """A table's rows as (t, agent_id, x, y), full precision."""
    names = table.agent_names[table.agent]
    return [[repr(float(t)), str(a), repr(float(x)), repr(float(y))]
            for t, a, (x, y) in zip(table.time, names, table.xy)]


def read_prediction_csv(path_or_text: Path | str) -> dict[tuple[str, float, int, int], tuple]:
    """CLI CSV rows keyed by (agent_id, t0, mode, step) -> (probability, t, x, y)."""
    text = path_or_text.read_text() if isinstance(path_or_text, Path) else path_or_text
    rows = list(csv.DictReader(text.splitlines()))
    return {(r["agent_id"], float(r["t0"]), int(r["mode"]), int(r["step"])):
            (float(r["probability"]), float(r["t"]), float(r["x"]), float(r["y"])) for r in rows}


def model_props(path: Path) -> dict[str, str]:
    options = ort.SessionOptions()
    return dict(ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
                .get_modelmeta().custom_metadata_map)


def copy_with_metadata(src: Path, dst: Path, props: dict[str, str]) -> Path:
    """Copy an ONNX file with its ``metadata_props`` replaced, without the onnx package.

    ModelProto keeps metadata as repeated field 14 of (key=1, value=2) strings; every other
    top-level field is copied byte for byte.
    """
    data, out, i = src.read_bytes(), bytearray(), 0
    while i < len(data):
        start = i
        key, i = _read_varint(data, i)
        wire = key & 7
        if wire == 0:
            _, i = _read_varint(data, i)
        elif wire == 2:
            length, i = _read_varint(data, i)
            i += length
        else:
            i += {1: 8, 5: 4}[wire]
        if key >> 3 != 14:
            out += data[start:i]
    for name, value in props.items():
        out += _length_delimited(14, _length_delimited(1, name.encode())
                                 + _length_delimited(2, value.encode()))
    dst.write_bytes(bytes(out))
    return dst


def _read_varint(data: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, i


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        low, value = value & 0x7F, value >> 7
        out.append(low | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _length_delimited(field: int, payload: bytes) -> bytes:
    return _varint(field << 3 | 2) + _varint(len(payload)) + payload


def moving(scenes_target_obs: np.ndarray, metres: float = 0.5) -> np.ndarray:
    """Rows whose target moved at least ``metres`` over its history (a defined heading)."""
    span = scenes_target_obs[:, -1] - scenes_target_obs[:, 0]
    return np.hypot(span[:, 0], span[:, 1]) >= metres
