"""`gcf-rt`: predict from a track file, explain one prediction, or describe a model.

Bad input ends with one line on stderr naming file, line and field, and exit code 2; a usage
error with exit code 64 (`gcf_rt.command_line` lists the codes).
"""
from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer

from gcf_rt import autoware
from gcf_rt.command_line import (HELP_OPTIONS, bad_input_exits, progress_bar, run_app,
                                 version_option)
from gcf_rt.errors import GcfError, one_line
from gcf_rt.explain import EXPLANATION_JSON, agent_scene, require_attention, write_explanation_json
from gcf_rt.output import PredictionWriter, check_output_path
from gcf_rt.plausibility import implausibility_warnings
from gcf_rt.predictor import Predictor
from gcf_rt.registry import (DEFAULT_MODEL, INSTALL_RESEARCH, REGISTRY, RESEARCH_DISTRIBUTION,
                             ListedModel, RegisteredModel, Twin, list_models, model_names,
                             resolve_model)
from gcf_rt.results import Prediction
from gcf_rt.text_rows import DELIMITERS, parse_delimiter
from gcf_rt.track_csv import COLUMN_OPTIONS, read_tracks_csv
from gcf_rt.tracks import ColumnMap, TrackTable

PROG = "gcf-rt"
_LISTED_SKIPS = 8  # skipped ids named in the summary line before "..."

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_show_locals=False,
                  context_settings=HELP_OPTIONS,
                  help="Lean GContextFormer runtime: multimodal trajectory prediction, no torch.")


@app.callback()
def _options(show_version: bool = version_option(PROG)) -> None:
    """Lean GContextFormer runtime: multimodal trajectory prediction, no torch."""


def main() -> None:
    """The ``gcf-rt`` entry point."""
    run_app(app, PROG)


_COLUMNS = ColumnMap()  # the column options' defaults
_BAG_PANEL = "Autoware MCAP input"

TracksArgument = Annotated[Path, typer.Argument(
    help="Track file: one row per (time, agent) sample.")]
_NAMES = ", ".join(model_names())
ModelOption = Annotated[Optional[str], typer.Option(
    "--model", help=f"ONNX export, or a shipped model's name ({_NAMES}; see `gcf-rt models`; "
                    f"default {DEFAULT_MODEL}).")]
ThreadsOption = Annotated[Optional[int], typer.Option(
    help="onnxruntime intra-op threads, 1..the cores here (default 1: the faster for the "
         "shipped models at batch 1 and 64).")]
TimeColOption = Annotated[str, typer.Option(help="Time column.")]
IdColOption = Annotated[str, typer.Option(help="Agent id column.")]
XColOption = Annotated[str, typer.Option(help="x column (metres).")]
YColOption = Annotated[str, typer.Option(help="y column (metres).")]
TimeUnitOption = Annotated[float, typer.Option(
    help="Seconds per unit of the time column: 1 for seconds, 0.1 for 10 Hz frame numbers.")]
DtInOption = Annotated[Optional[float], typer.Option(
    help="Input sampling interval in seconds (inferred when omitted).")]
TopKOption = Annotated[Optional[int], typer.Option(
    help="Keep the k most probable modes (at most the model's).")]
NoHeaderOption = Annotated[bool, typer.Option(
    "--no-header", help="The file has no header row (raw ETH/UCY, say): its columns are t, id, x, "
                        "y in that order, or the positions (0, 1, ...) --time-col and the others "
                        "give.")]
DelimiterOption = Annotated[Optional[str], typer.Option(
    help=f"Cell delimiter: {', '.join(DELIMITERS)} (default: sniffed from the first line).")]


def _read_table(tracks: Path, columns: tuple[str, str, str, str], time_unit: float,
                no_header: bool, delimiter: str | None) -> tuple[TrackTable, ColumnMap]:
    """The track file as the column options describe it, and the columns read; without a header
    the column options are positions, their defaults t, id, x, y in that order."""
    chosen = ColumnMap(*columns)
    if no_header:
        defaults, positions = _COLUMNS.as_tuple(), ColumnMap.positions().as_tuple()
        chosen = ColumnMap(*(position if given == default else given
                             for given, default, position in zip(columns, defaults, positions)))
        for given, option in zip(chosen.as_tuple(), COLUMN_OPTIONS):
            if not given.isdigit():
                raise GcfError(f"with --no-header, {option} is a column position (0, 1, ...), "
                               f"got {given!r}", field=option.lstrip("-"))
    return read_tracks_csv(tracks, chosen, time_unit=time_unit, header=not no_header,
                           delimiter=None if delimiter is None else parse_delimiter(delimiter)), \
        chosen


