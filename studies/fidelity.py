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
   batch 128, about 9.4k steps, every epoch run; ``zara1-edge-tutr-opt.toml``);
6. ``plain-raw-stream`` and ``plain-raw-mlp-qk``: the chosen recipe with TUTR's dropout placement
   (``model.dropout_placement=stream``) or its social decoder's MLP query/key projections
   (``model.decoder_query_key=mlp``);
7. ``plain-raw-k<K>``: the chosen recipe with a bigger bank (``model.k_modes``, `BANK_SIZES`);
8. ``plain-raw-aug15``, ``plain-raw-ep120`` and ``plain-raw-ema``: the chosen recipe with a
   wider scale augmentation, a longer cosine schedule or a weight average (`TRAINING_DETAILS`).

On eth (``--only eth``), beside the chosen recipe: ``plain-raw-tutr-eth-stretch``, TUTR's eth-only
stretch of the training targets (``train.target_stretch=[1.9, 0.4]``), a test-informed trick
measured on test (``--test eth``) and never chosen.

Points after the first two are planned once the points they build on have finished. A finished point leaves
``studies/results/fidelity/<point>.json`` (its validation curve and best epoch), so a rerun skips
it; an unfinished one resumes from its ``runs/fidelity/<point>/last.pt``. Test is read once, at
the end, for the chosen point and the baseline only (``--test``), into ``<point>.test.json``;
a second read is refused. Once the chosen recipe has seeds, another point is chosen over it only
beyond their validation spread (`chosen`).

    python -m studies.fidelity                          # run what is missing, in order
    python -m studies.fidelity --only zara1             # one scene
    python -m studies.fidelity --no-start-after 16:50   # start no run after this UTC time
    python -m studies.fidelity --summary                # the validation table
    python -m studies.fidelity --test zara1             # test, once: chosen point and baseline
    python -m studies.fidelity --pairs univ             # GCF and Base, 3 seeds, test once
    python -m studies.fidelity --zoo                    # the chosen recipe on all five scenes:
                                                        # trained, test read once, models/zoo/
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import re
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from gcf_train.data.eth_ucy import SCENES as ETH_UCY_SCENES
from studies import accuracy_plan, runner, zoo
from studies.runner import ROOT

RUNS = Path("runs") / "fidelity"  # relative to ROOT
RECORDS = runner.RESULTS / "fidelity"
SCENES = ("zara1", "univ")  # the scenes the recipe is chosen on
# The chosen recipe on every leave-one-scene-out scene: the five-scene check and models/zoo/.
ZOO_SCENES = ETH_UCY_SCENES
CHOSEN = "plain-raw"
SEEDS, PAIR = (0, 1, 2), ("gcf", "base")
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
# TUTR's layer details, each alone on the chosen recipe: dropout on the residual stream after
# each LayerNorm, and two-layer MLP query/key projections in the social decoder.
TUTR_LAYERS = {"stream": ['model.dropout_placement="stream"'],
               "mlp-qk": ['model.decoder_query_key="mlp"']}
# Bigger banks on the chosen recipe (model.k_modes; the presets' K is TUTR's per scene): the bank
# probe puts the closest mode nearer with every K (zara1 validation 0.341 m at 70, 0.316 at 100,
# 0.297 at 130), while the classifier has more to choose among. Pre-selection keeps the encoder on
# 30 modes, so K costs little: the embedding and the pre-scorer, 6.0 MFLOP per agent at K = 70,
# 6.4 at 100, 6.8 at 130 (torch's FLOP counter, zara1-edge).
BANK_SIZES = {"zara1": (100, 130), "univ": (70, 100)}
# Three training details on the chosen recipe. A wider scale augmentation (N(1, 0.15^2) against
# TUTR's N(1, 0.05^2)): the held-out walkers of zara1 and eth are faster than the training ones
# (accuracy-v2.md), and a wider spread of speeds in training is the remedy that needs no look at
# them. A longer cosine schedule (120 epochs, patience 24): the chosen recipe's best epoch is
# 70 of 80 on zara1 and the MLP q/k point's 80 of 80, still improving as the rate decays. An
# exponential moving average of the weights (decay 0.999 per step: about 9 of zara1's epochs of
# 112 steps), which smooths the epoch-to-epoch noise that validation selects on.
TRAINING_DETAILS = {"aug15": ["train.scale_aug=0.15"],
                    "ep120": ["train.epochs=120", "train.patience=24"],
                    "ema": ["train.ema_decay=0.999"]}
