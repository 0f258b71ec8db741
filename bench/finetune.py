"""Fine-tuning study (issue: pretrained models and fine-tuning): what `gcf train --init` buys a
user with a small data set of their own, against training from scratch on the same data and
against the pretrained model as it is, all scored once on the same test file, beside constant
velocity.

Two small sets, both new to their pretrained model:
- ``vehicles``: 3 minutes of the synthetic ``merge`` layout (the highway model trained on the
  ``mixed`` one), validated on 2 minutes and tested on 10 minutes of other seeds;
- ``pedestrians``: the first 10 % (in time) of crowds_zara01 trains, the next 5 % validates and
  the last 85 % tests. The pretrained model is the pedestrian recipe with zara1 held out (the
  accuracy study's ``zara1-gcf-s0``, as ``bench/accuracy.py --zoo`` publishes it): the shipped
  ``pedestrian`` model has seen a part of every ETH/UCY recording, so no test of it on ETH/UCY
  would be honest.

Each arm leaves ``bench/results/finetune/<set>-<arm>.json``, so the study resumes arm by arm. An
arm that starts from the pretrained model records that checkpoint's SHA-256 and is run again,
from an empty run folder, once the checkpoint changes (a remade ``highway``, say).
``--summary`` prints the README's table.

    python bench/finetune.py              # run what is missing
    python bench/finetune.py --summary
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil
from pathlib import Path
from typing import NamedTuple

import numpy as np

import runner
from runner import ROOT

RESULTS = ROOT / "bench" / "results" / "finetune"
RUNS = Path("runs") / "finetune"  # relative to ROOT; also holds the generated small sets


class Arm(NamedTuple):
    trains: bool  # False: the pretrained model scored as it is
    warm_start: bool  # train with --init from the pretrained checkpoint
    overrides: list[str]  # beyond the preset's recipe

    @property
    def uses_pretrained(self) -> bool:
        return self.warm_start or not self.trains


ARMS = {"pretrained": Arm(False, False, []), "scratch": Arm(True, False, []),
        "init": Arm(True, True, []),
        # a tenth of the preset's rate: small data moves a good start less far
        "init-lr-1e-4": Arm(True, True, ["train.lr=1e-4"])}


class SmallSet(NamedTuple):
    name: str
    preset: str  # the recipe both trained arms use (configs/<preset>.toml)
    # checkpoint of the pretrained arm and of --init, relative to ROOT; it exists once final
    pretrained: str
    overrides: list[str]  # beyond the data files


SETS = {
    "vehicles": SmallSet("vehicles", "synth", "models/gcf_synth.pt", []),
    # Not the run's best.pt, which appears with its first epoch: the zoo publishes finished runs.
    "pedestrians": SmallSet("pedestrians", "zara1", "models/zoo/zara1-gcf-s0.pt", []),
}
VEHICLE_SEEDS = {"train": (11, 180.0), "val": (111, 120.0), "test": (211, 600.0)}
PEDESTRIAN_CUTS = {"train": (0.0, 0.10), "val": (0.10, 0.15), "test": (0.15, 1.0)}


def data_files(small: SmallSet) -> dict[str, Path]:
    """The set's train/val/test CSVs under RUNS (relative to ROOT), written on first use."""
    folder = RUNS / "data" / small.name
    files = {split: folder / f"{split}.csv" for split in ("train", "val", "test")}
    if not all((ROOT / f).is_file() for f in files.values()):
        (ROOT / folder).mkdir(parents=True, exist_ok=True)
        write = _write_vehicles if small.name == "vehicles" else _write_pedestrians
        write({split: ROOT / f for split, f in files.items()})
    return files


def _write_vehicles(files: dict[str, Path]) -> None:
    from gcf_train.data import synth

    for split, (seed, duration) in VEHICLE_SEEDS.items():
        synth.write_tracks_csv(synth.simulate("merge", seed, duration), files[split])


def _write_pedestrians(files: dict[str, Path]) -> None:
    """Cut the held-out recording by time; a walker crossing a cut is split in two there, so no
    window of one split overlaps another."""
    from gcf_train.data import eth_ucy, synth
    from gcf_rt.tracks import table_from_arrays

    (path,) = eth_ucy.split_files("zara1", "test")
    table = eth_ucy.read_recording(path)
    t = table.time - table.time.min()
    span = t.max()
    for split, (lo, hi) in PEDESTRIAN_CUTS.items():
        keep = (t >= lo * span) & ((t < hi * span) if hi < 1.0 else np.ones_like(t, bool))
        part = table_from_arrays(table.time[keep], table.agent_names[table.agent[keep]],
                                 table.xy[keep], source=str(path))
        synth.write_tracks_csv(part, files[split])