def _bad_input_exits():
    return bad_input_exits(PROG)


@contextmanager
def _time_column_noted(table: TrackTable, time_col: str, time_unit: float) -> Iterator[None]:
    """Say how the time column was read in the errors that depend on it: coarse sampling (the
    table's) and a time (``at``) off the grid or without history."""
    try:
        yield
    except GcfError as err:
        if err.path != table.source and err.field != "at":
            raise
        raise GcfError(f"{err.reason}; time column {time_col!r} read as {time_unit:g} s per "
                       "unit (--time-unit)", path=err.path, line=err.line,
                       field=err.field) from None


@app.command()
def predict(
    tracks: TracksArgument,
    model: ModelOption = None,
    threads: ThreadsOption = None,
    time_col: TimeColOption = _COLUMNS.time,
    id_col: IdColOption = _COLUMNS.agent,
    x_col: XColOption = _COLUMNS.x,
    y_col: YColOption = _COLUMNS.y,
    time_unit: TimeUnitOption = 1.0,
    dt_in: DtInOption = None,
    no_header: NoHeaderOption = False,
    delimiter: DelimiterOption = None,
    at: Annotated[Optional[float], typer.Option(
        help="Predict only from this instant (time-column units, any time: the history is "
             "resampled back from it); default: every step of the model's grid.")] = None,
    top_k: TopKOption = None,
    out: Annotated[Optional[Path], typer.Option(
        help="Output file, .csv or .json (default: CSV on stdout).")] = None,
    heading: Annotated[bool, typer.Option(
        "--heading", help="Also write each point's heading (radians from +x towards +y, the "
                          "direction of travel): a last CSV column, a list per JSON mode.")
    ] = False,
    plot: Annotated[Optional[Path], typer.Option(
        help="Also draw one time (--at, or the busiest) to this image file.")] = None,
    agent: Annotated[Optional[str], typer.Option(
        help="With --plot: zoom to this agent (id as written in the track file), drawn at a time "
             "it is predicted (--at, or its busiest).")] = None,
    topic: Annotated[str, typer.Option(
        help="MCAP input: the autoware_perception_msgs/TrackedObjects topic to read.",
        rich_help_panel=_BAG_PANEL)] = autoware.TRACKING_TOPIC,
    out_topic: Annotated[str, typer.Option(
        help="MCAP input: the topic to write the PredictedObjects on.",
        rich_help_panel=_BAG_PANEL)] = autoware.PREDICTION_TOPIC,
    vehicle_model: Annotated[str, typer.Option(
        help="MCAP input: the model for CAR, TRUCK, BUS, TRAILER and MOTORCYCLE (an ONNX export "
             "or a shipped model's name).", rich_help_panel=_BAG_PANEL)] = "highway",
    pedestrian_model: Annotated[str, typer.Option(
        help="MCAP input: the model for PEDESTRIAN, or 'none' for constant velocity. The shipped "
             "'pedestrian' model is for research use only (MODEL_LICENSES.md).",
        rich_help_panel=_BAG_PANEL)] = autoware.DEFAULT_PEDESTRIAN_MODEL,
    max_agents: Annotated[Optional[int], typer.Option(
        help="MCAP input: per frame and model, at most this many objects get the model, nearest "
             "to the ego first; the others get constant velocity (needs --ego-topic in the bag).",
        rich_help_panel=_BAG_PANEL)] = None,
    deadline_ms: Annotated[Optional[float], typer.Option(
        help="MCAP input: per frame and model, run the model only while it fits this many "
             "milliseconds, nearest to the ego first.", rich_help_panel=_BAG_PANEL)] = None,
    ego_topic: Annotated[str, typer.Option(
        help="MCAP input: the nav_msgs/Odometry topic of the ego position, for --max-agents and "
             "--deadline-ms.", rich_help_panel=_BAG_PANEL)] = autoware.EGO_TOPIC,
    plot_frame: Annotated[Optional[int], typer.Option(
        help="MCAP input, with --plot: the message to draw (from 0; default the last).",
        rich_help_panel=_BAG_PANEL)] = None,
) -> None:
    """Predict every agent with enough history; write one CSV row per predicted point.

    A rosbag2 MCAP file of Autoware's TrackedObjects (`.mcap`, or its bag folder) is predicted
    frame by frame instead, into PredictedObjects in a new MCAP file (`--out`; needs
    `pip install gcf-rt[autoware]`): docs/autoware.md.
    """
    if _is_bag(tracks):
        _predict_bag(tracks, out, topic=topic, out_topic=out_topic, vehicle_model=vehicle_model,
                     pedestrian_model=pedestrian_model, top_k=top_k, threads=threads,
                     max_agents=max_agents, deadline_ms=deadline_ms, ego_topic=ego_topic,
                     plot=plot, plot_frame=plot_frame)
        return
    with _bad_input_exits():
        inputs = [tracks, resolve_model(model)]
        if out is not None:
            check_output_path(out, *inputs)
        if plot is not None:
            from gcf_rt.plot import check_plot_path
            check_plot_path(plot, *inputs, *([] if out is None else [out]))
        elif agent is not None:
            raise GcfError("--agent chooses what --plot draws; give --plot too", field="agent")
        predictor = Predictor(model, threads)
        table, columns = _read_table(tracks, (time_col, id_col, x_col, y_col), time_unit,
                                     no_header, delimiter)
        for note in implausibility_warnings(table, predictor.metadata.agent_type):
            _warn(note)
        tally = _Tally(None if agent is None else table.agent_code(agent))
        with _time_column_noted(table, columns.time, time_unit):
            stream = predictor.stream_tracks(table, None if at is None else at * time_unit,
                                             top_k, dt_in=dt_in)
            with PredictionWriter(out, time_unit, predictor.metadata.dt, heading=heading,
                                  provenance=predictor.provenance) as writer, \
                    progress_bar(stream.n_blocks, "predicting") as advance:
                for block in stream.blocks:
                    writer.write(block)
                    tally.add(block)
                    advance()
        if plot is not None:  # first: a plot of nothing is an error, which says it all
            _plot(plot, table, tally, predictor, at is not None, time_unit)
        if tally.scenes == 0:
            _warn(_nothing_predicted(table, predictor, at, time_unit))
        typer.echo(one_line(_summary(table, tally, stream.skipped_agents, predictor, time_unit,
                                     columns.time, dt_in)), err=True)