# Training details whose validation gain on a scene is inside the recipe's seed spread there,
# given seeds 1 and 2 so that the means of three seeds compare (`detail_seeds_table`).
DETAIL_SEEDS = {"zara1": ("aug15",)}
# The training details the chosen recipe takes on top of its bank: the wider scale augmentation,
# better on both scenes' validation (zara1: the mean of three seeds 0.3407 against 0.3448, -1.2 %,
# seed spreads 0.0013 and 0.0039; univ: 0.2992 against 0.3052, -2.0 %, beyond its 0.0007).
RECIPE_DETAILS = ("aug15",)
# A scene's bank size chosen on the bank-only recipe, measured again on the recipe with its
# details (univ's K = 70: 0.2990 against K = 50's 0.3052 before the wider augmentation).
RECIPE_K = {"univ": (70,)}
# TUTR's train.py stretches eth's training targets by 1.9 along and 0.4 across their heading,
# on eth alone, because eth's test walkers are faster: a test-informed trick. Measured on test to
# say how much of TUTR's published eth figure it makes; never chosen, never shipped.
TEST_INFORMED = {"eth": ("tutr-eth-stretch", ["train.target_stretch=[1.9, 0.4]"])}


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
    they finished (each chosen on validation minFDE), TUTR's layer details (`TUTR_LAYERS`),
    each alone on the chosen recipe, bigger banks on it (`BANK_SIZES`), three training details
    (`TRAINING_DETAILS`) with more seeds where one is inside the seed spread (`DETAIL_SEEDS`),
    and the scene's bank size again on the recipe with its details (`RECIPE_K`)."""
    preset = f"{scene}-edge"
    if scene not in SCENES:  # a scene the recipe was not chosen on: the chosen recipe alone,
        # before its details and with them
        return [final_point(scene, details=()), final_point(scene)] + test_informed(scene)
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
    points += [on_recipe(scene, tag, sets) for tag, sets in TUTR_LAYERS.items()]
    points += [on_recipe(scene, f"k{k}", [f"model.k_modes={k}"])
               for k in BANK_SIZES.get(scene, ())]
    points += [on_recipe(scene, tag, sets) for tag, sets in TRAINING_DETAILS.items()]
    points += [p for tag in DETAIL_SEEDS.get(scene, ())
               for p in detail_seeds(scene, tag)[1:]]  # seed 0 is planned above
    return points + [with_switches(final_point(scene), f"k{k}", [f"model.k_modes={k}"])
                     for k in RECIPE_K.get(scene, ())]


def with_switches(point: Point, tag: str, sets: list[str]) -> Point:
    """``point`` with ``sets`` on top, as ``<point>-<tag>``."""
    return point._replace(tag=f"{point.tag}-{tag}", overrides=point.overrides + sets)


def detail_seeds(scene: str, tag: str) -> list[Point]:
    """The training detail ``tag`` on the bank-only recipe at every seed (seed 0 is its point)."""
    return [final_point(scene, "gcf", seed, (tag,)) for seed in SEEDS]


def on_recipe(scene: str, tag: str, sets: list[str]) -> Point:
    """GCF on the bank-only recipe with ``scene`` held out and ``sets`` on top, as
    ``<scene>-edge-gcf-plain-raw-<tag>``."""
    return with_switches(final_point(scene, details=()), tag, sets)


def test_informed(scene: str) -> list[Point]:
    """The scene's `TEST_INFORMED` point on the chosen recipe, if it has one."""
    return [on_recipe(scene, *TEST_INFORMED[scene])] if scene in TEST_INFORMED else []


def train_point(point: Point) -> str:
    record = accuracy_plan.run(point, 1, RUNS, test=False)
    record["best_val"] = best_validation(record)
    runner.write_record(record_path(point.name), record)
    best = record["best_val"]
    return (f"done {point.name}: validation minADE {best['minADE']:.3f} minFDE "
            f"{best['minFDE']:.3f} (epoch {best['epoch']} of {record['epochs']})")


def next_utc(hhmm: str, now: dt.datetime | None = None) -> dt.datetime:
    """The next time the UTC clock reads ``hhmm`` (tomorrow's if today's has passed), so that a
    deadline given before midnight for after it is not already past."""
    now = now or dt.datetime.now(dt.timezone.utc)
    hour, minute = (int(x) for x in hhmm.split(":"))
    at = now.replace(hour=hour, minute=minute, second=0, microsecond=0)
    return at if at > now else at + dt.timedelta(days=1)


