"""The figures of the model cards and of the runtime's model table, generated from the records
they come from, so that a card cannot quote a number its record does not hold.

Each card `docs/models/<name>.md` carries generated blocks between ``<!-- card:<block>:start -->``
and ``<!-- card:<block>:end -->``:

- ``files``: each twin's file in `gcf_rt/models/` (the registry's), its precision and size as
  `gcf-rt models` prints them (MB = 10^6 bytes), and the temperature and the selected epoch's
  validation minADE / minFDE of its metadata (`gcf.val_metrics`);
- ``metrics``: the eval records `models/<name>.<split>.json` (`gcf eval`) of the model and of
  the models it is compared with, beside constant velocity, with the change against one of them;
- ``calibration``: the export's temperature fit, `models/<name>.calibration.json`;
- ``cost``: C++ end to end per agent from a side-by-side record
  (`bench/results/side-by-side-*.json`), FLOPs per agent, and the training rate
  (`studies/results/cost/training-rate-*.json`);
- ``edge``: the edge budget, from the newest `bench/results/edge-budget-*.json` that has the
  card's models;
- ``held-out`` (a model trained on every ETH/UCY recording, scored on validation): the
  leave-one-scene-out models of `models/zoo/zoo.json`;
- ``by-motion`` (where measured): `studies.calibration_by_motion` on the shipped checkpoint's
  validation scenes, from `studies/results/calibration-by-motion-*.json`.

`runtime/README.md` carries the ``models`` block: every name the registry accepts, with its file.

    python scripts/model_card_tables.py           # rewrite the blocks
    python scripts/model_card_tables.py --check   # exit 1, naming each page that differs

File names come from `gcf_rt.registry`, never from here (tests/test_structure.py).
"""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from gcf_rt.atomic import atomic_path
from gcf_rt.registry import DEFAULT_MODEL, INT8_SUFFIX, REGISTRY, Twin, registered
from gcf_rt.session import read_metadata

ROOT = Path(__file__).resolve().parents[1]
CARDS = ROOT / "docs" / "models"
RECORDS = ROOT / "models"
BENCH = ROOT / "bench" / "results"
STUDY_RESULTS = ROOT / "studies" / "results"
COST = STUDY_RESULTS / "cost"
RUNTIME_README = ROOT / "runtime" / "README.md"
METRICS = ("minADE", "minFDE", "MR-2", "MR-3", "CVaR-20")
PRECISION = {"int8-static": "static int8", "int8": "dynamic int8"}  # gcf.precision in words


@dataclass(frozen=True)
class Card:
    """What one card compares its model with, and which timing runs it quotes."""

    label: str  # what the model is, in a table row
    compare: tuple[str, ...]  # other registered names in its metrics and edge tables
    reference: str  # the name each metrics row's change is taken against
    side_by_side: str  # the bench/results/ record of its C++ cost
    # A side-by-side record keys a model by what was timed: a name, or the checkpoint a name's
    # files were later exported from (then named here, with the card's word for it in prose).
    timed_as: tuple[tuple[str, str], ...] = ()


MODELS: dict[str, Card] = {
    "highway": Card("GCF, d = 64, 30 modes pre-selected", ("highway-large",),
                    "highway-large", "side-by-side-2026-12-24T0013.json"),
    "highway-base": Card("Base, d = 64, 30 modes pre-selected", ("highway", "highway-large"),
                         "highway", "side-by-side-2026-12-24T0058.json"),
    "highway-large": Card("GCF, d = 128", ("highway",), "highway",
                          "side-by-side-2026-12-24T0013.json"),
    "pedestrian": Card("GCF, d = 64, 30 modes pre-selected, 1 encoder layer",
                       ("pedestrian-large",), "pedestrian-large",
                       "side-by-side-2026-12-24T0119.json",
                       (("pedestrian", "runs/pedestrian-edge-e1-80ep/best.pt"),)),
    "pedestrian-large": Card("GCF, d = 128", ("pedestrian",), "pedestrian",
                             "side-by-side-2026-12-24T0119.json",
                             (("pedestrian", "runs/pedestrian-edge-e1-80ep/best.pt"),)),
}