def _is_bag(path: Path) -> bool:
    """A rosbag2 recording: an .mcap file, or a bag folder holding one."""
    return path.suffix.lower() == ".mcap" or (path.is_dir() and any(path.glob("*.mcap")))


def _predict_bag(bag: Path, out: Path | None, *, pedestrian_model: str, plot: Path | None,
                 plot_frame: int | None, **options) -> None:
    """`gcf-rt predict` of an Autoware recording: PredictedObjects into a new MCAP file."""
    with _bad_input_exits():
        if out is None or out.suffix.lower() != ".mcap":
            raise GcfError("an MCAP input needs --out FILE.mcap for the PredictedObjects",
                           field="out")
        if plot is not None:
            from gcf_rt.plot import check_plot_path
            check_plot_path(plot, bag, out)
        summary = autoware.predict_bag(bag, out, pedestrian_model=None
                              if pedestrian_model.lower() == "none" else pedestrian_model,
                              **options)
        if plot is not None:
            frame = summary.messages_out - 1 if plot_frame is None else plot_frame
            autoware.plot_bag_frame(out, plot, frame, topic=options["out_topic"])
        typer.echo(one_line(f"gcf-rt: {summary.describe()}"), err=True)


class _Tally:
    """What the summary and the plot need, gathered block by block (predictions are not kept):
    counts, and the predictions at the busiest step so far (the latest of equals) among the
    steps that predict agent code ``focus`` (any step when None). A crowd's step may span
    blocks (`SceneBlock`); its rows are joined first."""

    def __init__(self, focus: int | None) -> None:
        self.focus = focus
        self.scenes = 0
        self.agents: set[int] = set()
        self.steps: set[int] = set()
        self.busiest: Prediction | None = None
        self._last_step: Prediction | None = None  # rows of the newest step, which may go on

    def add(self, block: Prediction) -> None:
        self.scenes += len(block)
        self.agents.update(block.agent.tolist())
        self.steps.update(block.step.tolist())
        for step in np.unique(block.step).tolist():
            rows = block.take(block.step == step)
            if self._last_step is not None and self._last_step.step[0] == step:
                rows = Prediction.concat([self._last_step, rows])
            self._last_step = rows
            if (self.focus is None or (rows.agent == self.focus).any()) and (
                    self.busiest is None or len(rows) >= len(self.busiest)):
                self.busiest = rows


