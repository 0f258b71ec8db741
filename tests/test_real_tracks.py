"""A real track file the team did not write (ETH/UCY biwi_hotel, BIWI Walking Pedestrians) end to
end through `gcf-rt predict`, with column mapping, as 25 fps frame numbers and as a 10 Hz file."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


def write(path: Path, header: list[str], rows) -> Path:
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(header)
        out.writerows(rows)
    return path


@pytest.fixture(scope="module")
def hotel(eth_ucy_root) -> np.ndarray:
    """(frame, ped, x, y) rows of the real recording, first 2000 frames (80 s at 25 fps)."""
    raw = np.loadtxt(eth_ucy_root / "eth_ucy" / "hotel" / "test" / "biwi_hotel.txt")
    return raw[raw[:, 0] < raw[:, 0].min() + 2000]


def to_10hz(rows: np.ndarray) -> list[tuple]:
    """Upsample each pedestrian 2.5 Hz -> 10 Hz by linear interpolation between annotations
    10 frames apart (never across an annotation gap); time column in 10 Hz frame numbers."""
    out = []
    for ped in np.unique(rows[:, 1]):
        track = rows[rows[:, 1] == ped]
        track = track[np.argsort(track[:, 0])]
        for a, b in zip(track, list(track[1:]) + [None]):
            out.append((a[0] / 2.5, int(ped), a[2], a[3]))
            if b is not None and b[0] - a[0] == 10:
                for s in (1, 2, 3):
                    w = s / 4
                    out.append((a[0] / 2.5 + s, int(ped), a[2] + w * (b[2] - a[2]),
                                a[3] + w * (b[3] - a[3])))
    return out


def predict(csv_path: Path, out: Path, *options: str) -> subprocess.CompletedProcess:
    cli = Path(sys.executable).with_name("gcf-rt")
    return subprocess.run([str(cli), "predict", str(csv_path), "--out", str(out), *options],
                          capture_output=True, text=True, timeout=300)


def read(path: Path, unit: float) -> dict:
    with open(path) as f:
        return {(r["agent_id"], round(float(r["t0"]) * unit, 6), int(r["mode"]), int(r["step"])):
                (float(r["x"]), float(r["y"])) for r in csv.DictReader(f)}


def test_real_pedestrian_file_with_mapped_columns_at_25fps_and_10hz(hotel, tmp_path):
    frames = write(tmp_path / "hotel_frames.csv", ["frame_id", "ped_id", "pos_x", "pos_y"],
                   [(int(f), int(p), x, y) for f, p, x, y in hotel])
    tenhz = write(tmp_path / "hotel_10hz.csv", ["frame", "track", "px", "py"], to_10hz(hotel))
    a = predict(frames, tmp_path / "a.csv", "--time-col", "frame_id", "--id-col", "ped_id",
                "--x-col", "pos_x", "--y-col", "pos_y", "--time-unit", "0.04")
    b = predict(tenhz, tmp_path / "b.csv", "--time-col", "frame", "--id-col", "track",
                "--x-col", "px", "--y-col", "py", "--time-unit", "0.1")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    assert "skipped" in a.stderr and "sampled every 0.4 s" in a.stderr
    assert "sampled every 0.1 s" in b.stderr
    at_25fps, at_10hz = read(tmp_path / "a.csv", 0.04), read(tmp_path / "b.csv", 0.1)
    assert len(at_25fps) > 1000 and at_25fps.keys() == at_10hz.keys()
    # The 10 Hz file resamples back onto exactly the annotated points: same predictions.
    diff = max(np.hypot(at_25fps[k][0] - at_10hz[k][0], at_25fps[k][1] - at_10hz[k][1])
               for k in at_25fps)
    assert diff < 1e-4