def commands(small: SmallSet, arm: str) -> list[list[str]]:
    """The command lines of one arm, relative to ROOT: train (not for ``pretrained``), then
    score the selected checkpoint on the set's test file."""
    files = data_files(small)
    run_dir = RUNS / f"{small.name}-{arm}"
    recipe = ARMS[arm]
    ckpt = str(run_dir / "best.pt") if recipe.trains else small.pretrained
    evaluate = ["python", "-m", "gcf_train", "eval", "--ckpt", ckpt, "--data",
                str(files["test"]), "--json", str(run_dir / "test.json")]
    if not recipe.trains:
        return [evaluate]
    sets = ["data.source=csv", f"data.name={small.name}",
            f"data.train_files=[\"{files['train']}\"]", f"data.val_files=[\"{files['val']}\"]",
            f"data.test_files=[\"{files['test']}\"]", *small.overrides, *recipe.overrides,
            "train.threads=1"]  # two arms train side by side on 2 cores
    train = ["python", "-m", "gcf_train", "train", "--config", f"configs/{small.preset}.toml",
             "--out", str(run_dir), "--resume", "--no-progress",
             *[a for o in sets for a in ("--set", o)]]
    if recipe.warm_start:
        train += ["--init", small.pretrained]
    return [train, evaluate]


def record_path(name: str, arm: str) -> Path:
    return RESULTS / f"{name}-{arm}.json"


def pretrained_sha256(small: SmallSet) -> str:
    return hashlib.sha256((ROOT / small.pretrained).read_bytes()).hexdigest()


def is_current(name: str, arm: str) -> bool:
    """The arm's record exists and, where the arm starts from the pretrained model, was made
    from the checkpoint that is there now."""
    path = record_path(name, arm)
    if not path.is_file() or not ARMS[arm].uses_pretrained:
        return path.is_file()
    return ((ROOT / SETS[name].pretrained).is_file()
            and json.loads(path.read_text()).get("pretrained_sha256")
            == pretrained_sha256(SETS[name]))


def run_arm(job: tuple[str, str]) -> str:
    name, arm = job
    small = SETS[name]
    cmds = commands(small, arm)
    run_dir = ROOT / RUNS / f"{name}-{arm}"
    if record_path(name, arm).is_file():  # stale: --resume would continue the old start
        shutil.rmtree(run_dir, ignore_errors=True)
    wall = runner.run_logged(cmds, run_dir / "run.log")
    test = json.loads((run_dir / "test.json").read_text())
    curve = run_dir / "metrics.jsonl"
    epochs = len(curve.read_text().splitlines()) if curve.is_file() else 0
    record = {"set": name, "arm": arm, "commands": [" ".join(c) for c in cmds],
              "epochs": epochs, "wall_s": wall, "test": test}
    if ARMS[arm].uses_pretrained:
        record["pretrained_sha256"] = pretrained_sha256(small)
    runner.write_record(record_path(name, arm), record)
    return f"done {name}-{arm}"


def summary() -> str:
    rows = ["| small set | arm | epochs | test minADE | test minFDE | CV minADE | CV minFDE "
            "| test scenes |", "|---|---|---|---|---|---|---|---|"]
    for name in SETS:
        for arm in ARMS:
            path = record_path(name, arm)
            if not path.is_file():
                continue
            r = json.loads(path.read_text())
            test = r["test"]
            (variant,) = [k for k, v in test.items() if isinstance(v, dict) and k != "cv"]
            m, cv = test[variant], test["cv"]
            label = arm if is_current(name, arm) else f"{arm} (stale: older pretrained model)"
            rows.append(f"| {name} | {label} | {r['epochs'] or '-'} | {m['minADE']:.3f} | "
                        f"{m['minFDE']:.3f} | {cv['minADE']:.3f} | {cv['minFDE']:.3f} | "
                        f"{test['samples']} |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--sets", nargs="*", default=list(SETS), choices=list(SETS))
    parser.add_argument("--summary", action="store_true")
    args = parser.parse_args()
    if not args.summary:
        RESULTS.mkdir(parents=True, exist_ok=True)
        # Training from scratch needs no pretrained model, so it runs while that one trains.
        waiting = [(name, arm) for name in args.sets for arm in ARMS
                   if ARMS[arm].uses_pretrained and not (ROOT / SETS[name].pretrained).is_file()]
        todo = [(name, arm) for name in args.sets for arm in ARMS
                if (name, arm) not in waiting and not is_current(name, arm)]
        runner.run_all(todo, run_arm, args.workers)
    print(summary())
    if not args.summary and waiting:
        missing = sorted({SETS[name].pretrained for name, _ in waiting})
        raise SystemExit(f"not run: {', '.join(f'{n}-{a}' for n, a in waiting)}: their pretrained "
                         f"model {', '.join(missing)} is missing (make model; "
                         "python bench/accuracy.py --zoo)")


if __name__ == "__main__":
    main()