@app.command()
def explain(
    tracks: TracksArgument,
    agent: Annotated[str, typer.Option(help="Target agent id, as written in the track file.")],
    at: Annotated[float, typer.Option(
        help="Time of the target's last observation (time-column units, any time).")],
    out: Annotated[Path, typer.Option(
        help="Folder for the figures and explanation.json (made if missing).")],
    model: Annotated[Optional[str], typer.Option(
        "--model", help="ONNX export with attention outputs (gcf export --with-attention), or a "
                        f"shipped model's name, whose attention twin is used ({_NAMES}; default "
                        f"{DEFAULT_MODEL}).")] = None,
    threads: ThreadsOption = None,
    time_col: TimeColOption = _COLUMNS.time,
    id_col: IdColOption = _COLUMNS.agent,
    x_col: XColOption = _COLUMNS.x,
    y_col: YColOption = _COLUMNS.y,
    time_unit: TimeUnitOption = 1.0,
    dt_in: DtInOption = None,
    no_header: NoHeaderOption = False,
    delimiter: DelimiterOption = None,
    top_k: TopKOption = None,
) -> None:
    """Explain one prediction with its attention maps (paper Figs. 8-10): PNGs and JSON."""
    with _bad_input_exits():
        from gcf_rt.explain_plot import write_figures
        from gcf_rt.plot import require_matplotlib

        require_matplotlib()
        predictor = Predictor(resolve_model(model, attention=True), threads)
        require_attention(predictor)
        table, columns = _read_table(tracks, (time_col, id_col, x_col, y_col), time_unit,
                                     no_header, delimiter)
        with _time_column_noted(table, columns.time, time_unit):
            scene = agent_scene(table, predictor.metadata.spec, agent, at * time_unit,
                                dt_in=dt_in)
        explanation = predictor.explain(scene, top_k=top_k)
        written, notes = write_figures(explanation, 0, out, time_unit)
        write_explanation_json(explanation, 0, out / EXPLANATION_JSON, time_unit)
        for note in notes:
            typer.echo(f"gcf-rt: {note}", err=True)
        neighbours = int(scene.neighbor_mask[0].sum()) - predictor.metadata.target_as_neighbor
        names = ", ".join(path.name for path in written)
        typer.echo(f"gcf-rt: explained agent {agent!r} at t0 = {at:g} with {neighbours} "
                   f"neighbours (variant {predictor.metadata.variant!r}): wrote {names}, "
                   f"{EXPLANATION_JSON} to {out}", err=True)


@app.command()
def info(model: Annotated[Optional[str], typer.Argument(
        help=f"ONNX export, or a shipped model's name ({_NAMES}; default "
             f"{DEFAULT_MODEL}).")] = None) -> None:
    """Print a model's metadata and its input/output names, shapes and types."""
    with _bad_input_exits():
        predictor = Predictor(model)
        typer.echo(f"model: {predictor.model_path}")
        for name, value in asdict(predictor.metadata).items():
            typer.echo(f"{name}: {json.dumps(value, sort_keys=True)}")
        for title, tensors in (("inputs", predictor.inputs), ("outputs", predictor.outputs)):
            typer.echo(f"{title}:")
            for tensor in tensors:
                shape = ", ".join(str(d) for d in tensor.shape)
                typer.echo(f"  {tensor.name}: {tensor.dtype} [{shape}]")


