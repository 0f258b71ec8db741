"""How far a held-out scene's walkers are from what its model trained on.

Per checkpoint: the targets' mean observed speed (median and 90th percentile) on its training and
its scored split, and the mode bank's own reach there: the mean over scenes of the smallest
final displacement between the future and any of the K bank modes (eq. 19's modes, before the
model refines them), in the target frame. A bank built from slower walkers than the scored ones
cannot reach their endpoints, and the refinement has to make up the rest.

    python bench/scene_shift.py runs/accuracy/{eth,hotel,univ,zara1,zara2}-gcf-s0/best.pt \
        [--json bench/results/scene-shift-gcf-s0.json]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gcf_rt.scene import Scenes, normalize
from gcf_train.checkpoint import load_checkpoint
from gcf_train.data.sources import load_split
from gcf_train.metrics.min_fde import min_fde

COMPARED = ("train", "test")  # what the model trained on, what it is scored on


def mean_speed(scenes: Scenes, dt: float) -> np.ndarray:
    """Per scene [B], the target's mean speed over its observed steps, m/s."""
    steps = np.diff(scenes.target_obs, axis=1)
    return np.hypot(steps[..., 0], steps[..., 1]).mean(1) / dt


def bank_reach(scenes: Scenes, modes: np.ndarray) -> np.ndarray:
    """Per scene [B], the smallest distance between the future's endpoint and any bank mode's
    [K, T, 2] endpoint, in the target frame (metres)."""
    return min_fde(modes[None], normalize(scenes).target_future)  # the bank as every scene's k


def shift(path: Path) -> dict:
    checkpoint = load_checkpoint(path)
    data, spec = checkpoint.config.data, checkpoint.spec
    modes = checkpoint.model.modes.numpy()
    row = {"checkpoint": str(path), "data": data.name, "k_modes": len(modes)}
    for split in COMPARED:
        scenes = load_split(data, spec, split)
        speed = mean_speed(scenes, spec.dt)
        row[split] = {"scenes": len(speed), "speed_median": float(np.median(speed)),
                      "speed_p90": float(np.quantile(speed, 0.9)),
                      "bank_min_fde": float(bank_reach(scenes, modes).mean())}
    return row


def markdown(rows: list[dict]) -> str:
    lines = ["| data | K | " + " | ".join(f"{s}: speed median / p90 (m/s) | {s}: bank minFDE"
                                          for s in COMPARED) + " |",
             "|---|---|" + "---|---|" * len(COMPARED)]
    for r in rows:
        cells = " | ".join(f"{r[s]['speed_median']:.2f} / {r[s]['speed_p90']:.2f} | "
                           f"{r[s]['bank_min_fde']:.3f}" for s in COMPARED)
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
