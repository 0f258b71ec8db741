"""Training step cost with torch's nn.Dropout against gcf_train's Dropout (same function).

For the synthetic preset's model (dot MAE, K = 100) and zara1's (literal MAE, K = 70), at one
thread (``--threads``) on the pinned cores, batch 256: full training steps (forward, backward,
Adam) on seeded random scenes, alternating the two dropouts round by round so that both see the
same machine.
Run it with nothing else on the cores.

    python -m studies.dropout_cost               # writes studies/results/dropout-cost-<date>.json
    python -m studies.dropout_cost --threads 2   # ... dropout-cost-<date>-t2.json
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import sys

import numpy as np
import torch
from torch import nn

from bench.timing import ROOT, machine_info, pin_to_two_cores
from studies.form_cost import step_samples_per_s
from studies.runner import RESULTS

from gcf_train.checkpoint import load_checkpoint
from gcf_train.layers.dropout import Dropout
from gcf_train.losses.objective import GcfObjective
from gcf_train.model import GContextFormer
from gcf_train.shipped import checkpoint_path

MODELS = {"synth (dot, K=100)": checkpoint_path("highway"),
          "zara1 (literal, K=70)": ROOT / "models" / "zoo" / "d128" / "zara1-gcf-s0.pt"}


def with_torch_dropout(model: GContextFormer) -> GContextFormer:
    """The same model with every gcf Dropout swapped for torch's nn.Dropout of the same p."""
    for name, module in list(model.named_modules()):
        if isinstance(module, Dropout):
            parent, _, leaf = name.rpartition(".")
            setattr(model.get_submodule(parent) if parent else model, leaf, nn.Dropout(module.p))
    return model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=4, help="timed steps per round")
    parser.add_argument("--threads", type=int, default=1, choices=(1, 2),
                        help="torch threads on the two pinned cores")
    args = parser.parse_args()
    cores = pin_to_two_cores()
    torch.set_num_threads(args.threads)
    rows = []
    for label, path in MODELS.items():
        ckpt = load_checkpoint(ROOT / path)
        objective = GcfObjective(ckpt.config.loss)
        models = {"gcf": ckpt.model.train(),
                  "torch": with_torch_dropout(load_checkpoint(ROOT / path).model.train())}
        rates: dict[str, list[float]] = {name: [] for name in models}
        for _ in range(args.rounds):
            for name, model in models.items():
                rates[name].append(step_samples_per_s(model, objective, False, args.steps))
        row = {"model": label, "checkpoint": path,
               **{f"{name}_samples_per_s": float(np.median(r)) for name, r in rates.items()}}
        row["speedup"] = row["gcf_samples_per_s"] / row["torch_samples_per_s"]
        rows.append(row)
        print(f"{label:22s} nn.Dropout {row['torch_samples_per_s']:6.1f} samples/s, gcf Dropout "
              f"{row['gcf_samples_per_s']:6.1f}: {row['speedup']:.2f}x", flush=True)
    result = {"date": dt.date.today().isoformat(), "machine": machine_info(cores),
              "command": " ".join(["python", "python -m studies.dropout_cost", *sys.argv[1:]]),
              "batch": 256, "threads": args.threads,
              "rounds": args.rounds, "steps": args.steps, "rows": rows}
    suffix = "" if args.threads == 1 else f"-t{args.threads}"
    out = RESULTS / f"dropout-cost-{result['date']}{suffix}.json"
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
