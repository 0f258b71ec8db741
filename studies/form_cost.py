"""Cost of each MAE form (model.mae_attention) and precision: training samples/s and ONNX latency.

Measures, in one run on 2 pinned cores with nothing else running, for the shipped model's size
(`highway`: K = 100, d = 128, N_max = 32, top-k 20):
- a training step (forward, backward, Adam) on a batch of 256, 1 thread, fp32 and bf16;
- onnxruntime ``session.run`` at batch 1 and 64, 1 thread, of each form's fp32 export.
Weights are untrained (the shipped modes, seeded init): cost does not depend on weight values.

    python -m studies.form_cost     # writes studies/results/form-cost-<date>.json and prints a table
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from bench.timing import ROOT, machine_info, ort_session, pin_to_two_cores, time_calls
from studies.runner import RESULTS

from gcf_export.fuse import fuse
from gcf_export.graph import InferenceGraph, example_inputs
from gcf_export.writer import DEFAULT_OPSET, trace_to_onnx, write_model
from gcf_rt.contract import INPUT_NAMES
from gcf_train.checkpoint import load_checkpoint
from gcf_train.losses.distill import DistillationLoss
from gcf_train.losses.objective import GcfObjective
from gcf_train.losses.soft_label import mode_distances
from gcf_train.model import GContextFormer
from gcf_train.shipped import checkpoint_path
from gcf_train.modules.mae import MAE_ATTENTION_FORMS

BATCH = 256


def step_samples_per_s(model: GContextFormer, objective: GcfObjective, bf16: bool,
                       steps: int, distiller: DistillationLoss | None = None) -> float:
    """Median samples/s of full training steps on random scenes in the model's frame (with a
    teacher's forward pass where the run distils)."""
    spec, gen = model.spec, torch.Generator().manual_seed(0)
    obs = torch.randn(BATCH, spec.t_obs, 2, generator=gen)
    nbr = torch.randn(BATCH, spec.n_max, spec.t_obs, 2, generator=gen)
    mask = torch.rand(BATCH, spec.n_max, generator=gen) < 0.5
    future = torch.randn(BATCH, spec.t_pred, 2, generator=gen) * 5
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    times = []
    for _ in range(steps + 1):  # the first step warms the allocator and kernels up
        tic = time.perf_counter()
        distances = mode_distances(future, model.modes)
        mode_index = distances.argmin(-1)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            trajectory, scores = model(obs, nbr, mask, mode_index)
        loss = objective(trajectory.float(), scores.float(), future, distances)["loss"]
        if distiller is not None:
            loss = loss + distiller(trajectory, scores, obs, nbr, mask, mode_index)["distill"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        times.append(time.perf_counter() - tic)
    return BATCH / float(np.median(times[1:]))


def export_latency(model: GContextFormer, top_k: int, path: Path, budget_s: float) -> dict:
    # The graph as `gcf export` writes it: every Linear fused into a Gemm.
    write_model(fuse(trace_to_onnx(InferenceGraph(model.eval(), top_k, False), DEFAULT_OPSET)),
                path)
    session = ort_session(path, threads=1)
    out = {}
    for batch in (1, 64):
        feeds = dict(zip(INPUT_NAMES, (t.numpy() for t in example_inputs(model, batch))))
        out[f"batch{batch}"] = time_calls(lambda: session.run(None, feeds), budget_s, 20)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6, help="Timed training steps per case.")
    parser.add_argument("--budget-s", type=float, default=3.0, help="Seconds per latency case.")
    args = parser.parse_args()
    cores = pin_to_two_cores()
    torch.set_num_threads(1)
    ckpt = load_checkpoint(checkpoint_path("highway"))
    objective = GcfObjective(ckpt.config.loss)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for form in MAE_ATTENTION_FORMS:
            torch.manual_seed(0)
            config = replace(ckpt.config.model, mae_attention=form)
            model = GContextFormer(config, ckpt.spec, ckpt.model.modes.clone())
            row = {"mae_attention": form}
            for precision in ("fp32", "bf16"):
                # the pairwise form's B*h*K*K*d_k tanh makes each step slow: fewer steps suffice
                steps = max(2, args.steps // 3) if form == "pairwise" else args.steps
                row[f"train_samples_per_s_{precision}"] = step_samples_per_s(
                    model.train(), objective, precision == "bf16", steps)
            row["onnx"] = export_latency(model, config.top_k, Path(tmp) / f"{form}.onnx",
                                         args.budget_s)
            rows.append(row)
            print(f"{form:9s} train {row['train_samples_per_s_fp32']:7.0f} samples/s fp32, "
                  f"{row['train_samples_per_s_bf16']:7.0f} bf16; onnx p50 "
                  f"{row['onnx']['batch1']['p50_ms']:.2f} ms (B=1), "
                  f"{row['onnx']['batch64']['p50_ms']:.2f} ms (B=64)", flush=True)
    result = {"date": dt.date.today().isoformat(), "machine": machine_info(cores),
              "command": "python -m studies.form_cost", "batch": BATCH, "rows": rows}
    path = RESULTS / f"form-cost-{result['date']}.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
