"""Fidelity study (issue: TUTR's own code beats our shipped-size zara1 model): which of the
differences from TUTR closes the gap, each trained at the shipped size and chosen on validation.

Every point is ``gcf train`` on a scene's shipped-size preset (``zara1-edge`` / ``univ-edge``:
`pedestrian`'s d = 64, pre-selection 30 of K, one encoder layer, 80 epochs, patience 16)
with some switches, in this order (zara1 first, then univ):

1. ``today``: the preset as it is (stretched+padded bank, residual head, cosine 1e-3, batch 256);
2. ``plain-raw``: the paper's bank (the futures alone, section 2.1.3), TUTR's raw smoothing ends;
3. ``plain-raw-abs``: that with ``model.regression_head=absolute`` (eq. 22 as written: the head
   outputs the trajectory itself, not an offset from the mode), the paper's model as written;
4. ``tutr-raw``: TUTR's time-shifted bank, raw ends (and ``tutr-raw-abs`` if it beats
   plain-raw on validation minFDE);
5. ``<best>-tutr-opt``: the best of those under TUTR's optimisation (constant 3e-4, no warm-up,
   batch 128, about 9.4k steps, every epoch run; ``zara1-edge-tutr-opt.toml``).

Points after the first two are planned once the points they build on have finished. A finished point leaves
``studies/results/fidelity/<point>.json`` (its validation curve and best epoch), so a rerun skips
it; an unfinished one resumes from its ``runs/fidelity/<point>/last.pt``. Test is read once, at
the end, for the chosen point and the baseline only (``--test``), into ``<point>.test.json``;
a second read is refused.

    python -m studies.fidelity                          # run what is missing, in order
    python -m studies.fidelity --only zara1             # one scene
    python -m studies.fidelity --no-start-after 16:50   # start no run after this UTC time
    python -m studies.fidelity --summary                # the validation table
    python -m studies.fidelity --test zara1             # test, once: chosen point and baseline
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import re
import subprocess
from pathlib import Path
from typing import NamedTuple

from gcf_train.data.eth_ucy import SCENES as ETH_UCY_SCENES
from studies import accuracy_plan, runner
from studies.runner import ROOT

RUNS = Path("runs") / "fidelity"  # relative to ROOT
RECORDS = runner.RESULTS / "fidelity"
SCENES = ("zara1", "univ")  # the scenes the recipe is chosen on
# The chosen recipe on every leave-one-scene-out scene: the five-scene check and models/zoo/.
ZOO_SCENES = ETH_UCY_SCENES
CHOSEN = "plain-raw"
PAGE = ROOT / "studies" / "fidelity.md"
BLOCK = "fidelity-table"

# The presets carry the chosen recipe since it was chosen; the baseline is the bank they had.
TODAY = ['train.mode_bank="stretched"', 'train.mode_smoothing_ends="padded"',
         "train.mode_segments=[0.5, 0.75]"]
# The bank switches of each bank point (a non-stretched bank has no segments).
BANKS = {
    "plain-raw": ['train.mode_bank="plain"', 'train.mode_smoothing_ends="raw"',
                  "train.mode_segments=[]"],
    "tutr-raw": ['train.mode_bank="tutr-shifted"', 'train.mode_smoothing_ends="raw"',
                 "train.mode_segments=[]"],
}
ABSOLUTE = ['model.regression_head="absolute"']
# TUTR's optimisation, as --set keys on a scene's preset (zara1-edge-tutr-opt.toml holds the
# same for zara1, with its epochs); the epochs come from the scene's training-set size.
TUTR_OPT = ["train.lr=3e-4", 'train.lr_schedule="constant"', "train.warmup_epochs=0.0",
            "train.batch_size=128", "train.patience=0"]
TUTR_STEPS = 9_400


class Point(NamedTuple):
    data: str  # the preset: "<scene>-edge"
    variant: str
    tag: str
    overrides: list[str]

    @property
    def name(self) -> str:
        return f"{self.data}-{self.variant}-{self.tag}"

    @property
    def scene(self) -> str:
        return self.data.removesuffix("-edge")


def record_path(name: str) -> Path:
    return RECORDS / f"{name}.json"


def load(name: str) -> dict | None:
    path = record_path(name)
    return json.loads(path.read_text()) if path.is_file() else None


def best_validation(record: dict) -> dict:
    """The best epoch's validation metrics (the epoch best.pt holds: lowest minFDE)."""
    return min(record["val_curve"], key=lambda r: r["minFDE"])


