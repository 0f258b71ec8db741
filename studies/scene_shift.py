"""How far a held-out scene's walkers are from what its model trained on.

Per checkpoint: the targets' mean observed speed (median and 90th percentile) on its training and
its scored split, and the mode bank's own reach there: the mean over scenes of the smallest
final displacement between the future and any of the K bank modes (eq. 19's modes, before the
model refines them), in the target frame. A bank built from slower walkers than the scored ones
cannot reach their endpoints, and the refinement has to make up the rest. The speed-unit reach
asks whether a bank in units of speed would: the same k-means (eq. 1, the preset's smoothing and
sub-segments) over the training futures divided by their target's observed speed, every mode then
stretched by the scored scene's own speed.

    python -m studies.scene_shift runs/accuracy/{eth,hotel,univ,zara1,zara2}-gcf-s0/best.pt \
        [--json studies/results/scene-shift-gcf-s0.json]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gcf_rt.scene import Scenes
from gcf_train.checkpoint import load_checkpoint
from gcf_train.config import RunConfig
from gcf_train.data.sources import load_split
from gcf_train.metrics.min_fde import min_fde
from gcf_train.modes import fit_motion_modes, mode_bank_futures
from gcf_train.train import normalized_futures

COMPARED = ("train", "test")  # what the model trained on, what it is scored on
STANDING_SPEED = 0.1  # m/s; slower walkers count as this fast, so no future is divided by ~0


def mean_speed(scenes: Scenes, dt: float) -> np.ndarray:
    """Per scene [B], the target's mean speed over its observed steps, m/s."""
    steps = np.diff(scenes.target_obs, axis=1)
    return np.hypot(steps[..., 0], steps[..., 1]).mean(1) / dt


def bank_reach(futures: np.ndarray, modes: np.ndarray,
               scale: np.ndarray | None = None) -> np.ndarray:
    """Per scene [B], the smallest distance between the future's endpoint (target frame,
    [B, T, 2]) and any bank mode's [K, T, 2] endpoint, in metres; ``scale`` [B] stretches the
    whole bank per scene (None: the bank as built)."""
    banks = modes[None] if scale is None else modes[None] * scale[:, None, None, None]
    return min_fde(banks, futures)


def walking_speed(speed: np.ndarray) -> np.ndarray:
    """The speed a bank in speed units is scaled by: no slower than STANDING_SPEED."""
    return np.maximum(speed, STANDING_SPEED)


def speed_unit_bank(futures: np.ndarray, speed: np.ndarray, config: RunConfig) -> np.ndarray:
    """The run's k-means bank [K, T, 2] rebuilt over training futures [M, T, 2] (target frame)
    in units of their target's observed speed [M] (seconds: metres over m/s)."""
    in_seconds = futures / walking_speed(speed)[:, None, None]
    return fit_motion_modes(mode_bank_futures(in_seconds, config.train.mode_smoothing,
                                              config.train.mode_segments),
                            config.model.k_modes, config.train.kmeans_seed)


def shift(path: Path) -> dict:
    checkpoint = load_checkpoint(path)
    data, spec = checkpoint.config.data, checkpoint.spec
    modes = checkpoint.model.modes.numpy()
    row = {"checkpoint": str(path), "data": data.name, "k_modes": len(modes)}
    scenes = {split: load_split(data, spec, split) for split in COMPARED}
    speed = {split: mean_speed(s, spec.dt) for split, s in scenes.items()}
    future = {split: normalized_futures(s) for split, s in scenes.items()}
    unit_bank = speed_unit_bank(future["train"], speed["train"], checkpoint.config)
    for split in COMPARED:
        unit_reach = bank_reach(future[split], unit_bank, walking_speed(speed[split]))
        row[split] = {"scenes": len(speed[split]), "speed_median": float(np.median(speed[split])),
                      "speed_p90": float(np.quantile(speed[split], 0.9)),
                      "bank_min_fde": float(bank_reach(future[split], modes).mean()),
                      "speed_unit_bank_min_fde": float(unit_reach.mean())}
    return row


def markdown(rows: list[dict]) -> str:
    lines = ["| data | K | " + " | ".join(f"{s}: speed median / p90 (m/s) | {s}: bank minFDE | "
                                          f"{s}: speed-unit bank minFDE"
                                          for s in COMPARED) + " |",
             "|---|---|" + "---|---|---|" * len(COMPARED)]
    for r in rows:
        cells = " | ".join(f"{r[s]['speed_median']:.2f} / {r[s]['speed_p90']:.2f} | "
                           f"{r[s]['bank_min_fde']:.3f} | {r[s]['speed_unit_bank_min_fde']:.3f}"
                           for s in COMPARED)
        lines.append(f"| {r['data']} | {r['k_modes']} | {cells} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ckpts", type=Path, nargs="+", help="checkpoints (best.pt)")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args()
    rows = [shift(path) for path in args.ckpts]
    print(markdown(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
