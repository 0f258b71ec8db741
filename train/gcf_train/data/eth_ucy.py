"""ETH/UCY in the Social-GAN leave-one-scene-out split (``$GCF_DATA_DIR/eth_ucy``, see SOURCE.md).

Files are tab-separated ``frame ped x y`` in metres. As in the standard protocol, windows run over
consecutive *unique* annotated frames, so frame-id gaps are ignored: each unique frame becomes
one 0.4 s step.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.track_csv import read_tracks_csv
from gcf_rt.tracks import ColumnMap, TrackTable, table_from_arrays

SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
# Held-out scene value that trains on every recording's train part and validates on every val part.
ALL = "all"
STEP_S = 0.4  # annotation interval of every ETH/UCY file (2.5 Hz)


def data_root() -> Path:
    """``$GCF_DATA_DIR`` (default ``../shared/data``, relative to the working directory)."""
    return Path(os.environ.get("GCF_DATA_DIR", "../shared/data"))


def split_files(scene: str, split: str, root: Path | None = None) -> list[Path]:
    """The files of ``split`` with ``scene`` held out; with ``ALL``, the train or val parts of
    every recording (the pedestrian model's data), which leaves no scene to test on."""
    if scene == ALL:
        return _all_recordings(split, root)
    if scene not in SCENES:
        raise GcfError(f"unknown ETH/UCY scene {scene!r}; choose from {[*SCENES, ALL]}")
    folder = (root or data_root()) / "eth_ucy" / scene / split
    files = sorted(folder.glob("*.txt"))
    if not files:
        raise GcfError(f"no ETH/UCY files in {folder}; set GCF_DATA_DIR to the folder that "
                       "holds eth_ucy/")
    return files


def _all_recordings(split: str, root: Path | None) -> list[Path]:
    if split == "test":
        raise GcfError(f"held_out_scene={ALL!r} trains on every scene, so it has no test split; "
                       "score the model on a scene's validation split or a recording of your own")
    # Each scene's folder holds the parts of every *other* recording; the union over the five
    # folders is every recording once (the copies of a part are the same file, see SOURCE.md).
    by_name: dict[str, Path] = {}
    for scene in SCENES:
        for path in split_files(scene, split, root):
            by_name.setdefault(path.name, path)
    return [by_name[name] for name in sorted(by_name)]


def read_recording(path: Path) -> TrackTable:
    """One recording, with time = rank of the unique frame x 0.4 s."""
    raw = read_tracks_csv(path, ColumnMap(time="0", agent="1", x="2", y="3"), header=False)
    _, rank = np.unique(raw.time, return_inverse=True)
    return table_from_arrays(rank * STEP_S, raw.agent_names[raw.agent], raw.xy,
                             source=str(path), lines=raw.line)
