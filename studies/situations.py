"""Where two checkpoints differ: validation minFDE per situation, split into terciles.

The paper credits the MAE and the HID with the interactive and the multimodal cases. If they
help, a GCF checkpoint should gain most over its Base in the terciles with close or many
neighbours and with the most lateral motion. Each situation's terciles come from the ground
truth and the inputs of the scored scenes, never from a model, so both checkpoints are
scored on the same scenes (paired). Validation by default, because test is scored once by the
study; ``--split test`` asks where a held-out scene's gain lies once the study has scored it
(nothing selects on it).

    python -m studies.situations runs/accuracy/synth-gcf-s0/best.pt runs/accuracy/synth-base-s0/best.pt \
        [--split val] [--json studies/results/situations-synth-s0.json]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gcf_rt.scene import NormalizedScenes, normalize
from gcf_train.checkpoint import Checkpoint, load_checkpoint
from gcf_train.data.sources import SPLITS, load_split
from gcf_train.inference import predict_normalized
from gcf_train.metrics.min_fde import min_fde

TERCILES = ("low", "mid", "high")


def situations(scenes: NormalizedScenes) -> dict[str, np.ndarray]:
    """Per scene, in the target frame (metres): what the situation terciles are made from. The
    lateral offset is |y| at the horizon, the speed at t0 and its change |v(T) - v(0)| per step,
    the nearness minus the distance at t0 (so "high" is close)."""
    obs, future = scenes.target_obs, scenes.target_future
    t0 = scenes.neighbor_obs[:, :, -1]  # [B, N, 2]; the target is at the origin at t0
    distance = np.hypot(t0[..., 0], t0[..., 1])
    # A slot can hold the target itself (target_as_neighbor): the one at distance 0.
    others = scenes.neighbor_mask & (distance > 1e-6)
    gap = np.where(others, distance, np.inf)
    speed_in = np.hypot(*(obs[:, -1] - obs[:, -2]).T)
    speed_out = np.hypot(*(future[:, -1] - future[:, -2]).T)
    return {"lateral offset at T": np.abs(future[:, -1, 1]),
            "speed at t0": speed_in,
            "speed change over T": np.abs(speed_out - speed_in),
            "neighbours": others.sum(1).astype(float),
            "nearness of the nearest neighbour": -gap.min(1)}


def final_errors(ckpt: Checkpoint, scenes: NormalizedScenes) -> np.ndarray:
    """Best-of-top-k final displacement per scene [B]."""
    trajectories, _, _ = predict_normalized(ckpt.model, scenes, ckpt.config.model.top_k)
    return min_fde(trajectories, scenes.target_future)


def tercile_table(features: dict[str, np.ndarray], errors: dict[str, np.ndarray]) -> list[dict]:
    rows = [{"situation": "all", "tercile": "-", "scenes": len(next(iter(errors.values()))),
             **{model: float(e.mean()) for model, e in errors.items()}}]
    for name, values in features.items():
        finite = np.isfinite(values)
        cuts = np.quantile(values[finite], [1 / 3, 2 / 3])
        # A value on a cut goes below it, so ties (standing targets, neighbour counts) share a
        # tercile; one that ties make empty is left out. No neighbour: the "far" end.
        bins = np.where(finite, np.digitize(values, cuts, right=True), 0)
        for b, label in enumerate(TERCILES):
            pick = bins == b
            if not pick.any():
                continue
            row = {"situation": name, "tercile": label, "scenes": int(pick.sum())}
            row.update({model: float(e[pick].mean()) for model, e in errors.items()})
            rows.append(row)
    return rows


def markdown(rows: list[dict], first: str, second: str) -> str:
    lines = [f"| situation | tercile | scenes | {first} minFDE | {second} minFDE | change |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        change = 100 * (r[first] / r[second] - 1)
        lines.append(f"| {r['situation']} | {r['tercile']} | {r['scenes']:,} | {r[first]:.3f} | "
                     f"{r[second]:.3f} | {change:+.1f} % |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", type=Path, help="checkpoint, e.g. a GCF run's best.pt")
    parser.add_argument("second", type=Path, help="checkpoint on the same data, e.g. its Base")
    parser.add_argument("--split", default="val", choices=SPLITS)
    parser.add_argument("--json", type=Path, help="also write the table here")
    args = parser.parse_args()
    if args.first.resolve() == args.second.resolve():
        parser.error("the two checkpoints are one file")
    ckpts = {path: load_checkpoint(path) for path in (args.first, args.second)}
    first = ckpts[args.first]
    scenes = normalize(load_split(first.config.data, first.spec, args.split))
    one_run = args.first.parent == args.second.parent  # then the file names tell them apart
    errors = {f"{c.config.model.variant} ({path.parent.name}{'/' + path.name if one_run else ''})":
              final_errors(c, scenes) for path, c in ckpts.items()}
    names = list(errors)
    rows = tercile_table(situations(scenes), errors)
    text = markdown(rows, *names)
    print(text)
    if args.json:
        table = {"checkpoints": [str(p) for p in ckpts], "split": args.split, "rows": rows}
        args.json.write_text(json.dumps(table, indent=1) + "\n")


if __name__ == "__main__":
    main()
