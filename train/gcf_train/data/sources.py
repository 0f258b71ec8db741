"""Scenes for a split of any configured source: ETH/UCY, the synthetic ramp, or track CSVs.

Each recording (file or synthetic seed) is resampled and windowed on its own, so that agents of
different recordings never meet. Built splits are cached as arrays (see `cache`).
"""
from __future__ import annotations

import functools
import hashlib
from pathlib import Path
from typing import Callable

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.grid import resample
from gcf_rt.scene import Scenes, build_scenes
from gcf_rt.spec import SceneSpec
from gcf_rt.track_csv import read_tracks_csv
from gcf_rt.tracks import TrackTable
from gcf_train.config import DataConfig
from gcf_train.data import cache, eth_ucy

SPLITS = ("train", "val", "test")


def recordings(config: DataConfig, split: str) -> tuple[list[str], Callable[[str], TrackTable]]:
    """The recordings of a split, as cache-keyable names, and how to read one; the training
    split also has the rehearsal recordings (``data.rehearsal_seeds``)."""
    names, read = _own_recordings(config, split)
    if split != "train" or not config.rehearsal_seeds:
        return names, read
    if config.source == "synth":
        held_out = set(config.rehearsal_seeds) & set(config.val_seeds + config.test_seeds)
        if held_out:
            raise GcfError(f"data.rehearsal_seeds {sorted(held_out)} are validation or test "
                           "seeds of this synthetic source: they would train on what scores")
    rehearsal = [_synth_name(config.scenario, seed, config.rehearsal_duration_s)
                 for seed in config.rehearsal_seeds]
    return names + rehearsal, lambda name: _read_synth(name) if name in rehearsal else read(name)


def _synth_name(scenario: str, seed: int, duration_s: float) -> str:
    return f"synth:{scenario}:{seed}:{duration_s}:{_simulator_version()}"


@functools.cache
def _simulator_version() -> str:
    """The simulator's own source, hashed once a process: part of every recording's name, so
    that a changed generator can never be served from a cache built by an older one."""
    from gcf_train.data import synth

    return hashlib.sha256(Path(synth.__file__).read_bytes()).hexdigest()[:12]


def _read_synth(name: str) -> TrackTable:
    from gcf_train.data import synth

    _, scenario, seed, duration_s, _ = name.split(":")
    return synth.simulate(scenario, int(seed), float(duration_s))


def _own_recordings(config: DataConfig, split: str
                    ) -> tuple[list[str], Callable[[str], TrackTable]]:
    if config.source == "eth_ucy":
        return [str(p) for p in eth_ucy.split_files(config.held_out_scene, split)], \
            lambda name: eth_ucy.read_recording(Path(name))
    if config.source == "synth":
        seeds = {"train": config.train_seeds, "val": config.val_seeds,
                 "test": config.test_seeds}[split]
        return [_synth_name(config.scenario, seed, config.duration_s) for seed in seeds], \
            _read_synth
    files = {"train": config.train_files, "val": config.val_files,
             "test": config.test_files}[split]
    if not files:
        raise GcfError(f"data.{split}_files is empty for a csv source")
    return list(files), lambda name: read_tracks_csv(name, config.columns,
                                                     time_unit=config.time_unit)


def _recording_scenes(table: TrackTable, spec: SceneSpec, config: DataConfig, stride: int,
                      phases: list[float]) -> Scenes:
    parts = []
    for phase in phases:
        grid = resample(table, spec.dt, dt_in=config.dt_in, time_origin=phase)
        scenes = build_scenes(grid, spec, require_future=True)
        parts.append(scenes.take(np.flatnonzero(scenes.step % stride == 0)) if stride > 1
                     else scenes)
    return parts[0] if len(parts) == 1 else Scenes.concat(parts, spec, table.agent_names)


def load_split(config: DataConfig, spec: SceneSpec, split: str) -> Scenes:
    """Every scene (with its future) of one split, built once and cached (memory-mapped)."""
    stride = config.train_stride if split == "train" else config.eval_stride
    phases = config.train_phases if split == "train" else [0.0]
    names, read = recordings(config, split)
    options = {"dt_in": config.dt_in, "stride": stride, "time_unit": config.time_unit,
               "columns": list(config.columns.as_tuple())}
    if phases != [0.0]:  # a key only where it differs, so that existing caches stay valid
        options["phases"] = list(phases)
    return cache.cached_scenes(names, spec, options, lambda: concat_recordings(
        [_recording_scenes(read(n), spec, config, stride, phases) for n in names], spec))


def concat_recordings(parts: list[Scenes], spec: SceneSpec) -> Scenes:
    """Join scenes of several recordings; agent codes are offset so that they stay distinct."""
    names, shifted, offset = [], [], 0
    for part in parts:
        shift = lambda a: np.where(a >= 0, a + offset, -1)  # noqa: E731
        shifted.append(Scenes(part.target_obs, part.neighbor_obs, part.neighbor_mask,
                              part.target_future, part.agent + offset,
                              shift(part.neighbor_agent), part.step, part.n_dropped,
                              part.agent_names))
        names.append(part.agent_names)
        offset += len(part.agent_names)
    all_names = np.concatenate(names) if names else np.zeros(0, dtype=str)
    return Scenes.concat(shifted, spec, all_names)