def run(planned: Callable[[], list[Point]], deadline: dt.datetime | None) -> None:
    """Train the first unfinished point of ``planned()`` that no other process is training, until
    none is left, asking again after each (a later point may depend on an earlier one's result).
    A failed run stops it."""
    while todo := [p for p in planned() if not record_path(p.name).is_file()]:
        if deadline and dt.datetime.now(dt.timezone.utc) >= deadline:
            runner.say(f"not starting {todo[0].name}: past {deadline:%H:%M} UTC; rerun to resume")
            return
        try:
            if not any(train_claimed(point) for point in todo):
                runner.say(f"{len(todo)} unfinished, each being trained by another process")
                return
        except subprocess.CalledProcessError as err:
            runner.say(f"a run failed ({err}); see its train.log")
            return


def train_claimed(point: Point) -> bool:
    """Train ``point`` unless another process holds it; False if one does."""
    with runner.claimed(ROOT / RUNS / f"{point.name}.lock") as mine:
        if not mine:
            return False
        if record_path(point.name).is_file():  # finished by the other process meanwhile
            return True
        runner.say(train_point(point))
        return True


def final_point(scene: str, variant: str = "gcf", seed: int = 0,
                details: tuple[str, ...] = RECIPE_DETAILS) -> Point:
    """The chosen recipe (its bank and ``details``; ``()``: the bank alone, the recipe before
    them) with ``scene`` held out, for one variant and seed."""
    sets = BANKS[CHOSEN] + [o for tag in details for o in TRAINING_DETAILS[tag]]
    seeded = [f"train.seed={seed}"] if seed else []
    return Point(f"{scene}-edge", variant, "-".join((CHOSEN, *details))
                 + (f"-s{seed}" if seed else ""), sets + seeded)


def pair_points(scene: str, details: tuple[str, ...] = RECIPE_DETAILS) -> list[Point]:
    """GCF and Base on the chosen recipe, seed by seed (the paper's comparison, sec. 3)."""
    return [final_point(scene, v, seed, details) for seed in SEEDS for v in PAIR]


def pairs_table(scene: str, details: tuple[str, ...] = RECIPE_DETAILS) -> str:
    """Per seed, GCF against Base on validation and on test (each read once), and the paired
    change of GCF's minFDE against Base's."""
    recipe = final_point(scene, details=details).tag
    lines = [f"### {scene}: GCF against Base on the recipe `{recipe}`", "",
             "| seed | GCF val minFDE | Base val minFDE | GCF test minADE / minFDE | "
             "Base test minADE / minFDE | GCF vs Base (test minFDE) |", "|---|---|---|---|---|---|"]
    changes = []
    for seed in SEEDS:
        gcf, base = (final_point(scene, v, seed, details) for v in PAIR)
        if not all(load(p.name) and test_path(p.name).is_file() for p in (gcf, base)):
            continue
        val = [best_validation(load(p.name))["minFDE"] for p in (gcf, base)]
        test = [_metrics(json.loads(test_path(p.name).read_text())) for p in (gcf, base)]
        changes.append(100 * (test[0]["minFDE"] / test[1]["minFDE"] - 1))
        lines.append(f"| {seed} | {val[0]:.4f} | {val[1]:.4f} | {test[0]['minADE']:.4f} / "
                     f"{test[0]['minFDE']:.4f} | {test[1]['minADE']:.4f} / "
                     f"{test[1]['minFDE']:.4f} | {changes[-1]:+.1f} % |")
    if not changes:
        return f"{scene}: no finished GCF and Base pair on `{recipe}` yet\n"
    mean = sum(changes) / len(changes)
    spread = (f" ± {(sum((c - mean) ** 2 for c in changes) / (len(changes) - 1)) ** 0.5:.1f}"
              if len(changes) > 1 else "")
    lines += ["", f"Paired change over {len(changes)} seed(s): {mean:+.1f} %{spread}."]
    return "\n".join(lines) + "\n"


