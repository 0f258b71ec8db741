"""Cost/accuracy study: what a model sized for a vehicle CPU loses against today's.

Each point is a preset trained with some cost switches (`model.d_model`, `heads`, `ffn_mult`,
`encoder_layers`, `k_modes`, `mae_attention`, `preselect`) on that preset's own budget, selected
on validation, exactly as the accuracy study trains (`accuracy_plan.run`); today's model of each
data set is the accuracy study's seed-0 GCF run of the same preset. Training leaves one record
per point in ``studies/results/cost/<point>.json``, so the study resumes point by point.

Timing is a separate step, run on quiet cores with nothing training (``--time``): for every
point, in one run, FLOPs per agent, training samples/s (a full step at the preset's batch, one
thread) and the C++ end to end (`gcf_bench`, as `make test-cpp` builds it) per agent at batch 1
and 64 on 1 and 2 threads, the median of rounds that each time every model in turn.
``--summary`` writes the tables and the Pareto plots (C++ ms per agent against validation
minFDE) into ``studies/README.md``.

    python -m studies.cost --workers 1        # train what is missing (resumable)
    python -m studies.cost --time             # time every trained point (nothing else running)
    python -m studies.cost --time --only P..  # time these points beside today's models
    python -m studies.cost --summary
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from bench.side_by_side import BATCHES, ROUNDS, export_fp32, interleaved
from bench.timing import ROOT, THREADS, flops_per_scene, machine_info, pin_to_two_cores
from gcf_export.graph import example_inputs
from gcf_train.checkpoint import Checkpoint, load_checkpoint
from gcf_train.losses.distill import distiller_for
from gcf_train.losses.objective import GcfObjective
from gcf_train.shipped import checkpoint_path, resolve_checkpoint
from studies import accuracy_plan, accuracy_report, accuracy_results, runner
from studies import form_cost

RUNS = Path("runs") / "cost"  # relative to ROOT
RECORDS = runner.RESULTS / "cost"
REFERENCE = "today"  # the point name of each data set's current model
BLOCK = ("cost-report", "python -m studies.cost --summary")


class Point(NamedTuple):
    data: str  # a shipped preset's name
    variant: str
    tag: str  # the cost switches, in short
    overrides: list[str]

    @property
    def name(self) -> str:
        return f"{self.data}-{self.variant}-{self.tag}"


def point(data: str, tag: str, variant: str = "gcf", teacher: str = "",
          recipe: dict[str, object] | None = None, **switches: object) -> Point:
    """A point: the preset with ``model.<key>=<value>`` for each switch and
    ``train.<key>=<value>`` for each ``recipe`` entry, distilled from ``teacher`` (a shipped
    model's name) if one is given."""
    def sets(section: str, values: dict[str, object]) -> list[str]:
        return [f'{section}.{k}="{v}"' if isinstance(v, str) else f"{section}.{k}={v}"
                for k, v in values.items()]
    taught = [f'distill.teacher="{teacher}"'] if teacher else []
    return Point(data, variant, tag, sets("model", switches) + sets("train", recipe or {})
                 + taught)


# TUTR's own zara1 configuration beyond its width (d = 64): its mode bank's smoothing, a
# constant learning rate of 3e-4, batches of 128. TUTR's code on our zara1 split reaches test
# minFDE 0.366, 5.7 % ahead of our Base (studies/README.md, "Verdict").
TUTR_RECIPE = {"mode_smoothing": 7, "lr": 3e-4, "lr_schedule": "constant", "batch_size": 128}


# A d = 64 step costs about half of today's, so in today's training time it can train twice the
# epochs (with a patience that spans as many of its longer cosine's steps).
LONGER_BUDGET = {"epochs": 60, "patience": 10}


# Most telling first: width alone, then the MAE form, K and pre-selection at that width, then
# depth and Base at the same cost, then distillation from today's model (-kd). ETH/UCY scenes
# keep their preset's K (zara1 70, univ 50).
POINTS = [
    point("synth", "d64-dot-k100", d_model=64),
    point("synth", "d64-dot-k100-kd", d_model=64, teacher="highway-large"),
    point("synth", "d64-dot-k100-e1-kd", d_model=64, encoder_layers=1, teacher="highway-large"),
    point("synth", "d64-dot-k100-m30", d_model=64, preselect=30),
    point("synth", "d64-lit-k100", d_model=64, mae_attention="literal"),
    point("synth", "d64-dot-k50", d_model=64, k_modes=50),
    point("synth", "d64-lit-k50", d_model=64, mae_attention="literal", k_modes=50),
    point("synth", "d64-dot-k100-m40", d_model=64, preselect=40),
    point("synth", "d64-dot-k100-e1", d_model=64, encoder_layers=1),
    point("synth", "d64-lit-k100-e1", d_model=64, mae_attention="literal", encoder_layers=1),
    point("synth", "d64-k100", "base", d_model=64),
    point("synth", "d64-k100-m30", "base", d_model=64, preselect=30),
    point("synth", "d96-dot-k100-m30", d_model=96, preselect=30),
    point("synth", "d64-dot-k100-60ep", d_model=64, recipe=LONGER_BUDGET),
    point("synth", "d64-dot-k100-m40-60ep", d_model=64, preselect=40, recipe=LONGER_BUDGET),
    point("synth", "d64-dot-k100-m30-60ep", d_model=64, preselect=30, recipe=LONGER_BUDGET),
    point("synth", "d128-dot-k100-60ep", recipe=LONGER_BUDGET),  # today's model, as long
    point("synth", "d64-k100-m30-60ep", "base", d_model=64, preselect=30, recipe=LONGER_BUDGET),
    point("zara1", "d64", d_model=64),
    point("zara1", "d64-m30", d_model=64, preselect=30),
    point("zara1", "d64-m30", "base", d_model=64, preselect=30),
    point("zara1", "d64-tutr-recipe", "base", d_model=64, recipe=TUTR_RECIPE),
    point("univ", "d64", d_model=64),
    point("univ", "d64-m30", d_model=64, preselect=30),
]
DATA = ("synth", "zara1", "univ")


def data_of(name: str) -> str:
    """The data set of a point, from its name (`Point.name`: ``<data>-<variant>-<tag>``)."""
    return name.split("-")[0]


def reference_name(data: str) -> str:
    """The point name of a data set's current model."""
    return f"{data}-gcf-{REFERENCE}"


def record_path(name: str) -> Path:
    return RECORDS / f"{name}.json"


def train_point(p: Point, threads: int) -> str:
    if record_path(p.name).is_file():  # another queue finished it while this one waited
        return f"skip {p.name}: its record is already here"
    try:
        record = accuracy_plan.run(p, threads, RUNS, test=False)
    except Exception as err:  # noqa: BLE001 - keep going; a rerun resumes it
        return f"run {p.name} failed ({err}); see its train.log"
    runner.write_record(record_path(p.name), record)
    best = min(record["val_curve"], key=lambda r: r["minFDE"])
    return f"done {p.name}: validation minFDE {best['minFDE']:.3f} (epoch {best['epoch']})"


def trained() -> dict[str, dict]:
    """Every point with a record, today's models (the accuracy study's records) among them."""
    records = {reference_name(data): accuracy_results.record_path(f"{data}-gcf-s0")
               for data in DATA}
    records |= {p.name: record_path(p.name) for p in POINTS}
    return {name: json.loads(path.read_text()) for name, path in records.items()
            if path.is_file()}


# The shipped model each data set's chosen point became (scripts/ship_model.sh copies its best.pt).
SHIPPED_FROM = {"synth": "highway"}


def checkpoint_of(name: str) -> Path:
    """The selected checkpoint of a point: today's is the shipped or the zoo's; a chosen point
    whose run is not here is the shipped model it became, where that checkpoint's validation
    minFDE is the point's record's."""
    data = data_of(name)
    if name.endswith(f"-{REFERENCE}"):
        if data == "synth":
            return checkpoint_path("highway-large")  # the shipped model before this study
        return ROOT / "models" / "zoo" / "d128" / f"{data}-gcf-s0.pt"
    run = ROOT / RUNS / name / "best.pt"
    if not run.is_file() and CHOSEN.get(data) == name and data in SHIPPED_FROM:
        shipped = checkpoint_path(SHIPPED_FROM[data])
        record = json.loads(record_path(name).read_text())
        if abs(load_checkpoint(shipped).val_metrics["minFDE"]
               - best_validation(record)["minFDE"]) < 1e-6:
            return shipped
    return run


def point_cost(ckpt: Checkpoint, onnx: Path) -> dict:
    """FLOPs per agent and training samples/s of one checkpoint; its fused export at ``onnx``."""
    model = ckpt.model.eval()
    torch.manual_seed(0)
    flops = flops_per_scene(model, example_inputs(model, 64), ckpt.config.model.top_k)
    step = training_rate(ckpt)
    export_fp32(ckpt, onnx)
    return {"mflops_per_agent": flops / 1e6, "train_samples_per_s": step}


def training_rate(ckpt: Checkpoint) -> float:
    """Training samples/s of a checkpoint's model and recipe on one thread (a distilled run's
    step pays its teacher's forward pass too)."""
    torch.set_num_threads(1)
    return form_cost.step_samples_per_s(ckpt.model.train(), GcfObjective(ckpt.config.loss),
                                        False, 4, distiller_for(ckpt.config, torch.device("cpu")))


def training_rates(models: list[str]) -> Path:
    """`training_rate` of shipped models or checkpoints, in one run; one record."""
    cores = pin_to_two_cores()
    rates = {}
    for name in models:
        rates[name] = training_rate(load_checkpoint(resolve_checkpoint(name)))
        print(f"{name:40s} {rates[name]:7.0f} training samples/s (1 thread)", flush=True)
    when = dt.datetime.now()
    record = {"date": when.isoformat(timespec="seconds"), "machine": machine_info(cores),
              "command": "python -m studies.cost --training-rate " + " ".join(models),
              "train_samples_per_s": rates}
    out = RECORDS / f"training-rate-{when:%Y-%m-%dT%H%M}.json"
    runner.write_record(out, record)
    return out


def time_all(only: list[str] | None = None, rounds: int = ROUNDS) -> Path:
    """Time, in one run, today's models and every trained point whose checkpoint is here, or
    only the ``only`` points and today's models of their data sets (a point not timed keeps
    the timing of the run it was in); one record. The C++ figures are medians over ``rounds``
    interleaved rounds (`bench.side_by_side.interleaved`).
    """
    cores = pin_to_two_cores()
    wanted = None if not only else set(only) | {reference_name(data_of(n)) for n in only}
    timed, exports = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in trained():
            if wanted is not None and name not in wanted:
                continue
            path = checkpoint_of(name)
            if not path.is_file():
                print(f"{name:28s} no checkpoint here ({path.relative_to(ROOT)}): keeps its "
                      "timing", flush=True)
                continue
            exports[name] = Path(tmp) / f"{name}.onnx"
            timed[name] = point_cost(load_checkpoint(path), exports[name])
        cpp = interleaved(exports, rounds)
    for name, row in timed.items():
        row.update(cpp[name])
        print(f"{name:28s} {row['mflops_per_agent']:6.1f} MFLOP  "
              f"{row['train_samples_per_s']:6.0f} samples/s  C++ "
              + "  ".join(f"{k} {v:.3f}" for k, v in row["cpp_ms_per_agent"].items()),
              flush=True)
    now = dt.datetime.now()
    command = "python -m studies.cost --time" + (f" --only {' '.join(only)}" if only else "")
    return runner.write_record(timing_path(now), {
        "date": now.date().isoformat(), "run": run_name(now), "machine": machine_info(cores),
        "command": command, "step_batch": form_cost.BATCH, "rounds": rounds, "points": timed})


def run_name(now: dt.datetime) -> str:
    return now.strftime("%Y-%m-%dT%H%M")


def timing_path(now: dt.datetime) -> Path:
    """``timing-<day>.json``, or for a day's later run ``timing-<day>T<HHMM>.json``, which
    sorts after it (`timings`: a later run wins)."""
    path = RECORDS / f"timing-{now.date().isoformat()}.json"
    return RECORDS / f"timing-{run_name(now)}.json" if path.is_file() else path


class Timed(NamedTuple):
    """A point's timing and today's model's in the same run, which its ratio is taken against."""
    date: str
    cost: dict
    reference: dict | None


def timings() -> dict[str, Timed]:
    """Each point's latest timing (``timing-<date>.json``, oldest first, a later run wins)."""
    latest: dict[str, Timed] = {}
    for path in sorted(RECORDS.glob("timing-*.json")):
        run = json.loads(path.read_text())
        for name, cost in run["points"].items():
            reference = run["points"].get(reference_name(data_of(name)))
            latest[name] = Timed(run.get("run", run["date"]), cost, reference)
    return latest


def best_validation(record: dict) -> dict:
    return min(record["val_curve"], key=lambda r: r["minFDE"])


class Row(NamedTuple):
    name: str
    data: str
    epochs: int
    val: dict  # the selected epoch's validation minADE / minFDE
    timed: Timed | None  # None before ``--time``

    @property
    def cost(self) -> dict | None:
        return self.timed.cost if self.timed else None

    @property
    def ratio(self) -> float | None:
        """C++ cost per agent against today's model's, timed in the same run."""
        if not (self.timed and self.timed.reference):
            return None
        return cpp_cost(self.cost) / cpp_cost(self.timed.reference)


def rows(records: dict[str, dict], timed: dict[str, Timed]) -> list[Row]:
    return [Row(name, data_of(name), record["epochs"], best_validation(record),
                timed.get(name)) for name, record in records.items()]


def cpp_cost(cost: dict) -> float:
    """The figure the goal is set on: C++ end to end per agent, batch 64, 1 thread."""
    return cost["cpp_ms_per_agent"]["b64_t1"]


def table(data_rows: list[Row]) -> str:
    """The points of one data set, cheapest first, each against today's model."""
    today = next((r for r in data_rows if r.name.endswith(REFERENCE)), None)
    lines = ["| point | epochs | validation minADE / minFDE | minFDE vs today | MFLOP/agent | "
             "train samples/s | C++ ms/agent: b1 t1 / b64 t1 / b1 t2 / b64 t2 | "
             "C++ b64 t1 vs today (same run) | timed |", "|" + "---|" * 9]
    for row in sorted(data_rows, key=lambda r: (r.ratio if r.ratio is not None else np.inf,
                                                r.name)):
        change = (f"{accuracy_report.change('minFDE', row.val, today.val):+.1f} %"
                  if today else "")
        cells = [row.name, str(row.epochs), accuracy_report.pair(row.val["minADE"],
                                                                  row.val["minFDE"]), change]
        if row.cost:
            cpp = row.cost["cpp_ms_per_agent"]
            cells += [f"{row.cost['mflops_per_agent']:.1f}",
                      f"{row.cost['train_samples_per_s']:.0f}",
                      " / ".join(f"{cpp[f'b{b}_t{t}']:.3f}" for t in THREADS for b in BATCHES),
                      f"{row.ratio:.2f}x" if row.ratio is not None else "", row.timed.date]
        else:
            cells += ["not timed", "", "", "", ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def pareto_front(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the (cost, error) points no other point beats on both, cheapest first."""
    order = sorted(range(len(points)), key=lambda i: points[i])
    front, best = [], np.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def plot_pareto(data_rows: list[Row], data: str, chosen: str | None, out: Path) -> Path | None:
    """C++ cost per agent (batch 64, 1 thread) against validation minFDE, the front joined,
    today's model a square and the chosen point a star. The cost is in today's model's ms per
    agent of the latest run: each point's ratio to today's, timed in the same run, times that,
    so that points timed in different runs compare."""
    timed = [r for r in data_rows if r.ratio is not None]
    if not timed:
        return None
    from matplotlib.figure import Figure

    from gcf_rt.plot import save_figure

    figure = Figure(figsize=(6.5, 4.2), layout="constrained")
    axes = figure.add_subplot()
    today = max((r.timed for r in timed if r.name.endswith(REFERENCE)), key=lambda t: t.date)
    xy = [(r.ratio * cpp_cost(today.cost), r.val["minFDE"]) for r in timed]
    front = pareto_front(xy)
    axes.plot([xy[i][0] for i in front], [xy[i][1] for i in front], color="0.7", zorder=1,
              label="Pareto front")
    for row, (x, y) in zip(timed, xy):
        style = ({"marker": "*", "s": 160, "color": "tab:red"} if row.name == chosen else
                 {"marker": "s", "s": 50, "color": "black"} if row.name.endswith(REFERENCE)
                 else {"marker": "o", "s": 30, "color": "tab:blue"})
        axes.scatter([x], [y], zorder=2, **style)
        axes.annotate(row.name.split("-", 1)[1], (x, y), fontsize=7, xytext=(4, 3),
                      textcoords="offset points")
    axes.set(xlabel=f"C++ end to end, ms per agent (batch 64, 1 thread; as timed {today.date})",
             ylabel="validation minFDE (m)", title=f"{data}: cost against accuracy")
    axes.legend(loc="upper right", fontsize=8)
    path = out / f"cost-pareto-{data}.png"
    save_figure(figure, path, dpi=120)
    return path


# The point each data set's shipped model takes, chosen on the front (studies/README.md, "Cost
# and accuracy"). On the ramp, the `highway` model: the cheapest GCF point within 1 % of today's
# validation minFDE whose cost is clear of the goal's 0.20x (M = 40 was on its edge). On the
# ETH/UCY scenes, d = 64, the switches of the `pedestrian` model before its 80-epoch remake, whose
# own switches (M = 30, one encoder layer) have no point there.
CHOSEN: dict[str, str] = {"synth": "synth-gcf-d64-dot-k100-m30-60ep", "zara1": "zara1-gcf-d64",
                          "univ": "univ-gcf-d64"}


def summarize() -> str:
    timed = timings()
    all_rows = rows(trained(), timed)
    runs = sorted({t.date for t in timed.values()})
    parts = [f"Timing: `python -m studies.cost --time`, runs of {', '.join(runs) or 'none yet'} "
             "(each with today's models, which each point's ratio is taken against); per agent = "
             "the call's p50 divided by the batch.\n"]
    for data in DATA:
        data_rows = [r for r in all_rows if r.data == data]
        if not data_rows:
            continue
        plot = plot_pareto(data_rows, data, CHOSEN.get(data), RECORDS)
        parts.append(f"**{data}**" + (f" (plot: `{plot.relative_to(ROOT)}`)" if plot else "")
                     + "\n\n" + table(data_rows))
    text = "\n".join(parts)
    accuracy_report.embed_in_readme(text, "studies/results/cost/", block=BLOCK[0],
                                    command=BLOCK[1], readme=accuracy_report.STUDIES / "cost.md")
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", action="store_true", help="time every trained point")
    parser.add_argument("--summary", action="store_true", help="only write the tables")
    parser.add_argument("--rounds", type=int, default=ROUNDS,
                        help="timing rounds over every model (median)")
    parser.add_argument("--only", nargs="*",
                        help="point names to train or time (default: all)")
    parser.add_argument("--workers", type=int, default=1, help="points trained at a time")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per run")
    parser.add_argument("--training-rate", nargs="+", metavar="MODEL",
                        help="only the training samples/s of these shipped models or "
                        "checkpoints, in one run")
    args = parser.parse_args()
    if args.training_rate:
        print(training_rates(args.training_rate).relative_to(ROOT))
        return
    if args.time:
        print(time_all(args.only, args.rounds).relative_to(ROOT))
    elif not args.summary:
        todo = [p for p in POINTS if not record_path(p.name).is_file()
                and (not args.only or p.name in args.only)]
        print(f"{len(todo)} points to go", flush=True)
        runner.run_all(todo, lambda p: train_point(p, args.threads), args.workers)
    print(summarize())


if __name__ == "__main__":
    main()
