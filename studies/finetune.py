"""Fine-tuning and small-data study (issues: pretrained models and fine-tuning; training on a
small real set stops too early): what `gcf train --init` buys a user with a small data set of
their own, against training from scratch on the same data under either early-stopping rule and
against the pretrained model as it is, all scored once on the same test file, beside constant
velocity.

Three small sets, each new to its pretrained model:
- ``vehicles``: 3 minutes of the synthetic ``merge`` layout (the highway model trained on the
  ``mixed`` one), validated on 2 minutes and tested on 10 minutes of other seeds;
- ``weave``: 5 minutes of the synthetic ``weave`` layout (an on-ramp and an off-ramp sharing one
  auxiliary lane, which ``mixed`` never has), validated on 1.5 and tested on 4 minutes of other
  seeds, every file as a tracker would deliver it (`TRACKER`: noisier, frames and short
  stretches missing);
- ``pedestrians``: the first 10 % (in time) of crowds_zara01 trains, the next 5 % validates and
  the last 85 % tests. The pretrained model is the pedestrian recipe with zara1 held out (the
  accuracy study's ``zara1-gcf-s0``, as ``python -m studies.accuracy --zoo`` publishes it): the
  shipped ``pedestrian`` model has seen a part of every ETH/UCY recording, so no test of it on
  ETH/UCY would be honest.

Each arm leaves ``studies/results/finetune/<set>-<arm>.json`` (with its validation curve), so the
study resumes arm by arm. An arm that starts from the pretrained model records that checkpoint's
SHA-256 and is run again, from an empty run folder, once the checkpoint changes (a remade
``highway``, say). ``--summary`` prints the README's tables; every run draws each set's
validation curves into ``<set>-val.png`` beside the records.

    python -m studies.finetune              # run what is missing
    python -m studies.finetune --summary
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil
from functools import partial
from pathlib import Path
from typing import NamedTuple

import numpy as np

from gcf_train.checkpoint import load_checkpoint
from gcf_train.config import load_config
from gcf_train.data import synth
from gcf_train.shipped import checkpoint_path
from gcf_train.train import PRETRAINED_SCORE, SCENE_FIELDS, WEIGHT_FIELDS
from studies import runner
from studies.runner import ROOT

RESULTS = runner.RESULTS / "finetune"
RUNS = Path("runs") / "finetune"  # relative to ROOT; also holds the generated small sets


class Arm(NamedTuple):
    trains: bool  # False: the pretrained model scored as it is
    warm_start: bool  # train with --init from the pretrained checkpoint
    overrides: list[str]  # beyond the preset's recipe
    tuning: bool = False  # the set's fine-tuning preset instead of its training preset

    @property
    def uses_pretrained(self) -> bool:
        return self.warm_start or not self.trains


# Patience in epochs alone: the rule before train.patience_steps existed, which "scratch" keeps
# measuring and the older warm starts keep.
EPOCH_PATIENCE = "train.patience_steps=0"
FREEZE_ENCODING = 'train.freeze=["mode_embedding", "prescorer", "encoder", "neighbor_embedding"]'
# Five minutes of a recording `highway` trained on (the mixed ramp, seed 1) join the training.
REHEARSAL, NO_REHEARSAL = "data.rehearsal_seeds=[1]", "data.rehearsal_seeds=[]"
ARMS = {"pretrained": Arm(False, False, []), "scratch": Arm(True, False, [EPOCH_PATIENCE]),
        # the preset's rule: patience stretched to train.patience_steps optimizer steps
        "scratch-steps": Arm(True, False, []),
        # the fine-tuning preset as these arms measured it, before it took rehearsal
        "finetune": Arm(True, True, [NO_REHEARSAL], tuning=True),
        "init": Arm(True, True, [EPOCH_PATIENCE]),
        # a tenth of the preset's rate: small data moves a good start less far
        "init-lr-1e-4": Arm(True, True, ["train.lr=1e-4", EPOCH_PATIENCE]),
        # Guards against a fine-tuning set unlike where the model runs (the "shifted" set):
        # the layers before the decoder held as pretrained; L2-SP at two strengths; the
        # pretraining data mixed back in (rehearsal: as long as the set's own).
        "finetune-freeze": Arm(True, True, [FREEZE_ENCODING, NO_REHEARSAL], tuning=True),
        "finetune-l2sp-1": Arm(True, True, ["train.l2sp_weight=1.0", NO_REHEARSAL], tuning=True),
        "finetune-l2sp-10": Arm(True, True, ["train.l2sp_weight=10.0", NO_REHEARSAL],
                                tuning=True),
        "finetune-rehearsal": Arm(True, True, [REHEARSAL], tuning=True)}
GUARDS = ("finetune-freeze", "finetune-l2sp-1", "finetune-l2sp-10", "finetune-rehearsal")


class SmallSet(NamedTuple):
    name: str
    preset: str  # the recipe the trained arms use (a preset's name) ...
    tuning_preset: str  # ... and the one the finetune arm uses
    # checkpoint of the pretrained arm and of --init, relative to ROOT; it exists once final
    pretrained: str
    overrides: list[str]  # beyond the data files
    arms: tuple[str, ...] = tuple(a for a in ARMS if a not in GUARDS)


HIGHWAY = str(checkpoint_path("highway").relative_to(ROOT))
SETS = {
    "vehicles": SmallSet("vehicles", "highway-large", "finetune-highway", HIGHWAY, []),
    "weave": SmallSet("weave", "highway-large", "finetune-highway", HIGHWAY, []),
    # Not the run's best.pt, which appears with its first epoch: the zoo publishes finished runs.
    "pedestrians": SmallSet("pedestrians", "zara1", "finetune-pedestrian",
                            "models/zoo/d128/zara1-gcf-s0.pt", []),
    # A fleet's case: fine-tuned and validated where its data came from (weave, as `weave`),
    # run elsewhere. The guards are chosen on a validation from a third layout (diverge) and
    # tested once on a fourth (merge), all as a tracker delivers them.
    "shifted": SmallSet("shifted", "highway-large", "finetune-highway", HIGHWAY, [],
                        ("pretrained", "finetune", *GUARDS)),
    # The same the other way round, to confirm the guard the first split chose: fine-tuned on
    # merge, tested on weave.
    "shifted-back": SmallSet("shifted-back", "highway-large", "finetune-highway", HIGHWAY, [],
                             ("pretrained", "finetune", "finetune-freeze", "finetune-rehearsal")),
}
# Per shifted set, each file's layout, seed and minutes of traffic.
SHIFTED = {
    "shifted": {"train": ("weave", 12, 300.0), "val": ("weave", 112, 90.0),
                "val-shifted": ("diverge", 113, 90.0), "test": ("merge", 213, 240.0)},
    "shifted-back": {"train": ("merge", 15, 300.0), "val": ("merge", 115, 90.0),
                     "val-shifted": ("diverge", 116, 90.0), "test": ("weave", 216, 240.0)}}
VEHICLE_SEEDS = {"train": (11, 180.0), "val": (111, 120.0), "test": (211, 600.0)}
WEAVE_SEEDS = {"train": (12, 300.0), "val": (112, 90.0), "test": (212, 240.0)}
PEDESTRIAN_CUTS = {"train": (0.0, 0.10), "val": (0.10, 0.15), "test": (0.15, 1.0)}
# What a vehicle tracker adds to the simulator's clean tracks (whose 5 cm of noise stay): 20 cm
# more per coordinate, 5 % of the frames lost one by one, and per track a gap of 0.5-2 s every
# 50 s on average (a vehicle is in view for 30 s, the median).
TRACKER = synth.Degradation(noise_m=0.2, drop_rate=0.05, gap_per_s=0.02, gap_s=(0.5, 2.0))


def data_files(small: SmallSet) -> dict[str, Path]:
    """The set's train/val/test CSVs under RUNS (relative to ROOT), written on first use."""
    folder = RUNS / "data" / small.name
    files = {split: folder / f"{split}.csv"
             for split in SHIFTED.get(small.name, ("train", "val", "test"))}
    if not all((ROOT / f).is_file() for f in files.values()):
        (ROOT / folder).mkdir(parents=True, exist_ok=True)
        WRITERS[small.name]({split: ROOT / f for split, f in files.items()})
    return files


