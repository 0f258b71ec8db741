"""Form study (issue: make the MAE and HID matter): which reading of eqs. (9)-(10) and of
G^neig's scale to make the default, chosen on validation minFDE only (test is never scored).

Trains GCF for each (data, model.mae_attention, model.hid_context_norm) under one short budget per
data set. Each finished run leaves ``studies/results/forms/<data>-<mae>-<hid>.json`` (validation
curve, best epoch, training samples/s), so the study resumes run by run; ``--summary`` prints the
table that the README's "Choices where the paper is ambiguous" quotes.

    python -m studies.forms --workers 2     # run what is missing, two 1-thread runs at a time
    python -m studies.forms --summary
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import NamedTuple

import torch

from studies import runner
from gcf_train.distributed import native_bf16
from studies.accuracy_plan import PRESETS
from studies.runner import ROOT

RESULTS = runner.RESULTS / "forms"
RUNS = Path("runs") / "forms"  # relative to ROOT, so that records hold no machine's paths

# One short budget per data set (cosine decay over it), the same for every form; zara2 keeps
# every 3rd training window (they overlap heavily) so that a run costs about what univ's does.
BUDGET = {"synth": ["train.epochs=6"], "univ": ["train.epochs=8"],
          "zara2": ["train.epochs=8", "data.train_stride=3"]}
# The recipe of the first runs, pinned: the presets have since gained early stopping, TUTR's
# augmentation and mode bank, and every form must train on the same recipe. (The records of
# synth and univ name only the first two overrides: their presets then had the rest as defaults.)
RECIPE = ["train.lr_schedule=cosine", "train.warmup_epochs=1", "train.patience=0",
          "train.scale_aug_dist=uniform", "train.mode_smoothing=1", "train.mode_segments=[]"]
MAE_FORMS = ("literal", "dot")
HID_NORMS = ("none", "layernorm")
# The form each preset takes (README, "Choices"), trained once more under bf16 autocast: bf16
# becomes a preset's precision only where its validation minFDE is no worse. Only on a CPU with
# native bf16: elsewhere autocast is emulated (an epoch took over 10 minutes on AVX2).
CHOSEN = {"synth": ("dot", "layernorm"), "univ": ("literal", "layernorm"),
          "zara2": ("literal", "layernorm")}


class FormRun(NamedTuple):
    data: str
    mae: str
    hid: str
    precision: str = "fp32"

    @property
    def name(self) -> str:
        suffix = "" if self.precision == "fp32" else f"-{self.precision}"
        return f"{self.data}-{self.mae}-{self.hid}{suffix}"


def plan() -> list[FormRun]:
    """The fast data sets first, the 2x2 forms within each; then the bf16 check."""
    forms = [FormRun(data, mae, hid) for data in BUDGET for mae in MAE_FORMS for hid in HID_NORMS]
    if not native_bf16(torch.device("cpu")):
        return forms
    return forms + [FormRun(data, *form, "bf16") for data, form in CHOSEN.items()]


def command(run: FormRun) -> list[str]:
    overrides = BUDGET[run.data] + RECIPE + [
        f"model.mae_attention={run.mae}", f"model.hid_context_norm={run.hid}",
        f"train.precision={run.precision}", "train.threads=1"]
    return ["python", "-m", "gcf_cli", "train", "--config", PRESETS.get(run.data, run.data),
            "--variant", "gcf", "--out", str(RUNS / run.name), "--resume",
            "--no-progress"] + [a for o in overrides for a in ("--set", o)]


def run_one(run: FormRun) -> str:
    cmd = command(run)
    run_dir = ROOT / RUNS / run.name
    runner.say(f"start {run.name}: {' '.join(cmd)}")
    wall = runner.run_logged([cmd], run_dir / "train.log")
    curve = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    best = min(curve, key=lambda r: r["val_minFDE"])
    record = {"data": run.data, "mae_attention": run.mae, "hid_context_norm": run.hid,
              "precision": run.precision,
              "command": " ".join(cmd), "best_epoch": best["epoch"],
              "val_minADE": best["val_minADE"], "val_minFDE": best["val_minFDE"],
              "samples_per_s": sorted(r["samples_per_s"] for r in curve)[len(curve) // 2],
              "wall_s": wall,
              "val_curve": [[r["epoch"], r["val_minADE"], r["val_minFDE"]] for r in curve]}
    runner.write_record(RESULTS / f"{run.name}.json", record)
    return f"done {run.name}: val minFDE {record['val_minFDE']:.4f}"


def summary() -> str:
    rows = ["| data | mae_attention | hid_context_norm | precision | val minADE | val minFDE "
            "| best epoch | samples/s |", "|---|---|---|---|---|---|---|---|"]
    for run in plan():
        path = RESULTS / f"{run.name}.json"
        if path.is_file():
            r = json.loads(path.read_text())
            rows.append(f"| {run.data} | {run.mae} | {run.hid} | {run.precision} | "
                        f"{r['val_minADE']:.4f} | "
                        f"{r['val_minFDE']:.4f} | {r['best_epoch']} | {r['samples_per_s']:.0f} |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--summary", action="store_true")
    args = parser.parse_args()
    if not args.summary:
        RESULTS.mkdir(parents=True, exist_ok=True)
        todo = [run for run in plan() if not (RESULTS / f"{run.name}.json").is_file()]
        runner.run_all(todo, run_one, args.workers)
    print(summary())


if __name__ == "__main__":
    main()