def rel(path: Path) -> str:
    """A path as the pages name it: from the repository root (a record under RECORDS as
    models/..., wherever RECORDS points)."""
    if path.is_relative_to(RECORDS):
        return f"models/{path.relative_to(RECORDS).as_posix()}"
    return path.relative_to(ROOT).as_posix()


def megabytes(path: Path) -> str:
    return f"{path.stat().st_size / 1e6:.2f} MB"


def percent(value: float) -> str:
    return f"{value * 100:.1f} %"


def change(value: float, against: float) -> str:
    return f"{(value - against) / against * 100:+.1f} %"


def eval_record(name: str) -> tuple[Path, dict]:
    """The `gcf eval` record of a shipped model: test, or validation where it has no test
    split (scripts/ship_model.sh writes exactly one)."""
    found = [p for p in sorted(RECORDS.glob(f"{name}.*.json"))
             if p.name.split(".")[1] in ("test", "val")]
    if len(found) != 1:
        raise SystemExit(f"{name}: expected one models/{name}.<split>.json, found {found}")
    return found[0], json.loads(found[0].read_text())


def model_row(record: dict, name: str) -> dict:
    variant = read_metadata(registered(name).path()).variant
    return record[variant]


def files_block(name: str) -> str:
    entry = registered(name)
    rows = [(f"| selected as | file in `{rel(entry.models_dir())}/` | precision | size | "
             "temperature |"), "|---|---|---|---|---|"]
    selections = ((f"`{name}`", Twin.FP32), (f"`{name}{INT8_SUFFIX}`", Twin.INT8),
                  (f"`gcf-rt explain --model {name}`", Twin.ATTENTION))
    val = None
    for selected, twin in selections:
        path = entry.path(twin)
        meta = read_metadata(path)
        precision = "fp32, attention maps as extra outputs" if meta.with_attention else \
            meta.precision
        rows.append(f"| {selected} | `{path.name}` | {precision} | {megabytes(path)} | "
                    f"{meta.temperature:.2f} |")
        if val is None:
            val = meta.val_metrics
        elif meta.val_metrics != val:
            raise SystemExit(f"{path.name}: gcf.val_metrics differ from the fp32 twin's")
    return "\n".join(rows) + (
        f"\n\nSelected epoch's validation minADE / minFDE, as every twin's metadata holds it "
        f"(`gcf.val_metrics`): {val['minADE']:.3f} / {val['minFDE']:.3f} m. Sizes as "
        f"`gcf-rt models` prints them (MB = 10^6 bytes).\n")


def metrics_block(name: str) -> str:
    card = MODELS[name]
    path, record = eval_record(name)
    split = {"test": "test", "val": "validation"}[record["split"]]
    reference = model_row(eval_record(card.reference)[1], card.reference)
    names = (name, *card.compare)
    rows = [(f"| predictor | {' | '.join(METRICS)} | minADE / minFDE against "
             f"`{card.reference}` |"), "|---|" + "---|" * (len(METRICS) + 1)]
    sources = []
    for other in names:
        other_path, other_record = eval_record(other)
        if (other_record["split"], other_record["data"], other_record["samples"]) != \
                (record["split"], record["data"], record["samples"]):
            raise SystemExit(f"{other_path.name} scores other scenes than {path.name}")
        sources.append(f"`{rel(other_path)}`")
        row = model_row(other_record, other)
        against = "|" if other == card.reference else (
            f"{change(row['minADE'], reference['minADE'])} / "
            f"{change(row['minFDE'], reference['minFDE'])} |")
        rows.append(f"| `{other}` ({MODELS[other].label}) | "
                    + " | ".join(f"{row[m]:.3f}" for m in METRICS) + f" | {against}")
    cv = record["cv"]
    rows.append("| constant velocity | " + " | ".join(f"{cv[m]:.3f}" for m in METRICS) + " | |")
    return "\n".join(rows) + (
        f"\n\n{split.capitalize()} split of `{record['data']}`, {record['samples']:,} scenes, "
        f"best of k = {record['top_k']}, metres (MR: miss rate at 2 / 3 m); from "
        f"{', '.join(sources)} (`gcf eval --ckpt NAME --split {record['split']} --json ...`, "
        f"as `scripts/ship_model.sh` runs it).\n")


