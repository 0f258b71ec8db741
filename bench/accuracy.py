"""Accuracy study (issue: does GCF beat its Base?): every variant under one budget per scene.

Drives ``gcf train`` and ``gcf eval`` for each (data, variant, seed). Each finished run leaves
``bench/results/accuracy/<data>-<variant>-s<seed>.json``, so the study resumes run by run after an
interruption (unfinished training resumes from its last.pt). ``--summary`` merges the finished
runs into ``bench/results/accuracy-<date>.json``.

    python bench/accuracy.py              # run what is missing, in priority order
    python bench/accuracy.py --summary    # only merge finished runs
    python bench/accuracy.py --threads 1 --only eth zara2 hotel &   # two workers, disjoint data
    python bench/accuracy.py --threads 1 --only univ zara1 synth
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
PER_RUN = RESULTS / "accuracy"
RUNS = ROOT / "runs" / "accuracy"
VARIANTS = ("gcf", "base", "g-mae", "g-hid")

# Same epochs and hyperparameters for every variant of a scene (the preset's own settings).
ETH_EPOCHS = 12
SYNTH_EPOCHS = 8
SYNTH_SEEDS = (0, 1, 2)


def plan() -> list[tuple[str, str, int, list[str]]]:
    """(data, variant, seed, extra overrides), most important first."""
    runs = []
    for scene in ("zara1", "hotel"):
        runs += [(scene, v, 0, [f"train.epochs={ETH_EPOCHS}"]) for v in ("gcf", "base")]
    for scene in ("eth", "univ", "zara2"):
        runs += [(scene, v, 0, [f"train.epochs={ETH_EPOCHS}"]) for v in ("gcf", "base")]
    for scene in ("zara1", "hotel"):
        runs += [(scene, v, 0, [f"train.epochs={ETH_EPOCHS}"]) for v in ("g-mae", "g-hid")]
    for seed in SYNTH_SEEDS:
        runs += [("synth", v, seed, [f"train.epochs={SYNTH_EPOCHS}", f"train.seed={seed}"])
                 for v in VARIANTS]
    for scene in ("eth", "univ", "zara2"):
        runs += [(scene, v, 0, [f"train.epochs={ETH_EPOCHS}"]) for v in ("g-mae", "g-hid")]
    return runs


def run_one(data: str, variant: str, seed: int, overrides: list[str],
            threads: int | None) -> dict:
    name = f"{data}-{variant}-s{seed}"
    run_dir = RUNS / name
    # Threads change speed, not the hyperparameters, so they stay out of ``overrides``.
    thread_override = [f"train.threads={threads}"] if threads else []
    cmd = [sys.executable, "-m", "gcf_train", "train", "--config", str(ROOT / "configs" /
           f"{data}.toml"), "--variant", variant, "--out", str(run_dir), "--resume",
           "--no-progress"] + [a for o in overrides + thread_override for a in ("--set", o)]
    print("+", " ".join(cmd), flush=True)
    tic = time.time()
    subprocess.run(cmd, check=True, cwd=ROOT)
    wall = time.time() - tic
    eval_json = run_dir / "test.json"
    subprocess.run([sys.executable, "-m", "gcf_train", "eval", "--ckpt", str(run_dir / "best.pt"),
                    "--split", "test", "--json", str(eval_json)], check=True, cwd=ROOT)
    log = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return {"data": data, "variant": variant, "seed": seed, "overrides": overrides,
            "threads": threads,
            "epochs": len(log), "best_epoch": max(r["epoch"] for r in log if r["best"]),
            "wall_s_this_session": wall, "train_s": sum(r["train_s"] for r in log),
            "samples_per_s": sum(r["samples_per_s"] for r in log) / len(log),
            "val_curve": [{"epoch": r["epoch"], "minADE": r["val_minADE"],
                           "minFDE": r["val_minFDE"]} for r in log],
            "test": json.loads(eval_json.read_text()),
            "config": json.loads((run_dir / "config.json").read_text())
            if (run_dir / "config.json").is_file() else None,
            "command": " ".join(cmd)}


def summarize() -> Path:
    runs = [json.loads(p.read_text()) for p in sorted(PER_RUN.glob("*.json"))]
    out = RESULTS / f"accuracy-{dt.date.today().isoformat()}.json"
    out.write_text(json.dumps({"runs": runs}, indent=1) + "\n")
    print(f"{out}: {len(runs)} runs")
    if runs:
        print(table(runs))
        plot_curves(runs)
    return out


def table(runs: list[dict]) -> str:
    """Markdown table of test minADE/minFDE per data and variant (mean +- std over seeds)."""
    cells: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for r in runs:
        metrics = r["test"][r["variant"]]
        cells.setdefault((r["data"], r["variant"]), []).append((metrics["minADE"],
                                                                 metrics["minFDE"]))
        cells.setdefault((r["data"], "cv"), [(r["test"]["cv"]["minADE"],
                                              r["test"]["cv"]["minFDE"])])
    datas = sorted({d for d, _ in cells}, key=lambda d: (d == "synth", d))
    lines = ["| variant | " + " | ".join(datas) + " |", "|---" * (len(datas) + 1) + "|"]
    for variant in VARIANTS + ("cv",):
        row = []
        for data in datas:
            values = np.array(cells.get((data, variant), []))
            if not len(values):
                row.append("")
            elif len(values) == 1:
                row.append(f"{values[0, 0]:.3f}/{values[0, 1]:.3f}")
            else:
                mean, std = values.mean(0), values.std(0, ddof=1)
                row.append(f"{mean[0]:.3f}±{std[0]:.3f}/{mean[1]:.3f}±{std[1]:.3f}")
        lines.append(f"| {variant} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def plot_curves(runs: list[dict]) -> list[Path]:
    """Validation minFDE per epoch, one panel per data set, one line per variant and seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for data in sorted({r["data"] for r in runs}):
        fig, ax = plt.subplots(figsize=(5, 3.2))
        for r in (r for r in runs if r["data"] == data):
            curve = r["val_curve"]
            ax.plot([c["epoch"] for c in curve], [c["minFDE"] for c in curve],
                    label=f"{r['variant']} s{r['seed']}", color=f"C{VARIANTS.index(r['variant'])}")
        ax.set(title=f"{data}: validation minFDE@20", xlabel="epoch", ylabel="m")
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = RESULTS / f"accuracy-val-{data}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--summary", action="store_true", help="only merge finished runs")
    parser.add_argument("--only", nargs="*", help="data names to run (default: all)")
    parser.add_argument("--threads", type=int, help="torch threads per run (default: the "
                        "config's); two workers at 1 thread each train ~1.5x faster on 2 cores "
                        "than one at 2, so split the data names between two workers with --only")
    args = parser.parse_args()
    PER_RUN.mkdir(parents=True, exist_ok=True)
    if not args.summary:
        for data, variant, seed, overrides in plan():
            target = PER_RUN / f"{data}-{variant}-s{seed}.json"
            if target.exists() or (args.only and data not in args.only):
                continue
            try:
                result = run_one(data, variant, seed, overrides, args.threads)
            except subprocess.CalledProcessError as err:  # keep going; a rerun resumes it
                print(f"run {target.stem} failed ({err}); continuing", flush=True)
                continue
            target.write_text(json.dumps(result, indent=1) + "\n")
            summarize()
    summarize()


if __name__ == "__main__":
    main()