def training_scenes(point: Point) -> int | None:
    """The scene count a finished run's log reports (its first line), or None."""
    log = ROOT / RUNS / point.name / "train.log"
    found = re.search(r"^(\d+) training and", log.read_text(), re.M) if log.is_file() else None
    return int(found.group(1)) if found else None


def tutr_epochs(n_train: int) -> int:
    """Epochs of batch 128 closest to TUTR's ~9.4k steps."""
    return max(1, round(TUTR_STEPS / math.ceil(n_train / 128)))


def plan(scene: str) -> list[Point]:
    """The scene's points that can be planned now, in the order they run: today, plain-raw, its
    absolute head once plain-raw finished (the paper's bank and eq. 22 as written: the point that
    tells most, so it runs before the second bank), tutr-raw, tutr-raw's absolute head if
    tutr-raw beats plain-raw on validation, then TUTR's optimisation on the best of them all once
    they finished (each chosen on validation minFDE)."""
    preset = f"{scene}-edge"
    if scene not in SCENES:  # a scene the recipe was not chosen on: the chosen recipe alone
        return [Point(preset, "gcf", CHOSEN, BANKS[CHOSEN])]
    today = Point(preset, "gcf", "today", TODAY)
    plain, tutr = (Point(preset, "gcf", tag, sets) for tag, sets in BANKS.items())
    points = [today, plain]
    if load(plain.name):
        points.append(Point(preset, "gcf", f"{plain.tag}-abs", plain.overrides + ABSOLUTE))
    points.append(tutr)
    if load(plain.name) and load(tutr.name) and (best_validation(load(tutr.name))["minFDE"]
                                                 < best_validation(load(plain.name))["minFDE"]):
        points.append(Point(preset, "gcf", f"{tutr.tag}-abs", tutr.overrides + ABSOLUTE))
    records = {p.name: load(p.name) for p in points}
    n_train = training_scenes(today)
    if len(points) >= 4 and all(records.values()) and n_train:
        best = min(points, key=lambda p: best_validation(records[p.name])["minFDE"])
        points.append(Point(preset, "gcf", f"{best.tag}-tutr-opt", best.overrides + TUTR_OPT
                            + [f"train.epochs={tutr_epochs(n_train)}"]))
    return points


def train_point(point: Point) -> str:
    record = accuracy_plan.run(point, 1, RUNS, test=False)
    record["best_val"] = best_validation(record)
    runner.write_record(record_path(point.name), record)
    best = record["best_val"]
    return (f"done {point.name}: validation minADE {best['minADE']:.3f} minFDE "
            f"{best['minFDE']:.3f} (epoch {best['epoch']} of {record['epochs']})")


def too_late(deadline: str | None) -> bool:
    if deadline is None:
        return False
    hour, minute = (int(x) for x in deadline.split(":"))
    now = dt.datetime.now(dt.timezone.utc)
    return (now.hour, now.minute) >= (hour, minute)


def run(scenes: list[str], deadline: str | None) -> None:
    """Run the first unfinished point of each scene in turn, replanning after each."""
    for scene in scenes:
        while True:
            todo = [p for p in plan(scene) if not record_path(p.name).is_file()]
            if not todo:
                break
            if too_late(deadline):
                runner.say(f"not starting {todo[0].name}: past {deadline} UTC; rerun to resume")
                return
            try:
                runner.say(train_point(todo[0]))
            except subprocess.CalledProcessError as err:
                runner.say(f"run {todo[0].name} failed ({err}); see its train.log")
                return