def calibration_block(name: str) -> str:
    entry = registered(name)
    path = RECORDS / f"{entry.name}.calibration.json"
    fit = json.loads(path.read_text())
    temperature = read_metadata(entry.path()).temperature
    if abs(fit["temperature"] - temperature) > 1e-9:
        raise SystemExit(f"{path.name}: temperature {fit['temperature']} is not the export's "
                         f"{temperature}")
    bins = len(fit["reliability"]["before"]["count"])
    rows = [(f"| on {fit['scenes']:,} validation scenes | T = 1 | T = {temperature:.2f} "
             "(in the graph) |"), "|---|---|---|"]
    for label, key in (("closest-mode NLL", "NLL"), (f"top-mode ECE ({bins} bins)", "ECE"),
                       ("brier-minFDE", "brier-minFDE")):
        rows.append(f"| {label} | {fit['before'][key]:.3f} | {fit['after'][key]:.3f} |")
    return "\n".join(rows) + (f"\n\nFrom `{rel(path)}` (the export's fit; in-sample for its "
                              "one parameter).\n")


def by_motion_record(name: str) -> tuple[Path, dict] | None:
    """The `studies.calibration_by_motion` table of the shipped checkpoint on validation, from
    whichever record under studies/results/ holds it (None: not measured)."""
    for path in sorted(STUDY_RESULTS.glob("calibration-by-motion-*.json")):
        for table in json.loads(path.read_text()):
            if table["split"] == "val" and \
                    table["checkpoint"] == f"train/gcf_train/checkpoints/{name}.pt":
                return path, table
    return None


def by_motion_block(name: str) -> str:
    path, table = by_motion_record(name)
    fitted = next(key for key in table["rows"][0] if key.startswith("fitted T"))
    rows = [("| validation targets | scenes | share | top mode is the closest | soft-label peak "
             f"(eq. 24) | mean top p, T = 1 / {fitted} | ECE, T = 1 / {fitted} |"),
            "|---|---|---|---|---|---|---|"]
    for row in table["rows"]:
        rows.append(f"| {row['group']} | {row['scenes']:,} | {row['share'] * 100:.0f} % | "
                    f"{row['top_is_closest'] * 100:.0f} % | {row['soft_label_peak']:.2f} | "
                    f"{row['T = 1']['confidence']:.2f} / {row[fitted]['confidence']:.2f} | "
                    f"{row['T = 1']['ECE']:.2f} / {row[fitted]['ECE']:.2f} |")
    return "\n".join(rows) + (
        f"\n\n`python -m studies.calibration_by_motion {table['checkpoint']} --split val` "
        f"(`{rel(path)}`; {fitted} is fitted on all these scenes, standing is under "
        f"{table['standing_m_s']} m/s at t0).\n")


ZOO = RECORDS / "zoo" / "zoo.json"
ACCURACY_RUNS = STUDY_RESULTS / "accuracy"
SCENES = ("eth", "hotel", "univ", "zara1", "zara2")


def held_out_rows(name: str) -> tuple[list[tuple[str, str, dict]], str]:
    """The leave-one-scene-out models of a model's recipe, each trained without one scene and
    tested on it once: (scene, checkpoint, facts) rows and where they come from. `pedestrian`'s
    are models/zoo/'s; `pedestrian-large`'s the d = 128 runs of the accuracy study."""
    if name == "pedestrian":
        zoo = json.loads(ZOO.read_text())
        owed = f" Not trained yet: {', '.join(zoo['missing'])}." if zoo["missing"] else ""
        return [(scene, f"`models/zoo/{scene}.pt`", entry) for scene, entry in
                zoo["models"].items()], (
            f"From `{rel(ZOO)}` (`python -m studies.fidelity --zoo`): the fidelity study's "
            "chosen recipe with one scene held out (`<scene>-edge`: d = 64, 30 of K modes "
            "pre-selected, one encoder layer, the paper's mode bank; K per scene; with the "
            "wider scale augmentation, `train.scale_aug=0.15`, and on univ K = 70, both chosen "
            "on validation; each entry's command says which), seed 0, selected on the "
            "validation parts of the other scenes, test read once; each scores again with "
            f"`gcf eval --ckpt models/zoo/<scene>.pt --split test`.{owed}")
    rows = []
    for scene in SCENES:
        record = json.loads((ACCURACY_RUNS / f"{scene}-gcf-s0.json").read_text())
        rows.append((scene, f"`models/zoo/d128/{scene}-gcf-s0.pt`",
                     {"best_epoch": record["best_epoch"],
                      "test": record["test"]["gcf"], "cv": record["test"]["cv"]}))
    return rows, (f"From `{rel(ACCURACY_RUNS)}/<scene>-gcf-s0.json` (`python -m studies.accuracy`, "
                  "[accuracy-v2](../../studies/accuracy-v2.md)): the `pedestrian-large` recipe "
                  "with one scene held out (`<scene>.toml`; K per scene), seed 0, selected on the "
                  "validation parts of the other scenes, test scored once.")