def detail_seeds_table(scene: str, tag: str) -> str:
    """Validation minFDE per seed of the bank-only recipe and of the detail ``tag`` on it, and
    their means over the seeds both have finished."""
    lines = [f"### {scene}: `{tag}` against the bank-only recipe, seed by seed (validation)", "",
             f"| seed | {CHOSEN} val minFDE | {CHOSEN}-{tag} val minFDE |", "|---|---|---|"]
    pairs = []
    for seed, detail in zip(SEEDS, detail_seeds(scene, tag)):
        recipe, other = load(final_point(scene, "gcf", seed, ()).name), load(detail.name)
        if recipe and other:
            pairs.append((best_validation(recipe)["minFDE"], best_validation(other)["minFDE"]))
            lines.append(f"| {seed} | {pairs[-1][0]:.4f} | {pairs[-1][1]:.4f} |")
    if not pairs:
        return f"{scene}: no seed of {tag} and the recipe finished yet\n"
    recipe_mean, detail_mean = (sum(x) / len(pairs) for x in zip(*pairs))
    lines += ["", f"Mean over {len(pairs)} seed(s): {recipe_mean:.4f} against "
              f"{detail_mean:.4f} ({100 * (detail_mean / recipe_mean - 1):+.1f} %)."]
    return "\n".join(lines) + "\n"


def rows(scene: str) -> list[tuple[Point, dict]]:
    return [(p, load(p.name)) for p in plan(scene) if load(p.name)]


def seed_spread(scene: str) -> float:
    """The range of the chosen recipe's validation minFDE over GCF's finished seeds (0 with
    fewer than two)."""
    fdes = [best_validation(r)["minFDE"] for r in
            (load(final_point(scene, "gcf", seed).name) for seed in SEEDS) if r]
    return max(fdes) - min(fdes) if len(fdes) > 1 else 0.0


def chosen(scene: str) -> Point | None:
    """The finished point with the lowest validation minFDE, of those that may be chosen; once
    the chosen recipe has seeds, another point must beat it by more than their spread."""
    # a test-informed point is never a candidate, nor a detail's extra seed (evidence for the
    # mean of seeds, `detail_seeds_table`; choosing the luckiest seed would select on noise)
    excluded = {p.name for p in test_informed(scene)} | {
        p.name for tag in DETAIL_SEEDS.get(scene, ()) for p in detail_seeds(scene, tag)[1:]}
    done = [(p, r) for p, r in rows(scene) if p.name not in excluded]
    if not done:
        return None
    fde = {p.name: best_validation(r)["minFDE"] for p, r in done}
    best = min(done, key=lambda pr: fde[pr[0].name])[0]
    recipe = final_point(scene)
    if recipe.name in fde and fde[best.name] > fde[recipe.name] - seed_spread(scene):
        return recipe
    return best


