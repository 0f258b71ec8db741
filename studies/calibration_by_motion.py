"""Top-mode calibration of a checkpoint, split into standing and moving targets.

The study's top-mode ECE (T = 1) is about 0.30 on hotel and zara2 and 0.05-0.10 elsewhere.
Those two held-out scenes have many people standing still; this splits the scored scenes by the
target's speed at t0 and reports, per group, the share of scenes, the mean top-mode probability,
how often the top mode is the closest one (the ECE's "correct"), the largest eq. (24) soft label
of its future (what training pulls the top probability towards), and the ECE at T = 1, at the
one temperature an export fits on the checkpoint's validation scenes, and at one temperature
per group fitted on that group's validation scenes (what conditioning T on speed would give).

Test by default, because that is where the study's figure comes from: this diagnoses a
checkpoint already scored, it selects nothing.

    python -m studies.calibration_by_motion runs/accuracy/hotel-gcf-s0/best.pt [--split val] \
        [--json studies/results/calibration-by-motion-hotel-gcf-s0.json]
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from gcf_rt.scene import NormalizedScenes, Scenes, normalize
from gcf_train.calibration import (fit_temperature, scores_from_probabilities,
                                   tempered_probabilities)
from gcf_train.checkpoint import Checkpoint, load_checkpoint
from gcf_train.data.sources import load_split
from gcf_train.inference import predict_normalized
from gcf_train.losses.soft_label import SoftLabelCrossEntropy, mode_distances
from gcf_train.metrics.calibration import TopModeECE, closest_mode
from gcf_train.model import GContextFormer

# Below this speed at t0 a target counts as standing (pedestrians walk at 1-1.5 m/s).
STANDING_M_S = 0.2


def motion_groups(scenes: Scenes, dt: float) -> dict[str, np.ndarray]:
    """Masks [B] of all, the standing and the moving targets, by the speed of their last
    observed step (world frame: the normalisation's rotation does not change a speed)."""
    step = scenes.target_obs[:, -1] - scenes.target_obs[:, -2]
    standing = np.hypot(step[:, 0], step[:, 1]) / dt < STANDING_M_S
    return {"all": np.ones(len(standing), bool), f"standing (< {STANDING_M_S} m/s)": standing,
            "moving": ~standing}


def group_rows(groups: dict[str, np.ndarray], predictions: np.ndarray, future: np.ndarray,
               probabilities: dict[str, np.ndarray], label_peak: np.ndarray) -> list[dict]:
    """Per non-empty group: its scenes and share, how often the top mode is the closest (the
    same at every temperature, which keeps the ranking), the mean soft-label peak, and per
    temperature label the mean top-mode probability and the ECE."""
    rows = []
    for name, mask in groups.items():
        if not mask.any():
            continue
        first = next(iter(probabilities.values()))[mask]
        correct = first.argmax(-1) == closest_mode(predictions[mask], future[mask])
        row = {"group": name, "scenes": int(mask.sum()), "share": float(mask.mean()),
               "top_is_closest": float(correct.mean()),
               "soft_label_peak": float(label_peak[mask].mean())}
        for label, p in probabilities.items():
            ece = TopModeECE()
            ece.update(predictions[mask], p[mask], future[mask])
            row[label] = {"confidence": float(p[mask].max(-1).mean()), "ECE": ece.compute()}
        rows.append(row)
    return rows


def markdown(rows: list[dict]) -> str:
    labels = [key for key in rows[0] if isinstance(rows[0][key], dict)]
    lines = ["| group | scenes | share | top mode is the closest | soft-label peak | "
             + " | ".join(f"mean top p, {t} | ECE, {t}" for t in labels) + " |",
             "|---|---|---|---|---|" + "---|---|" * len(labels)]
    for r in rows:
        cells = " | ".join(f"{r[t]['confidence']:.3f} | {r[t]['ECE']:.3f}" for t in labels)
        lines.append(f"| {r['group']} | {r['scenes']:,} | {r['share']:.0%} | "
                     f"{r['top_is_closest']:.3f} | {r['soft_label_peak']:.3f} | {cells} |")
    return "\n".join(lines)


def group_temperatures(scores: np.ndarray, closest: np.ndarray, groups: dict[str, np.ndarray],
                       fallback: float) -> dict[str, float]:
    """One temperature per group but "all" (the groups after it partition the scenes), each
    fitted on that group's scenes alone; ``fallback`` for a group with none."""
    return {name: fit_temperature(scores[mask], closest[mask]) if mask.any() else fallback
            for name, mask in list(groups.items())[1:]}


def soft_label_peak(checkpoint: Checkpoint, norm: NormalizedScenes) -> np.ndarray:
    """Per scene [B], the largest eq. (24) soft label that the training loss gives its future
    over the K modes of the checkpoint's bank: the top probability the head is trained towards."""
    distances = mode_distances(torch.from_numpy(norm.target_future), checkpoint.model.modes)
    loss = SoftLabelCrossEntropy(checkpoint.config.loss.soft_label_distance)
    return loss.labels(distances).max(-1).values.numpy()


def top_k_outputs(model: GContextFormer, scenes: Scenes, norm: NormalizedScenes,
                  k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For ``scenes`` and their normalised twin ``norm``: the world-frame top-k trajectories
    [B, k, T, 2], the kept scores [B, k] (log p at T = 1, which ``tempered_probabilities`` turns
    into the graph's output at any T) and the index of the closest kept mode [B]."""
    model.set_temperature(1.0)
    trajectories, probabilities, _ = predict_normalized(model, norm, k)
    world = norm.frame.inverse(trajectories)
    closest = closest_mode(world, scenes.target_future)
    return world, scores_from_probabilities(probabilities), closest


def diagnose(path: Path, split: str) -> dict:
    """The table for one checkpoint at T = 1, at the one temperature `gcf export` fits on the
    validation scenes, and at one temperature per motion group fitted on that group's
    validation scenes (what a speed-conditioned temperature would give)."""
    checkpoint = load_checkpoint(path)
    data, spec, k = checkpoint.config.data, checkpoint.spec, checkpoint.config.model.top_k
    val = load_split(data, spec, "val")  # what the export's fit sees
    _, val_scores, val_closest = top_k_outputs(checkpoint.model, val, normalize(val), k)
    # Scored like the study's `gcf eval`: every window (stride 1).
    scenes = load_split(replace(data, eval_stride=1), spec, split)
    norm = normalize(scenes)
    trajectories, scores, _ = top_k_outputs(checkpoint.model, scenes, norm, k)
    groups, val_groups = motion_groups(scenes, spec.dt), motion_groups(val, spec.dt)
    one = fit_temperature(val_scores, val_closest)
    fits = group_temperatures(val_scores, val_closest, val_groups, one)
    per_group = np.ones(len(scores))
    for name, temperature in fits.items():
        per_group[groups[name]] = temperature
    tempered = {"T = 1": tempered_probabilities(scores, 1.0),
                f"fitted T = {one:.3g}": tempered_probabilities(scores, one),
                "T per group": tempered_probabilities(scores, per_group[:, None])}
    rows = group_rows(groups, trajectories, scenes.target_future, tempered,
                      soft_label_peak(checkpoint, norm))
    return {"checkpoint": str(path), "split": split, "top_k": k, "temperature": one,
            "temperature_per_group": fits, "standing_m_s": STANDING_M_S, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ckpts", type=Path, nargs="+", help="checkpoints (best.pt)")
    parser.add_argument("--split", default="test", choices=("val", "test"))
    parser.add_argument("--json", type=Path, help="also write every table here")
    args = parser.parse_args()
    found = []
    for path in args.ckpts:
        found.append(diagnose(path, args.split))
        fits = ", ".join(f"{g} {t:.3g}" for g, t in found[-1]["temperature_per_group"].items())
        print(f"{path} ({args.split}, k = {found[-1]['top_k']}; T per group: {fits}):")
        print(markdown(found[-1]["rows"]))
    if args.json:
        args.json.write_text(json.dumps(found, indent=1) + "\n")


if __name__ == "__main__":
    main()