def held_out_block(name: str) -> str:
    """The held-out estimate for a model trained on every recording, which has no test split."""
    found, source = held_out_rows(name)
    rows = [("| held-out scene | checkpoint | best epoch | test minADE / minFDE | "
             "constant velocity |"), "|---|---|---|---|---|"]
    for scene, checkpoint, entry in found:
        test, cv = entry["test"], entry["cv"]
        rows.append(f"| {scene} | {checkpoint} | {entry['best_epoch']} | "
                    f"{test['minADE']:.3f} / {test['minFDE']:.3f} | "
                    f"{cv['minADE']:.3f} / {cv['minFDE']:.3f} |")
    tests = [entry["test"] for _, _, entry in found]
    if tests:
        mean = {m: sum(t[m] for t in tests) / len(tests) for m in ("minADE", "minFDE")}
        rows.append(f"| mean of the {len(tests)} | | | {mean['minADE']:.3f} / "
                    f"{mean['minFDE']:.3f} | |")
    return "\n".join(rows) + f"\n\n{source}\n"


def _latest(pattern: str, has: Callable[[dict], bool]) -> Path:
    found = [p for p in sorted(BENCH.glob(pattern)) + sorted(COST.glob(pattern))
             if has(json.loads(p.read_text()))]
    if not found:
        raise SystemExit(f"no {pattern} record has the models asked for")
    return max(found, key=lambda p: p.name)


def edge_record(names: tuple[str, ...]) -> tuple[Path, dict]:
    path = _latest("edge-budget-*.json",
                   lambda r: set(names) <= {row["model"] for row in r.get("edge_budget", [])})
    return path, json.loads(path.read_text())


def cost_block(name: str) -> str:
    card = MODELS[name]
    path = BENCH / card.side_by_side
    run = json.loads(path.read_text())
    timed_as = dict(card.timed_as)
    reference = run["reference"]
    names = (name, *card.compare)
    rate_path = _latest("training-rate-*.json",
                        lambda r: set(names) <= set(r.get("train_samples_per_s", {})))
    rates = json.loads(rate_path.read_text())["train_samples_per_s"]
    edge_path, edge = edge_record(names)
    rows = [(f"| model | C++ ms per agent, batch 64, 1 thread | against `{reference}` | "
             "MFLOP per agent | training samples/s, 1 thread |"), "|---|---|---|---|---|"]
    for other in sorted(names, key=lambda n: n != reference):
        key = timed_as.get(other, other)
        timed = run["models"][key]
        label = f"`{other}`" + (f" (timed as `{key}`)" if key != other else "")
        rows.append(f"| {label} | {timed['cpp_ms_per_agent']['b64_t1']:.3f} | "
                    f"{timed['ratio']:.2f}x | {edge['flops_per_scene'][other] / 1e6:.1f} | "
                    f"{rates[other]:,.0f} |")
    rounds = len(run["models"][reference]["cpp_rounds"])
    return "\n".join(rows) + (
        f"\n\nC++ `gcf_bench` end to end, median of {rounds} interleaved rounds "
        f"(`{run['command']}`, `{rel(path)}`); FLOPs from `{rel(edge_path)}`; training rate "
        f"from one run (`{json.loads(rate_path.read_text())['command']}`, `{rel(rate_path)}`)."
        "\n")