@app.command()
def models(paths: Annotated[bool, typer.Option(
        "--paths", help="Print each installed file's absolute path instead (name, twin, path), "
                        "e.g. for the C++ gcf_predict --model.")] = False) -> None:
    """List the shipped models: name, agent type, training data, step, horizon, validation
    metrics, size."""
    with _bad_input_exits():
        if paths:
            for entry in filter(RegisteredModel.installed, REGISTRY):
                for twin in Twin:
                    if entry.path(twin).is_file():
                        typer.echo(f"{entry.name}\t{twin.value}\t{entry.path(twin).resolve()}")
            return
        rows = [_MODEL_COLUMNS] + [_model_row(listed) for listed in list_models()]
        # A "not installed" row is a name and one note; it does not widen the columns.
        widths = [max(len(row[i]) for row in rows if i == 0 or len(row) > 2)
                  for i in range(len(rows[0]))]
        for row in rows:
            typer.echo("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())


_MODEL_COLUMNS = ("name", "agents", "data", "precision", "dt", "horizon", "validation", "size",
                  "licence")


def _model_row(listed: ListedModel) -> tuple[str, ...]:
    meta = listed.metadata
    if meta is None:
        missing = (f"{RESEARCH_DISTRIBUTION}; {INSTALL_RESEARCH}" if listed.path is None
                   else listed.path.name)
        return (listed.name, f"not installed ({missing})")
    metrics = " ".join(f"{key} {value:.3f}" for key, value in meta.val_metrics.items())
    return (listed.name, meta.agent_type, meta.data, meta.precision, f"{meta.dt:g} s",
            f"{meta.t_pred * meta.dt:g} s", metrics or "-",
            f"{listed.path.stat().st_size / 1e6:.2f} MB", meta.license)


def _plot(path: Path, table: TrackTable, tally: _Tally, predictor: Predictor, at_given: bool,
          time_unit: float) -> None:
    from gcf_rt.plot import plot_step

    if tally.busiest is None:
        if tally.focus is not None:
            raise GcfError(f"agent {table.agent_names[tally.focus]!r} is not predicted "
                           f"{'then' if at_given else 'at any time'}, so there is nothing to "
                           "zoom to", field="agent")
        raise GcfError("nothing was predicted, so there is nothing to plot", path=str(path))
    step = int(tally.busiest.step[0])
    history_s = (predictor.metadata.t_obs - 1) * predictor.metadata.dt
    plot_step(path, table, tally.busiest, step, history_s, time_unit, tally.focus)
    if not at_given:
        among = ("" if tally.focus is None
                 else f" of those predicting {table.agent_names[tally.focus]!r}")
        typer.echo(f"gcf-rt: plotted t0 = {float(tally.busiest.t0[0]) / time_unit:g}, the time"
                   f"{among} with the most predicted agents (choose another with --at)", err=True)


def _warn(note: str) -> None:
    typer.echo(one_line(f"{PROG}: warning: {note}"), err=True)


def _nothing_predicted(table: TrackTable, predictor: Predictor, at: float | None,
                       time_unit: float) -> str:
    """Why a run predicted nothing (it still exits 0: an empty answer is an answer)."""
    meta = predictor.metadata
    if len(table) == 0:
        return f"nothing predicted: {table.source} has no rows"
    first, last = float(table.time.min()) / time_unit, float(table.time.max()) / time_unit
    if at is not None and not first <= at <= last:
        return (f"nothing predicted: --at {at:g} is outside the data ({first:g} to {last:g} in "
                "time-column units)")
    when = "at --at" if at is not None else "at any time"
    return (f"nothing predicted: no agent has {meta.t_obs} steps of {meta.dt:g} s history "
            f"({(meta.t_obs - 1) * meta.dt:g} s) {when}; the time column was read as "
            f"{time_unit:g} s per unit (--time-unit)")


def _summary(table: TrackTable, tally: _Tally, skipped: tuple[str, ...], predictor: Predictor,
             time_unit: float, time_col: str, dt_in: float | None) -> str:
    """One line for stderr: what was read, predicted, skipped and dropped."""
    meta = predictor.metadata
    interval = table.median_interval() if dt_in is None else dt_in
    sampled = "" if interval is None else f", sampled every {interval:g} s"
    line = (f"gcf-rt: read {len(table)} rows of {len(table.agent_names)} agents (time column "
            f"{time_col!r} in units of {time_unit:g} s{sampled}); predicted "
            f"{tally.scenes} scenes of {len(tally.agents)} agents at {len(tally.steps)} times; "
            f"skipped {len(skipped)} agents with under {meta.t_obs} steps of {meta.dt:g} s "
            "history")
    if skipped:
        shown = ", ".join(skipped[:_LISTED_SKIPS])
        more = ", ..." if len(skipped) > _LISTED_SKIPS else ""
        line += f" ({shown}{more})"
    if table.dropped_duplicates:
        line += f"; dropped {table.dropped_duplicates} exact duplicate rows"
    return line


if __name__ == "__main__":
    main()