def table(scene: str) -> str:
    done = rows(scene)
    if not done:
        return f"{scene}: no finished point yet\n"
    base = next((best_validation(r) for p, r in done if p.tag == "today"), None)
    lines = [f"### {scene} (validation, {len(done)} of the planned points finished)", "",
             "| point | switches | val minADE | val minFDE | vs today | best epoch / run |",
             "|---|---|---|---|---|---|"]
    informed = {p.name for p in test_informed(scene)}
    for p, r in done:
        best = best_validation(r)
        delta = (f"{100 * (best['minFDE'] / base['minFDE'] - 1):+.1f} %" if base else "")
        switches = " ".join(f"`{o}`" for o in p.overrides) or "(the preset)"
        label = p.name + (" (test-informed: never chosen)" if p.name in informed else "")
        lines.append(f"| {label} | {switches} | {best['minADE']:.4f} | {best['minFDE']:.4f} | "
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
    """The model's metrics in a `gcf eval --json` record (keyed by its variant, beside constant
    velocity's)."""
    (variant,) = [key for key, value in test.items() if isinstance(value, dict) and key != "cv"]
    return test[variant]


def test_path(name: str) -> Path:
    return RECORDS / f"{name}.test.json"


def test_command(point: Point) -> list[str]:
    return ["python", "-m", "gcf_cli", "eval", "--ckpt", str(RUNS / point.name / "best.pt"),
            "--split", "test", "--json", str(test_path(point.name).relative_to(ROOT))]


def read_test_once(point: Point) -> None:
    """A finished point's test metrics into ``<point>.test.json``; a second read is refused."""
    if test_path(point.name).is_file():
        runner.say(f"{point.name}: test already read ({test_path(point.name)}); not again")
    elif not record_path(point.name).is_file():
        runner.say(f"{point.name}: not finished; no test")
    else:
        runner.run_logged([test_command(point)], ROOT / RUNS / point.name / "test.log")
        runner.say(f"{point.name}: test "
                   f"{_metrics(json.loads(test_path(point.name).read_text()))}")


def read_test(scene: str) -> None:
    """Test, once: the chosen point and the baseline, and a test-informed point (measured, never
    chosen)."""
    best = chosen(scene)
    if best is None:
        raise SystemExit(f"{scene}: no finished point to test")
    for point in {best.name: best, f"{scene}-edge-gcf-today": Point(f"{scene}-edge", "gcf",
                                                                    "today", TODAY),
                  **{p.name: p for p in test_informed(scene)}}.values():
        read_test_once(point)


def zoo_point(scene: str) -> Point:
    """The point models/zoo/<scene>.pt publishes: on a scene the recipe is chosen on, its
    `chosen` point (univ's K, say, is chosen on univ's validation as zara1's is on zara1's);
    elsewhere the chosen recipe."""
    return (chosen(scene) if scene in SCENES else None) or final_point(scene)


def publish_zoo() -> dict:
    """models/zoo/: each scene's `zoo_point`, test read once, published with the index
    (then ``python scripts/model_card_tables.py`` puts it in the `pedestrian` card)."""
    finished, owed = {}, []
    for scene in ZOO_SCENES:
        point = zoo_point(scene)
        read_test_once(point)
        record = load(point.name)
        if record is None or not test_path(point.name).is_file():
            owed.append(scene)
            continue
        finished[scene] = zoo.Finished(ROOT / RUNS / point.name / "best.pt",
                                       record["best_epoch"],
                                       json.loads(test_path(point.name).read_text()),
                                       record["command"], " ".join(test_command(point)))
    path, index = zoo.publish(finished, owed)
    runner.say(f"wrote {path}: {len(finished)} published, owed {owed or 'none'}")
    return index


def replace_block(block: str, text: str) -> None:
    """Rewrite the page's generated block ``<!-- block --> ... <!-- /block -->``."""
    page = PAGE.read_text()
    start, end = f"<!-- {block} -->", f"<!-- /{block} -->"
    if start not in page or end not in page:
        raise SystemExit(f"{PAGE}: no block {start} ... {end}")
    head, rest = page.split(start, 1)
    PAGE.write_text(f"{head}{start}\n{text}{end}{rest.split(end, 1)[1]}")


def summary() -> str:
    text = "\n".join([table(s) for s in ZOO_SCENES if rows(s)]
                     + [pairs_table(s, d) for d in ((), RECIPE_DETAILS) for s in ZOO_SCENES
                        if all(load(p.name) for p in pair_points(s, d)[:2])]
                     + [detail_seeds_table(s, tag) for s, tags in DETAIL_SEEDS.items()
                        for tag in tags])
    replace_block(BLOCK, text)
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", choices=ZOO_SCENES, help="scenes (default: the "
                        "two the recipe is chosen on)")
    parser.add_argument("--no-start-after", metavar="HH:MM", help="UTC time after which no "
                        "run starts (a rerun resumes)")
    parser.add_argument("--summary", action="store_true", help="only write the table")
    parser.add_argument("--test", metavar="SCENE", choices=(*SCENES, *TEST_INFORMED),
                        help="read test once for the scene's chosen point and its baseline")
    parser.add_argument("--pairs", nargs="*", choices=ZOO_SCENES, metavar="SCENE",
                        help="GCF and Base on the chosen recipe, 3 seeds each, test read once")
    parser.add_argument("--zoo", action="store_true", help="train the chosen recipe on every "
                        "held-out scene, read each test once, publish models/zoo/")
    args = parser.parse_args()
    scenes = args.only or (ZOO_SCENES if args.zoo else SCENES)
    deadline = next_utc(args.no_start_after) if args.no_start_after else None
    if args.test:
        read_test(args.test)
    elif args.zoo:
        run(lambda: [zoo_point(s) for s in scenes], deadline)
        publish_zoo()
    elif args.pairs:
        run(lambda: [p for s in args.pairs for p in pair_points(s)], deadline)
        for point in (p for s in args.pairs for p in pair_points(s)):
            read_test_once(point)
        print("\n".join(pairs_table(s) for s in args.pairs))
    elif not args.summary:
        run(lambda: [p for s in scenes for p in plan(s)], deadline)
    print(summary())


if __name__ == "__main__":
    main()