def edge_block(name: str) -> str:
    names = (name, *MODELS[name].compare)
    path, record = edge_record(names)
    rows = [("| model | N = 10 | N = 50 | N = 100 | N = 100, int8 | FLOP bound at N = 100 | "
             "N = 100 against the bound |"), "|---|---|---|---|---|---|---|"]
    for other in names:
        share = {row["agents"]: row for row in record["edge_budget"]
                 if row["model"] == other and row["threads"] == 1}
        rows.append(f"| `{other}` | {percent(share[10]['fp32'])} | {percent(share[50]['fp32'])} | "
                    f"{percent(share[100]['fp32'])} | {percent(share[100]['int8'])} | "
                    f"{percent(share[100]['bound'])} | "
                    f"{share[100]['fp32'] / share[100]['bound']:.1f}x |")
    return "\n".join(rows) + (
        "\n\nThe share of one core that N agents predicted at 10 Hz take, C++ end to end on one "
        f"thread (`{record['command']}`, `{rel(path)}`, one run for every shipped model; "
        "`bench/README.md` has the method).\n")


def models_block() -> str:
    """runtime/README.md's table: every name `--model` accepts and its file."""
    rows = ["| name | what | file (package) |", "|---|---|---|"]
    for entry in REGISTRY:
        meta = read_metadata(entry.path())
        default = " (default)" if entry.name == DEFAULT_MODEL else ""
        rows.append(f"| `{entry.name}`{default} | {MODELS[entry.name].label}, trained on "
                    f"`{meta.data}` ({meta.agent_type}s); [card](../docs/models/{entry.name}.md) "
                    f"| `{entry.path().name}` ({entry.package}) |")
        twin = entry.path(Twin.INT8)
        rows.append(f"| `{entry.name}{INT8_SUFFIX}` | its "
                    f"{PRECISION.get(read_metadata(twin).precision, 'fp32')} twin | "
                    f"`{twin.name}` ({entry.package}) |")
    return "\n".join(rows) + "\n"


BLOCKS = {"files": files_block, "metrics": metrics_block, "calibration": calibration_block,
          "cost": cost_block, "edge": edge_block}


def markers(block: str) -> tuple[str, str]:
    return f"<!-- {block}:start -->", f"<!-- {block}:end -->"


def replace_block(text: str, block: str, body: str, where: str) -> str:
    start, end = markers(block)
    if text.count(start) != 1 or text.count(end) != 1:
        raise SystemExit(f"{where}: needs exactly one {start} ... {end}")
    head, rest = text.split(start, 1)
    tail = rest.split(end, 1)[1]
    note = "<!-- generated by python scripts/model_card_tables.py: edit the records, not this -->"
    return f"{head}{start}\n{note}\n\n{body}{end}{tail}"


def rendered() -> dict[Path, str]:
    """Every page with its blocks regenerated: the cards and the runtime's README."""
    if set(MODELS) != {entry.name for entry in REGISTRY}:
        raise SystemExit(f"MODELS names {sorted(MODELS)}, the registry "
                         f"{sorted(e.name for e in REGISTRY)}")
    pages = {}
    for name in MODELS:
        path = CARDS / f"{name}.md"
        text = path.read_text()
        for block, make in BLOCKS.items():
            text = replace_block(text, f"card:{block}", make(name), rel(path))
        if by_motion_record(name) is not None:  # measured for the pedestrian models
            text = replace_block(text, "card:by-motion", by_motion_block(name), rel(path))
        if eval_record(name)[1]["split"] == "val":  # trained on every scene: no test split
            text = replace_block(text, "card:held-out", held_out_block(name), rel(path))
        pages[path] = text
    pages[RUNTIME_README] = replace_block(RUNTIME_README.read_text(), "models", models_block(),
                                          rel(RUNTIME_README))
    return pages


def stale() -> list[str]:
    """The pages whose blocks differ from their records."""
    return [rel(path) for path, text in rendered().items() if path.read_text() != text]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if a page's blocks differ from its records")
    args = parser.parse_args()
    if args.check:
        differ = stale()
        for page in differ:
            print(f"{page}: generated figures differ from the records "
                  "(run python scripts/model_card_tables.py)", file=sys.stderr)
        raise SystemExit(1 if differ else 0)
    for path, text in rendered().items():
        if path.read_text() != text:
            with atomic_path(path) as temp:  # a card is replaced whole or not at all
                temp.write_text(text)
            print(f"wrote {rel(path)}")


if __name__ == "__main__":
    main()