def _write_vehicles(files: dict[str, Path]) -> None:
    for split, (seed, duration) in VEHICLE_SEEDS.items():
        synth.write_tracks_csv(synth.simulate("merge", seed, duration), files[split])


def _write_weave(files: dict[str, Path]) -> None:
    for split, (seed, duration) in WEAVE_SEEDS.items():
        clean = synth.simulate("weave", seed, duration)
        synth.write_tracks_csv(synth.degrade(clean, TRACKER, seed), files[split])


def _write_pedestrians(files: dict[str, Path]) -> None:
    """Cut the held-out recording by time; a walker crossing a cut is split in two there, so no
    window of one split overlaps another."""
    from gcf_train.data import eth_ucy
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


def _write_shifted(files: dict[str, Path], layouts: dict[str, tuple[str, int, float]]) -> None:
    for split, (scenario, seed, duration) in layouts.items():
        clean = synth.simulate(scenario, seed, duration)
        synth.write_tracks_csv(synth.degrade(clean, TRACKER, seed), files[split])


WRITERS = {"vehicles": _write_vehicles, "weave": _write_weave,
           "pedestrians": _write_pedestrians,
           **{name: partial(_write_shifted, layouts=layouts) for name, layouts in SHIFTED.items()}}


def commands(small: SmallSet, arm: str) -> list[list[str]]:
    """The command lines of one arm, relative to ROOT: train (not for ``pretrained``), then
    score the selected checkpoint on the set's test file."""
    files = data_files(small)
    run_dir = RUNS / f"{small.name}-{arm}"
    recipe = ARMS[arm]
    ckpt = str(run_dir / "best.pt") if recipe.trains else small.pretrained
    evaluate = [["python", "-m", "gcf_cli", "eval", "--ckpt", ckpt, "--data",
                 str(files[split]), "--json", str(run_dir / f"{split}.json")]
                for split in ("val-shifted", "test") if split in files]
    if not recipe.trains:
        return evaluate
    preset = small.tuning_preset if recipe.tuning else small.preset
    shape = fit_pretrained(preset, ROOT / small.pretrained) if recipe.warm_start else []
    sets = ["data.source=csv", f"data.name={small.name}",
            f"data.train_files=[\"{files['train']}\"]", f"data.val_files=[\"{files['val']}\"]",
            f"data.test_files=[\"{files['test']}\"]", *small.overrides, *recipe.overrides,
            *shape, "train.threads=1"]  # two arms train side by side on 2 cores
    train = ["python", "-m", "gcf_cli", "train", "--config", preset,
             "--out", str(run_dir), "--resume", "--no-progress",
             *[a for o in sets for a in ("--set", o)]]
    if recipe.warm_start:
        train += ["--init", small.pretrained]
    return [train, *evaluate]


