"""How often the mode closest to the ground truth survives each ranking stage, per checkpoint.

For validation scenes of the checkpoint's own data, the share whose closest mode (the training
target, `mode_distances`) ranks among the top ``M`` final class scores (eq. 20) of the modes the
encoder saw, for M = the decoded top-k and a few wider cuts; and, for a pre-selecting model
(``model.preselect``), the share whose closest mode the cheap scorer kept. A kept share as high as
the full model's top-M share says the cheap scorer ranks as well as the encoder at that cut: what
pre-selection costs is then not a dropped mode but what the encoder makes of fewer of them.

    python -m studies.preselect_recall highway runs/cost/*/best.pt --json out.json
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from gcf_rt.scene import NormalizedScenes, normalize
from gcf_train.checkpoint import load_checkpoint
from gcf_train.data.sources import load_split
from gcf_train.inference import INFERENCE_BATCH
from gcf_train.losses.soft_label import mode_distances
from gcf_train.model import GContextFormer
from gcf_train.shipped import resolve_checkpoint
from studies import runner

SCENES = 4096
CUTS = (20, 30, 40, 50)


@torch.inference_mode()
def closest_mode_ranks(model: GContextFormer, scenes: NormalizedScenes
                       ) -> tuple[np.ndarray, np.ndarray | None]:
    """Per scene: the rank (0 = best) of its closest mode by final score among the modes the
    encoder saw (K when it was left out), and whether the cheap scorer kept it (None without
    pre-selection)."""
    ranks, kept_hits = [], []
    for lo in range(0, len(scenes.target_obs), INFERENCE_BATCH):
        rows = slice(lo, lo + INFERENCE_BATCH)
        target = mode_distances(torch.from_numpy(scenes.target_future[rows]),
                                model.modes).argmin(-1, keepdim=True)
        _, scores, kept, _ = model.encode(torch.from_numpy(scenes.target_obs[rows]))
        if kept is not None:  # `predict` ranks the kept modes only; one left out ranks last
            hit = (kept == target).any(-1)
            scores = torch.full_like(scores, -torch.inf).scatter(1, kept, scores.gather(1, kept))
            kept_hits.append(hit.numpy())
        rank = (scores > scores.gather(1, target)).sum(-1)
        ranks.append((rank if kept is None else torch.where(hit, rank, scores.shape[1])).numpy())
    return np.concatenate(ranks), np.concatenate(kept_hits) if kept_hits else None


def recall(checkpoint: str, scenes: int = SCENES) -> dict:
    """The shares for a checkpoint file or a shipped model's name."""
    ckpt = load_checkpoint(resolve_checkpoint(checkpoint))
    val = load_split(ckpt.config.data, ckpt.spec, "val")
    pick = np.sort(np.random.default_rng(0).permutation(len(val))[:scenes])
    rank, kept = closest_mode_ranks(ckpt.model.eval(), normalize(val.take(pick)))
    config = ckpt.config.model
    row = {"checkpoint": checkpoint, "scenes": len(rank), "k_modes": config.k_modes,
           "preselect": config.preselect, "top_k": config.top_k,
           **{f"top{m}": float((rank < m).mean())
              for m in sorted({config.top_k, *CUTS}) if m <= (config.preselect or config.k_modes)}}
    if kept is not None:
        row["kept"] = float(kept.mean())
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="Checkpoint files or shipped names.")
    parser.add_argument("--scenes", type=int, default=SCENES)
    parser.add_argument("--json", type=Path, help="Write the rows here.")
    args = parser.parse_args()
    runner.print_rows([recall(name, args.scenes) for name in args.checkpoints], args.json)


if __name__ == "__main__":
    main()
