"""Accuracy study (issue: does GCF beat its Base?): every variant under one budget per scene.

Drives ``gcf train`` and ``gcf eval`` for each (data, variant, seed). Each finished run leaves
``bench/results/accuracy/<data>-<variant>-s<seed>.json``, so the study resumes run by run after an
interruption (unfinished training resumes from its last.pt). ``--summary`` merges the finished
runs into ``bench/results/accuracy-<date>.{json,md}`` and the validation-curve plots.

    python bench/accuracy.py                # run what is missing, in priority order
    python bench/accuracy.py --workers 2    # two runs at a time, 1 thread each
    python bench/accuracy.py --summary      # only merge finished runs

Small models train faster as parallel single-threaded runs than as one multi-threaded run: on 2
cores two 1-thread runs gave 1.5x the samples/s of one 2-thread run (981 against 649).
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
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
        # Slowest first (K x K self-attention at K=100: about 2x the MAE variants), so that
        # parallel workers finish together.
        runs += [("synth", v, seed, [f"train.epochs={SYNTH_EPOCHS}", f"train.seed={seed}"])
                 for v in ("base", "g-hid", "gcf", "g-mae")]
    for scene in ("eth", "univ", "zara2"):
        runs += [(scene, v, 0, [f"train.epochs={ETH_EPOCHS}"]) for v in ("g-mae", "g-hid")]
    return runs


def run_name(data: str, variant: str, seed: int) -> str:
    return f"{data}-{variant}-s{seed}"


def run_one(data: str, variant: str, seed: int, overrides: list[str], threads: int) -> dict:
    name = run_name(data, variant, seed)
    run_dir = RUNS / name
    # Threads change speed, not the hyperparameters, so they stay out of ``overrides``.
    thread_override = [f"train.threads={threads}"]
    cmd = [sys.executable, "-m", "gcf_train", "train", "--config", str(ROOT / "configs" /
           f"{data}.toml"), "--variant", variant, "--out", str(run_dir), "--resume",
           "--no-progress"] + [a for o in overrides + thread_override for a in ("--set", o)]
    run_dir.mkdir(parents=True, exist_ok=True)
    log_path = run_dir / "train.log"  # one log per run: parallel runs must not interleave
    print(f"start {name}: {' '.join(cmd)} (log: {log_path})", flush=True)
    tic = time.time()
    with log_path.open("a") as log_file:
        subprocess.run(cmd, check=True, cwd=ROOT, stdout=log_file, stderr=subprocess.STDOUT)
        wall = time.time() - tic
        eval_json = run_dir / "test.json"
        subprocess.run([sys.executable, "-m", "gcf_train", "eval", "--ckpt",
                        str(run_dir / "best.pt"), "--split", "test", "--json", str(eval_json)],
                       check=True, cwd=ROOT, stdout=log_file, stderr=subprocess.STDOUT)
    log = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return {"data": data, "variant": variant, "seed": seed, "overrides": overrides,
            "threads": threads, "epochs": len(log),
            "best_epoch": max(r["epoch"] for r in log if r["best"]),
            "wall_s_this_session": wall, "train_s": sum(r["train_s"] for r in log),
            "epoch_samples_per_s": [r["samples_per_s"] for r in log],
            "val_curve": [{"epoch": r["epoch"], "minADE": r["val_minADE"],
                           "minFDE": r["val_minFDE"]} for r in log],
            "test": json.loads(eval_json.read_text()),
            "config": json.loads((run_dir / "config.json").read_text())
            if (run_dir / "config.json").is_file() else None,
            "command": " ".join(cmd)}


def load_runs() -> list[dict]:
    """Finished runs; per-epoch throughput is backfilled from the run log for older records."""
    runs = []
    for path in sorted(PER_RUN.glob("*.json")):
        run = json.loads(path.read_text())
        log_path = RUNS / path.stem / "metrics.jsonl"
        if "epoch_samples_per_s" not in run and log_path.is_file():
            log = [json.loads(line) for line in log_path.read_text().splitlines()]
            run["epoch_samples_per_s"] = [r["samples_per_s"] for r in log]
            run.pop("samples_per_s", None)
            path.write_text(json.dumps(run, indent=1) + "\n")
        runs.append(run)
    return runs


def summarize() -> Path:
    runs = load_runs()
    stem = RESULTS / f"accuracy-{dt.date.today().isoformat()}"
    out = stem.with_suffix(".json")
    out.write_text(json.dumps({"runs": runs}, indent=1) + "\n")
    print(f"{out}: {len(runs)} runs")
    if runs:
        text = report(runs)
        stem.with_suffix(".md").write_text(text)
        print(text)
        embed_in_readme(text, stem.with_suffix(".md").name)
        plot_curves(runs)
    return out


README = ROOT / "bench" / "README.md"
START, END = "<!-- accuracy-report:start -->", "<!-- accuracy-report:end -->"


def embed_in_readme(text: str, source: str) -> None:
    """Replace the generated block of bench/README.md, so its tables never drift from the runs."""
    readme = README.read_text()
    if START not in readme or END not in readme:
        return
    head, rest = readme.split(START, 1)
    tail = rest.split(END, 1)[1]
    block = f"{START}\n<!-- generated by bench/accuracy.py --summary from {source} -->\n\n{text}"
    README.write_text(f"{head}{block}{END}{tail}")


ETH_UCY = ("eth", "hotel", "univ", "zara1", "zara2")
# Best-of-20 minADE/minFDE as published (TUTR selects its checkpoint on test).
PUBLISHED = {
    "TUTR (published, test-selected)": ((.40, .61), (.11, .18), (.23, .42), (.18, .34), (.13, .25)),
    "EigenTrajectory (published)": ((.36, .53), (.12, .19), (.24, .43), (.19, .33), (.14, .24)),
    "MoFlow (published)": ((.40, .57), (.11, .17), (.23, .39), (.15, .26), (.12, .22)),
}
NAMES = {"gcf": "GCF", "base": "Base, TUTR-style", "g-mae": "G-MAE, Base + MAE",
         "g-hid": "G-HID, Base + HID", "cv": "constant velocity"}
METRICS = ("minADE", "minFDE", "MR-2", "MR-3", "CVaR-20")


Cells = dict[tuple[str, str], dict[int, dict]]


def test_metrics(runs: list[dict]) -> Cells:
    """(data, variant) -> {seed: test metrics}; constant velocity is scored beside every run."""
    cells: Cells = {}
    for r in runs:
        cells.setdefault((r["data"], r["variant"]), {})[r["seed"]] = r["test"][r["variant"]]
        cells.setdefault((r["data"], "cv"), {})[r["seed"]] = r["test"]["cv"]
    return cells


def change(metric: str, ours: dict, base: dict) -> float:
    """Relative change against Base in percent; negative is better."""
    return 100.0 * (ours[metric] / base[metric] - 1.0)


def pair(ade: float, fde: float, fmt: str = ".3f", unit: str = "") -> str:
    ade, fde = (round(float(v), 9) + 0.0 for v in (ade, fde))  # no "-0.0" from rounding noise
    return f"{ade:{fmt}}{unit} / {fde:{fmt}}{unit}"


def eth_ucy_tables(cells: Cells) -> list[str]:
    """ETH/UCY minADE/minFDE per model beside the published rows, then each variant vs Base."""
    head = ["| model | " + " | ".join(s.upper() for s in ETH_UCY) + " | avg |",
            "|---" * (len(ETH_UCY) + 2) + "|"]
    lines = ["minADE / minFDE on test, metres (ours: validation-selected, seed 0):", "", *head]
    for variant in VARIANTS + ("cv",):
        found = [cells.get((scene, variant), {}).get(0) for scene in ETH_UCY]
        if not any(found):
            continue
        row = [pair(m["minADE"], m["minFDE"]) if m else "" for m in found]
        avg = (pair(np.mean([m["minADE"] for m in found]), np.mean([m["minFDE"] for m in found]))
               if all(found) else "")
        label = NAMES[variant] + ("" if variant == "cv" else " (ours)")
        lines.append(f"| {label} | " + " | ".join(row) + f" | {avg} |")
    for name, values in PUBLISHED.items():
        row = [pair(a, f, ".2f") for a, f in values]
        lines.append(f"| {name} | " + " | ".join(row) + f" | {pair(*np.mean(values, 0), '.2f')} |")
    lines += ["", "Change against Base on test, minADE / minFDE (negative: better than Base):",
              "", *head]
    for variant in ("gcf", "g-mae", "g-hid"):
        changes: list[tuple[float, float] | None] = []
        for scene in ETH_UCY:
            ours = cells.get((scene, variant), {}).get(0)
            base = cells.get((scene, "base"), {}).get(0)
            changes.append((change("minADE", ours, base), change("minFDE", ours, base))
                           if ours and base else None)
        present = [c for c in changes if c]
        if not present:
            continue
        row = [pair(*c, "+.1f", " %") if c else "" for c in changes]
        avg = pair(*np.mean(present, 0), "+.1f", " %")
        if len(present) < len(ETH_UCY):
            avg += f" ({len(present)} scenes)"
        lines.append(f"| {NAMES[variant]} | " + " | ".join(row) + f" | {avg} |")
    return lines


def detail_table(cells: Cells, runs: list[dict]) -> list[str]:
    """Every metric of every ETH/UCY run, with its best epoch and training throughput."""
    lines = ["| scene | model | " + " | ".join(METRICS) + " | best epoch | samples/s (threads) |",
             "|---" * (len(METRICS) + 4) + "|"]
    by_key = {(r["data"], r["variant"]): r for r in runs if r["seed"] == 0}
    for scene in ETH_UCY:
        for variant in VARIANTS + ("cv",):
            m = cells.get((scene, variant), {}).get(0)
            if m is None:
                continue
            run = by_key.get((scene, variant))
            extra = (f"{run['best_epoch']}/{run['epochs']} | "
                     f"{np.median(run['epoch_samples_per_s']):.0f} ({run.get('threads') or 2})"
                     if run else " | ")
            lines.append(f"| {scene} | {NAMES[variant]} | "
                         + " | ".join(f"{m[k]:.3f}" for k in METRICS) + f" | {extra} |")
    return lines


def synth_table(cells: Cells) -> list[str]:
    """Mean ± std over training seeds, and the change against Base paired by seed."""
    lines = ["| model | seeds | " + " | ".join(METRICS) + " | vs Base minADE | vs Base minFDE |",
             "|---" * (len(METRICS) + 4) + "|"]
    base = cells.get(("synth", "base"), {})
    for variant in VARIANTS + ("cv",):
        by_seed = cells.get(("synth", variant), {})
        if not by_seed:
            continue
        if variant == "cv":  # the same test scenes for every seed: one deterministic value
            by_seed = dict([next(iter(by_seed.items()))])
        row = [mean_std([m[k] for m in by_seed.values()], ".3f") for k in METRICS]
        if variant in ("base", "cv"):
            row += ["", ""]
        else:
            shared = sorted(set(by_seed) & set(base))
            row += [mean_std([change(k, by_seed[s], base[s]) for s in shared], "+.1f") + " %"
                    for k in ("minADE", "minFDE")]
        lines.append(f"| {NAMES[variant]} | {len(by_seed)} | " + " | ".join(row) + " |")
    return lines


def mean_std(values: list[float], fmt: str) -> str:
    if len(values) < 2:
        return f"{values[0]:{fmt}}" if values else ""
    return f"{np.mean(values):{fmt}} ± {np.std(values, ddof=1):{fmt.lstrip('+')}}"


def report(runs: list[dict]) -> str:
    """The accuracy study as markdown: what bench/README.md quotes."""
    cells = test_metrics(runs)
    parts = eth_ucy_tables(cells) + ["", "All metrics (metres; MR: miss rate at 2 / 3 m):", ""]
    parts += detail_table(cells, runs)
    if any(data == "synth" for data, _ in cells):
        parts += ["", ("Synthetic ramp, test seed 201 (mean ± std over training seeds; the change "
                       "against Base is paired by seed):"), "", *synth_table(cells)]
    return "\n".join(parts) + "\n"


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


def run_and_record(job: tuple[str, str, int, list[str]], threads: int) -> str:
    data, variant, seed, overrides = job
    target = PER_RUN / f"{run_name(data, variant, seed)}.json"
    try:
        result = run_one(data, variant, seed, overrides, threads)
    except subprocess.CalledProcessError as err:  # keep going; a rerun resumes it
        return f"run {target.stem} failed ({err}); see its train.log"
    target.write_text(json.dumps(result, indent=1) + "\n")
    metrics = result["test"][variant]
    return (f"done {target.stem}: test minADE {metrics['minADE']:.3f} minFDE "
            f"{metrics['minFDE']:.3f} in {result['wall_s_this_session'] / 60:.1f} min")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--summary", action="store_true", help="only merge finished runs")
    parser.add_argument("--only", nargs="*", help="data names to run (default: all)")
    parser.add_argument("--runs", nargs="*", help="run names to run, e.g. synth-gcf-s2 "
                        "(default: all)")
    parser.add_argument("--workers", type=int, default=1, help="runs trained at the same time")
    parser.add_argument("--threads", type=int, help="torch threads per run (default: the "
                        "cores divided among the workers)")
    args = parser.parse_args()
    PER_RUN.mkdir(parents=True, exist_ok=True)
    threads = args.threads or max(1, len(os.sched_getaffinity(0)) // args.workers)
    if not args.summary:
        jobs = [job for job in plan() if not (PER_RUN / f"{run_name(*job[:3])}.json").exists()
                and (not args.only or job[0] in args.only)
                and (not args.runs or run_name(*job[:3]) in args.runs)]
        print(f"{len(jobs)} runs to go, {args.workers} at a time, {threads} thread(s) each",
              flush=True)
        with ThreadPoolExecutor(args.workers) as pool:  # threads only wait on subprocesses
            futures = [pool.submit(run_and_record, job, threads) for job in jobs]
            for future in as_completed(futures):
                print(future.result(), flush=True)
                summarize()
    summarize()


if __name__ == "__main__":
    main()