def fit_pretrained(preset: str, checkpoint: Path) -> list[str]:
    """The overrides that give a preset the pretrained model's shape, which --init requires (a
    warm start of the d = 128 synth recipe from the shipped d = 64 ``highway``, say)."""
    ours, theirs = load_config(preset), load_checkpoint(checkpoint).config
    fields = [("model", n) for n in WEIGHT_FIELDS] + [("scene", n) for n in SCENE_FIELDS]
    return [f"{section}.{name}={json.dumps(getattr(getattr(theirs, section), name))}"
            for section, name in fields
            if getattr(getattr(ours, section), name) != getattr(getattr(theirs, section), name)]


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
    start = pretrained_sha256(small) if ARMS[arm].uses_pretrained else None
    wall = runner.run_logged(cmds, run_dir / "run.log")
    if start is not None and pretrained_sha256(small) != start:
        raise RuntimeError(f"{name}-{arm}: {small.pretrained} changed while the arm ran; its "
                           f"record would name the wrong model (rm -r {run_dir} and rerun)")
    test = json.loads((run_dir / "test.json").read_text())
    record = {"set": name, "arm": arm, "commands": [" ".join(c) for c in cmds],
              "wall_s": wall, "test": test, **training_facts(run_dir)}
    if (run_dir / "val-shifted.json").is_file():
        record["val_shifted"] = json.loads((run_dir / "val-shifted.json").read_text())
    if start is not None:
        record["pretrained_sha256"] = start
    runner.write_record(record_path(name, arm), record)
    return f"done {name}-{arm}"


