"""The accuracy study's plan, and running one planned run (``gcf train``, then ``gcf eval``).

Commands are written relative to the repository root (``python -m gcf_cli ...``) and run from
there, so that a committed record names no machine's paths.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple, Protocol

from gcf_rt.contract import VARIANTS
from gcf_train.data.eth_ucy import SCENES
from studies import runner
from studies.runner import ROOT
RUNS = Path("runs") / "accuracy"  # relative to ROOT

# Every run trains on its preset's own recipe and budget (gcf_train/configs/*.toml: epochs, patience,
# schedule), the same for every variant of a data set. The previous study (12 epochs at a constant
# 1e-3) is kept in studies/results/accuracy-v1/ and summarised in accuracy-2026-12-15.md.
SEEDS = (0, 1, 2)
# The question first (does GCF beat its Base?), then the ablations, then the seeds (plan()).
MAIN_PAIR = ("gcf", "base")
FIRST_SCENES = ("zara1", "hotel")  # also the ones with 3 seeds and the ablations
SYNTH = "synth"
# The preset of a data name where they differ: the runs on the ramp keep the name they were
# recorded under; their recipe is the preset called `highway-large` since 0.2.0.
PRESETS = {SYNTH: "highway-large"}


class Job(NamedTuple):
    data: str  # a shipped preset's name: "synth" or an ETH/UCY scene
    variant: str
    seed: int
    overrides: list[str]

    @property
    def name(self) -> str:
        return f"{self.data}-{self.variant}-s{self.seed}"


def job(data: str, variant: str, seed: int) -> Job:
    return Job(data, variant, seed, [f"train.seed={seed}"])


def plan() -> list[Job]:
    """Every run of the study, most important first: GCF and Base on the synthetic ramp, zara1
    and hotel; G-MAE and G-HID on the ramp (a few hours that say which component costs there);
    GCF and Base on the other scenes; G-MAE and G-HID on zara1 and hotel; seeds 1 and 2 of those
    three data sets (all four variants on the ramp, GCF and Base on the scenes); last, the
    ablations on the other scenes."""
    later_scenes = [s for s in SCENES if s not in FIRST_SCENES]
    ablations = [v for v in VARIANTS if v not in MAIN_PAIR]
    seeded = (SYNTH, *FIRST_SCENES)
    main_first = [job(d, v, 0) for d in seeded for v in MAIN_PAIR]
    ramp_ablation = [job(SYNTH, v, 0) for v in ablations]
    main_later = [job(d, v, 0) for d in later_scenes for v in MAIN_PAIR]
    scene_ablation = [job(d, v, 0) for d in FIRST_SCENES for v in ablations]
    seeds = [job(d, v, seed) for seed in SEEDS[1:] for d in seeded
             for v in (VARIANTS if d == SYNTH else MAIN_PAIR)]
    rest = [job(d, v, 0) for d in later_scenes for v in ablations]
    return main_first + ramp_ablation + main_later + scene_ablation + seeds + rest


class Planned(Protocol):
    """What a study's run needs: its name, preset, variant and overrides (a `Job`, or another
    study's point)."""

    name: str
    data: str
    variant: str
    overrides: list[str]


def commands(job: Planned, threads: int, runs: Path = RUNS) -> tuple[list[str], list[str]]:
    """The train and eval command lines, relative to the repository root."""
    run_dir = runs / job.name
    # Threads change speed, not the hyperparameters, so they stay out of ``overrides``.
    sets = [a for o in job.overrides + [f"train.threads={threads}"] for a in ("--set", o)]
    train = ["python", "-m", "gcf_cli", "train", "--config", PRESETS.get(job.data, job.data),
             "--variant", job.variant, "--out", str(run_dir), "--resume", "--no-progress", *sets]
    evaluate = ["python", "-m", "gcf_cli", "eval", "--ckpt", str(run_dir / "best.pt"),
                "--split", "test", "--json", str(run_dir / "test.json")]
    return train, evaluate


def run(job: Planned, threads: int, runs: Path = RUNS, test: bool = True) -> dict:
    """Train (resuming) and, with ``test``, evaluate one job; its record, as `accuracy_results`
    stores it (a study that selects and reports on validation alone passes ``test=False``)."""
    run_dir = ROOT / runs / job.name
    train, evaluate = commands(job, threads, runs)
    runner.say(f"start {job.name}: {' '.join(train)}")
    wall = runner.run_logged([train], run_dir / "train.log")
    if test:
        runner.run_logged([evaluate], run_dir / "train.log")
    log = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    config = run_dir / "config.json"
    return {"data": job.data, "variant": job.variant,
            **({"seed": job.seed} if hasattr(job, "seed") else {}),
            "overrides": job.overrides, "threads": threads, "epochs": len(log),
            "best_epoch": max(r["epoch"] for r in log if r["best"]),
            "wall_s_this_session": wall, "train_s": sum(r["train_s"] for r in log),
            "epoch_samples_per_s": [r["samples_per_s"] for r in log],
            "val_curve": [{"epoch": r["epoch"], "minADE": r["val_minADE"],
                           "minFDE": r["val_minFDE"]} for r in log],
            **({"test": json.loads((run_dir / "test.json").read_text())} if test else {}),
            "config": json.loads(config.read_text()) if config.is_file() else None,
            "command": " ".join(train)}
