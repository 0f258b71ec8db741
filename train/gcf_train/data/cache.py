"""On-disk cache of built scene arrays, keyed by everything that shapes them.

The key covers the recording (path with size and mtime, or the synthetic recipe), the scene
spec, the loader options and the cache format, so a stale cache can never be read back.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

from gcf_rt.scene import Scenes

FORMAT = 1
_FIELDS = ("target_obs", "neighbor_obs", "neighbor_mask", "target_future", "agent",
           "neighbor_agent", "step", "n_dropped", "agent_names")


def cache_dir() -> Path:
    return Path(os.environ.get("GCF_CACHE_DIR", Path.home() / ".cache" / "gcf"))


def _key(name: str, spec, options: dict[str, Any]) -> str:
    stat = None
    path = Path(name)
    if path.is_file():
        st = path.stat()
        stat = [str(path.resolve()), st.st_size, st.st_mtime_ns]
    blob = json.dumps({"name": name, "stat": stat, "spec": spec.to_dict(), "options": options,
                       "format": FORMAT}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def cached_scenes(name: str, spec, options: dict[str, Any], build: Callable[[], Scenes]) -> Scenes:
    """Load the scenes of one recording from the cache, or build and store them atomically."""
    path = cache_dir() / f"scenes-{_key(name, spec, options)}.npz"
    if path.is_file():
        with np.load(path, allow_pickle=False) as z:
            return Scenes(**{f: z[f] for f in _FIELDS})
    scenes = build()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
    np.savez(tmp, **{f: getattr(scenes, f) for f in _FIELDS})
    os.replace(tmp, path)
    return scenes
