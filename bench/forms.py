"""Form study (issue: make the MAE and HID matter): which reading of eqs. (9)-(10) and of
G^neig's scale to make the default, chosen on validation minFDE only (test is never scored).

Trains GCF for each (data, model.mae_attention, model.hid_context_norm) under one short budget per
data set. Each finished run leaves ``bench/results/forms/<data>-<mae>-<hid>.json`` (validation
curve, best epoch, training samples/s), so the study resumes run by run; ``--summary`` prints the
table that the README's "Choices where the paper is ambiguous" quotes.

    python bench/forms.py --workers 2     # run what is missing, two 1-thread runs at a time
    python bench/forms.py --summary
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import runner
from runner import ROOT

RESULTS = ROOT / "bench" / "results" / "forms"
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


def plan() -> list[tuple[str, str, str]]:
    """(data, mae form, hid norm): the fast data sets first, the 2x2 forms within each."""
    return [(data, mae, hid) for data in BUDGET for mae in MAE_FORMS for hid in HID_NORMS]


def run_name(data: str, mae: str, hid: str) -> str:
    return f"{data}-{mae}-{hid}"


def command(data: str, mae: str, hid: str) -> list[str]:
    overrides = BUDGET[data] + RECIPE + [f"model.mae_attention={mae}",
                                         f"model.hid_context_norm={hid}", "train.threads=1"]
    return ["python", "-m", "gcf_train", "train", "--config", f"configs/{data}.toml",
            "--variant", "gcf", "--out", str(RUNS / run_name(data, mae, hid)), "--resume",
            "--no-progress"] + [a for o in overrides for a in ("--set", o)]


def run_one(data: str, mae: str, hid: str) -> str:
    name = run_name(data, mae, hid)
    cmd = command(data, mae, hid)
    run_dir = ROOT / RUNS / name
    print(f"start {name}: {' '.join(cmd)}", flush=True)
    wall = runner.run_logged([cmd], run_dir / "train.log")
    curve = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    best = min(curve, key=lambda r: r["val_minFDE"])
    record = {"data": data, "mae_attention": mae, "hid_context_norm": hid,
              "command": " ".join(cmd), "best_epoch": best["epoch"],
              "val_minADE": best["val_minADE"], "val_minFDE": best["val_minFDE"],
              "samples_per_s": sorted(r["samples_per_s"] for r in curve)[len(curve) // 2],
              "wall_s": wall,
              "val_curve": [[r["epoch"], r["val_minADE"], r["val_minFDE"]] for r in curve]}
    (RESULTS / f"{name}.json").write_text(json.dumps(record, indent=1) + "\n")
    return f"done {name}: val minFDE {record['val_minFDE']:.4f}"


def summary() -> str:
    rows = ["| data | mae_attention | hid_context_norm | val minADE | val minFDE | best epoch "
            "| samples/s |", "|---|---|---|---|---|---|---|"]
    for data, mae, hid in plan():
        path = RESULTS / f"{run_name(data, mae, hid)}.json"
        if path.is_file():
            r = json.loads(path.read_text())
            rows.append(f"| {data} | {mae} | {hid} | {r['val_minADE']:.4f} | "
                        f"{r['val_minFDE']:.4f} | {r['best_epoch']} | {r['samples_per_s']:.0f} |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--summary", action="store_true")
    args = parser.parse_args()
    if not args.summary:
        RESULTS.mkdir(parents=True, exist_ok=True)
        todo = [r for r in plan() if not (RESULTS / f"{run_name(*r)}.json").is_file()]
        runner.run_all(todo, lambda r: run_one(*r), args.workers)
    print(summary())


if __name__ == "__main__":
    main()