def training_facts(run_dir: Path) -> dict:
    """What a run folder says about the training: epochs run of the budget, the validation
    curve and its best epoch (1-based), and a warm start's pretrained validation score; nothing
    for the pretrained arm, which trains nothing."""
    log = run_dir / "metrics.jsonl"
    if not log.is_file():
        return {"epochs": 0}
    curve = [{"epoch": r["epoch"], "minADE": r["val_minADE"], "minFDE": r["val_minFDE"]}
             for r in map(json.loads, log.read_text().splitlines())]
    facts = {"epochs": len(curve),
             "budget": json.loads((run_dir / "config.json").read_text())["train"]["epochs"],
             "best_epoch": min(curve, key=lambda c: c["minFDE"])["epoch"], "curve": curve}
    pretrained = run_dir / PRETRAINED_SCORE
    if pretrained.is_file():
        facts["pretrained_val"] = json.loads(pretrained.read_text())["val"]
    return facts


def records(name: str) -> dict[str, dict]:
    """The set's finished arms, in the order of ARMS."""
    return {arm: json.loads(record_path(name, arm).read_text()) for arm in SETS[name].arms
            if record_path(name, arm).is_file()}


def stopped(r: dict) -> str:
    """How a trained arm ended: at its budget, or stopped early after its last epoch."""
    if not r["epochs"]:
        return "-"
    if "budget" not in r:  # recorded before the study kept the budget
        return str(r["epochs"])
    return f"{r['epochs']} (budget)" if r["epochs"] >= r["budget"] else f"{r['epochs']} (early)"


def best_val(r: dict) -> str:
    """The selected epoch's validation minFDE ("-" for an arm that trained nothing)."""
    curve = r.get("curve")
    return f"{min(c['minFDE'] for c in curve):.3f}" if curve else "-"


