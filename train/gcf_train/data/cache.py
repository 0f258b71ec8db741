"""On-disk cache of built scene arrays, keyed by everything that shapes them.

The key covers the recordings (paths with size and mtime, or the synthetic recipes), the scene
spec, the loader options and the cache format, so a stale cache is never read back. Each split is
one folder of ``.npy`` files, opened memory-mapped: a training process touches only the pages of
the scenes it batches, so memory per process stays bounded however large the split.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

from gcf_rt.atomic import atomic_path
from gcf_rt.errors import GcfError
from gcf_rt.scene import Scenes

FORMAT = 2
_FIELDS = ("target_obs", "neighbor_obs", "neighbor_mask", "target_future", "agent",
           "neighbor_agent", "step", "n_dropped", "agent_names")


def cache_dir() -> Path:
    return Path(os.environ.get("GCF_CACHE_DIR", Path.home() / ".cache" / "gcf"))


def _fingerprint(name: str) -> list:
    path = Path(name)
    if path.is_file():
        st = path.stat()
        return [str(path.resolve()), st.st_size, st.st_mtime_ns]
    return [name]


def cache_key(names: list[str], spec, options: dict[str, Any]) -> str:
    blob = json.dumps({"recordings": [_fingerprint(n) for n in names], "spec": spec.to_dict(),
                       "options": options, "format": FORMAT}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def cached_scenes(names: list[str], spec, options: dict[str, Any],
                  build: Callable[[], Scenes]) -> Scenes:
    """The scenes of a split from the cache (memory-mapped), or built, stored atomically, and
    then read back the same way."""
    folder = cache_dir() / f"scenes-{cache_key(names, spec, options)}"
    if not (folder / "done").is_file():
        scenes = build()
        folder.parent.mkdir(parents=True, exist_ok=True)
        try:
            with atomic_path(folder) as tmp:
                tmp.mkdir()
                for field in _FIELDS:
                    value = getattr(scenes, field)
                    if field == "agent_names":  # object in memory; fixed-width on disk, no pickle
                        value = np.asarray(value, dtype=str)
                    np.save(tmp / f"{field}.npy", value, allow_pickle=False)
                (tmp / "done").write_text("")
        except GcfError:
            if not (folder / "done").is_file():  # else another process stored it first
                raise
    return Scenes(**{f: np.load(folder / f"{f}.npy", mmap_mode="r", allow_pickle=False)
                     for f in _FIELDS})