def rows(scene: str) -> list[tuple[Point, dict]]:
    return [(p, load(p.name)) for p in plan(scene) if load(p.name)]


def chosen(scene: str) -> Point | None:
    """The finished point with the lowest validation minFDE."""
    done = rows(scene)
    return min(done, key=lambda pr: best_validation(pr[1])["minFDE"])[0] if done else None


def table(scene: str) -> str:
    done = rows(scene)
    if not done:
        return f"{scene}: no finished point yet\n"
    base = next((best_validation(r) for p, r in done if p.tag == "today"), None)
    lines = [f"### {scene} (validation, {len(done)} of the planned points finished)", "",
             "| point | switches | val minADE | val minFDE | vs today | best epoch / run |",
             "|---|---|---|---|---|---|"]
    for p, r in done:
        best = best_validation(r)
        delta = (f"{100 * (best['minFDE'] / base['minFDE'] - 1):+.1f} %" if base else "")
        switches = " ".join(f"`{o}`" for o in p.overrides) or "(the preset)"
        lines.append(f"| {p.name} | {switches} | {best['minADE']:.4f} | {best['minFDE']:.4f} | "
                     f"{delta} | {best['epoch']} / {r['epochs']} |")
    tests = [(p, json.loads(test_path(p.name).read_text())) for p, _ in done
             if test_path(p.name).is_file()]
    if tests:
        lines += ["", f"Test, read once (`--test {scene}`):", "",
                  "| point | test minADE | test minFDE |", "|---|---|---|"]
        lines += [f"| {p.name} | {_metrics(t)['minADE']:.4f} | {_metrics(t)['minFDE']:.4f} |"
                  for p, t in tests]
    return "\n".join(lines) + "\n"


def _metrics(test: dict) -> dict:
    """The model's metrics in a `gcf eval --json` record (beside constant velocity's)."""
    return test["gcf"]


def test_path(name: str) -> Path:
    return RECORDS / f"{name}.test.json"


def read_test(scene: str) -> None:
    """Test, once: the chosen point and the baseline; refuses a second read."""
    best = chosen(scene)
    if best is None:
        raise SystemExit(f"{scene}: no finished point to test")
    for p in {best.name: best, f"{scene}-edge-gcf-today": Point(f"{scene}-edge", "gcf",
                                                                   "today", TODAY)}.values():
        if test_path(p.name).is_file():
            runner.say(f"{p.name}: test already read ({test_path(p.name)}); not again")
            continue
        if not record_path(p.name).is_file():
            runner.say(f"{p.name}: not finished; no test")
            continue
        command = ["python", "-m", "gcf_cli", "eval", "--ckpt",
                   str(RUNS / p.name / "best.pt"), "--split", "test", "--json",
                   str(test_path(p.name).relative_to(ROOT))]
        runner.run_logged([command], ROOT / RUNS / p.name / "test.log")
        runner.say(f"{p.name}: test {_metrics(json.loads(test_path(p.name).read_text()))}")


def summary() -> str:
    text = "\n".join(table(s) for s in SCENES)
    if PAGE.is_file():
        page = PAGE.read_text()
        start, end = f"<!-- {BLOCK} -->", f"<!-- /{BLOCK} -->"
        if start in page and end in page:
            head, rest = page.split(start, 1)
            PAGE.write_text(f"{head}{start}\n{text}{end}{rest.split(end, 1)[1]}")
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", choices=ZOO_SCENES, help="scenes (default: all)")
    parser.add_argument("--no-start-after", metavar="HH:MM", help="UTC time after which no "
                        "run starts (a rerun resumes)")
    parser.add_argument("--summary", action="store_true", help="only write the table")
    parser.add_argument("--test", metavar="SCENE", choices=SCENES,
                        help="read test once for the scene's chosen point and its baseline")
    args = parser.parse_args()
    if args.test:
        read_test(args.test)
    elif not args.summary:
        run(args.only or list(SCENES), args.no_start_after)
    print(summary())


if __name__ == "__main__":
    main()