def summary() -> str:
    rows = ["| small set | arm | epochs run | best epoch | val minFDE | test minADE | test minFDE "
            "| CV minADE | CV minFDE | test scenes |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name in (n for n in SETS if n not in SHIFTED):
        done = records(name)
        tuned = next((r["pretrained_val"] for r in done.values() if "pretrained_val" in r), None)
        for arm, r in done.items():
            test = r["test"]
            (variant,) = [k for k, v in test.items() if isinstance(v, dict) and k != "cv"]
            m, cv = test[variant], test["cv"]
            label = arm if is_current(name, arm) else f"{arm} (stale: older pretrained model)"
            # the pretrained model's own: a warm start's score of it on the same scenes
            val = f"{tuned['minFDE']:.3f}" if arm == "pretrained" and tuned else best_val(r)
            rows.append(f"| {name} | {label} | {stopped(r)} | {r.get('best_epoch', '-')} | "
                        f"{val} | {m['minADE']:.3f} | {m['minFDE']:.3f} | {cv['minADE']:.3f} | "
                        f"{cv['minFDE']:.3f} | {test['samples']} |")
    return "\n".join(rows)


def shifted_summary() -> str:
    """The shifted sets: each arm on the set's own validation, on a validation from another
    layout and on the test from a third."""
    rows = ["| set (train+val / shifted val / test) | arm | epochs run | best epoch | val minFDE "
            "| shifted val minFDE | shifted test minADE / minFDE | test scenes |",
            "|---|---|---|---|---|---|---|---|"]
    for name, layouts in SHIFTED.items():
        rows += _shifted_rows(name, " / ".join(layouts[s][0] for s in ("train", "val-shifted",
                                                                      "test")))
    return "\n".join(rows)


def _shifted_rows(name: str, where: str) -> list[str]:
    rows = []
    done = records(name)
    tuned = next((r["pretrained_val"] for r in done.values() if "pretrained_val" in r), None)
    for arm, r in done.items():
        test, shifted = r["test"]["gcf"], r["val_shifted"]["gcf"]
        val = f"{tuned['minFDE']:.3f}" if arm == "pretrained" and tuned else best_val(r)
        rows.append(f"| {name} ({where}) | {arm} | {stopped(r)} | {r.get('best_epoch', '-')} | "
                    f"{val} | {shifted['minFDE']:.3f} | {test['minADE']:.3f} / "
                    f"{test['minFDE']:.3f} | {r['test']['samples']} |")
    return rows


def plot_curves(name: str) -> Path | None:
    """The set's validation minFDE per epoch, one line per trained arm with its selected epoch
    marked, and the pretrained model's score on the same scenes as a dashed line."""
    curves = {arm: r for arm, r in records(name).items() if r.get("curve")}
    if not curves:
        return None
    from matplotlib.figure import Figure

    from gcf_rt.plot import save_figure

    figure = Figure(figsize=(6.0, 3.8), layout="constrained")
    axes = figure.add_subplot()
    for i, (arm, r) in enumerate(curves.items()):
        epochs, fde = zip(*((c["epoch"], c["minFDE"]) for c in r["curve"]))
        # wide and pale: the two rules train alike until the old one stops, so one would hide
        # the other
        wide = {"linewidth": 4, "alpha": 0.4} if arm == "scratch" else {"linewidth": 1.5}
        axes.plot(epochs, fde, color=f"C{i}", label=f"{arm}: {stopped(r)}", **wide)
        axes.scatter([r["best_epoch"]], [min(fde)], color=f"C{i}", marker="*", s=90, zorder=3)
    pretrained = next((r["pretrained_val"] for r in curves.values() if "pretrained_val" in r),
                      None)
    if pretrained:
        axes.axhline(pretrained["minFDE"], color="black", linestyle="--", linewidth=1,
                     label="pretrained, as it is")
    # The first epochs from scratch lie metres above the rest; the plot is for the rest.
    lowest = min(c["minFDE"] for r in curves.values() for c in r["curve"])
    axes.set(xlabel="epoch", ylabel=f"validation minFDE@20, m (cut at {2 * lowest:.2f})",
             ylim=(0.95 * lowest, 2 * lowest), title=f"{name} (stars: the selected epochs)")
    axes.legend(fontsize=7)
    path = RESULTS / f"{name}-val.png"
    save_figure(figure, path, dpi=110)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--sets", nargs="*", default=list(SETS), choices=list(SETS))
    parser.add_argument("--summary", action="store_true")
    args = parser.parse_args()
    if not args.summary:
        RESULTS.mkdir(parents=True, exist_ok=True)
        # Training from scratch needs no pretrained model, so it runs while that one trains.
        waiting = [(name, arm) for name in args.sets for arm in SETS[name].arms
                   if ARMS[arm].uses_pretrained and not (ROOT / SETS[name].pretrained).is_file()]
        todo = [(name, arm) for name in args.sets for arm in SETS[name].arms
                if (name, arm) not in waiting and not is_current(name, arm)]
        runner.run_all(todo, run_arm, args.workers)
        for name in args.sets:
            plot_curves(name)
    print(summary())
    print(shifted_summary())
    if not args.summary and waiting:
        missing = sorted({SETS[name].pretrained for name, _ in waiting})
        raise SystemExit(f"not run: {', '.join(f'{n}-{a}' for n, a in waiting)}: their pretrained "
                         f"model {', '.join(missing)} is missing (make model; "
                         "python -m studies.accuracy --zoo)")


if __name__ == "__main__":
    main()
