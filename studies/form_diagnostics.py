"""How much the MAE's attention and the HID's neighbour context reach the tokens, per checkpoint.

For each MAE layer: the median over scenes and modes of ||attention branch|| / ||token||, where
the branch is what the layer adds before its residual LayerNorm (the projected eq. 10 output).
For each HID layer: the median of ||lambda G^neig|| / ||c_k|| (eq. 15) and the mean gate g_k
(eq. 17; 1 = only the standard path). Measured on up to 512 validation scenes of the
checkpoint's own data. Whether lambda is still pushed: the gradient of its raw parameter over
12 batches of 128 training scenes (dropout off), as its per-batch spread and |mean| / spread; a
ratio well below 1 means the loss pulls it neither way.

    python -m studies.form_diagnostics runs/forms/*/best.pt   # prints, and writes --json if given
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from gcf_rt.contract import DECODER, GATE, attention_map_key
from gcf_rt.scene import normalize
from gcf_train.checkpoint import load_checkpoint
from gcf_train.data.sources import load_split
from gcf_train.losses.objective import GcfObjective
from gcf_train.losses.soft_label import mode_distances
from gcf_train.modules.hid import HierarchicalInteractionLayer
from gcf_train.modules.mae import MotionAwareEncoderLayer
from gcf_train.train import batch_tensors
from studies import runner

SCENES = 512
GRADIENT_BATCHES, GRADIENT_BATCH = 12, 128
CPU = torch.device("cpu")


def ratio(numerator: torch.Tensor, denominator: torch.Tensor) -> float:
    return float(torch.median(numerator.norm(dim=-1) / denominator.norm(dim=-1)))


def lambda_gradients(path: Path) -> dict[str, float]:
    """Spread and |mean| / spread of each HID layer's d loss / d lambda_raw over training batches."""
    ckpt = load_checkpoint(path)
    model, objective = ckpt.model.eval(), GcfObjective(ckpt.config.loss)
    layers = {i: layer for i, layer in enumerate(model.decoder)
              if isinstance(layer, HierarchicalInteractionLayer)}
    if not layers:
        return {}
    train = load_split(ckpt.config.data, ckpt.spec, "train")
    rng, grads = np.random.default_rng(0), {i: [] for i in layers}
    for _ in range(GRADIENT_BATCHES):
        pick = np.sort(rng.choice(len(train), min(GRADIENT_BATCH, len(train)), replace=False))
        obs, nbr, mask, future = batch_tensors(train, pick, np.ones(len(pick)), CPU)
        distances = mode_distances(future, model.modes)
        trajectory, scores = model(obs, nbr, mask, distances.argmin(-1))
        model.zero_grad(set_to_none=True)
        objective(trajectory, scores, future, distances)["loss"].backward()
        for i, layer in layers.items():
            grads[i].append(float(layer.lambda_raw.grad))
    found = {}
    for i, g in grads.items():
        spread = float(np.std(g))
        found[f"decoder{i}_lambda_grad_spread"] = spread
        found[f"decoder{i}_lambda_grad_steadiness"] = abs(float(np.mean(g))) / spread
    return found


@torch.inference_mode()
def diagnose(path: Path) -> dict:
    ckpt = load_checkpoint(path)
    model = ckpt.model.eval()
    val = load_split(ckpt.config.data, ckpt.spec, "val")
    pick = np.random.default_rng(0).permutation(len(val))[:SCENES]
    scenes = normalize(val.take(np.sort(pick)))
    seen: dict[str, torch.Tensor] = {}

    def keep(key: str, argument: bool = False):
        """A hook storing a module's first input (``argument``) or its output under ``key``."""
        if argument:
            return lambda _module, args: seen.update({key: args[0]})
        return lambda _module, _args, out: seen.update({key: out})

    handles = []
    for i, layer in enumerate(model.encoder):
        if isinstance(layer, MotionAwareEncoderLayer):
            handles += [layer.register_forward_pre_hook(keep(f"encoder{i}_token", True)),
                        layer.out.register_forward_hook(keep(f"encoder{i}_branch"))]
    for i, layer in enumerate(model.decoder):
        if isinstance(layer, HierarchicalInteractionLayer):
            handles += [layer.register_forward_pre_hook(keep(f"decoder{i}_mode", True)),
                        layer.context_norm.register_forward_hook(keep(f"decoder{i}_context"))]
    *_, maps = model.predict(*(torch.from_numpy(a) for a in (
        scenes.target_obs, scenes.neighbor_obs, scenes.neighbor_mask)), ckpt.config.model.top_k)
    for handle in handles:
        handle.remove()
    found: dict[str, float] = {}
    for i, layer in enumerate(model.encoder):
        if f"encoder{i}_token" in seen:
            found[f"encoder{i}_branch_over_token"] = ratio(seen[f"encoder{i}_branch"],
                                                           seen[f"encoder{i}_token"])
    for i, layer in enumerate(model.decoder):
        if f"decoder{i}_mode" in seen:
            modes = seen[f"decoder{i}_mode"]
            shift = (layer.fusion_weight * seen[f"decoder{i}_context"]).expand_as(modes)
            found[f"decoder{i}_lambda_context_over_mode"] = ratio(shift, modes)
            found[f"decoder{i}_gate_mean"] = float(maps[attention_map_key(DECODER, i, GATE)].mean())
            found[f"decoder{i}_lambda"] = float(layer.fusion_weight)
    model_config = ckpt.config.model
    return {"checkpoint": str(path), "variant": model_config.variant,
            "mae_attention": model_config.mae_attention,
            "hid_context_norm": model_config.hid_context_norm, **found}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--json", type=Path, help="Write the rows here.")
    args = parser.parse_args()
    runner.print_rows([{**diagnose(path), **lambda_gradients(path)} for path in args.checkpoints],
                      args.json)


if __name__ == "__main__":
    main()
