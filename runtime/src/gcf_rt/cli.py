"""`gcf-rt`: predict from a track file, explain one prediction, or describe a model.

Bad input ends with one line on stderr naming file, line and field, and exit code 2.
"""
from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from importlib import resources
from pathlib import Path
from typing import Annotated, Optional

import typer

from gcf_rt.errors import GcfError
from gcf_rt.explain import (EXPLANATION_JSON, SHIPPED_ATTENTION_MODEL, agent_scene,
                            require_attention, write_explanation_json)
from gcf_rt.output import check_output_path, write_prediction
from gcf_rt.predictor import Predictor, TrackPrediction
from gcf_rt.tracks import ColumnMap, TrackTable, read_tracks_csv

EXIT_BAD_INPUT = 2
_LISTED_SKIPS = 8  # skipped ids named in the summary line before "..."

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_show_locals=False,
                  help="Lean GContextFormer runtime: multimodal trajectory prediction, no torch.")

_COLUMNS = ColumnMap()  # the column options' defaults

TracksArgument = Annotated[Path, typer.Argument(
    help="Track file: one row per (time, agent) sample.")]
ModelOption = Annotated[Optional[Path], typer.Option(
    "--model", help="ONNX export to use (default: the model shipped with gcf-rt).")]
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


@app.callback()
def _quiet_onnxruntime() -> None:
    """Keep onnxruntime's own warnings off stderr, where each message is one line."""
    import onnxruntime

    onnxruntime.set_default_logger_severity(3)


@contextmanager
def _bad_input_exits() -> Iterator[None]:
    """Turn a GcfError into its one-line message and exit code 2, never a traceback."""
    try:
        yield
    except GcfError as err:
        typer.echo(f"gcf-rt: error: {err}", err=True)
        raise typer.Exit(EXIT_BAD_INPUT) from None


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
    time_col: TimeColOption = _COLUMNS.time,
    id_col: IdColOption = _COLUMNS.agent,
    x_col: XColOption = _COLUMNS.x,
    y_col: YColOption = _COLUMNS.y,
    time_unit: TimeUnitOption = 1.0,
    dt_in: DtInOption = None,
    at: Annotated[Optional[float], typer.Option(
        help="Predict only from this time (time-column units, on the model grid); "
             "default: every time.")] = None,
    top_k: TopKOption = None,
    out: Annotated[Optional[Path], typer.Option(
        help="Output file, .csv or .json (default: CSV on stdout).")] = None,
    plot: Annotated[Optional[Path], typer.Option(
        help="Also draw one time (--at, or the busiest) to this image file.")] = None,
) -> None:
    """Predict every agent with enough history; write one CSV row per predicted point."""
    with _bad_input_exits():
        if out is not None:
            check_output_path(out)
        if plot is not None:
            from gcf_rt.plot import require_matplotlib
            require_matplotlib()
        predictor = Predictor(model)
        table = read_tracks_csv(tracks, ColumnMap(time_col, id_col, x_col, y_col),
                                time_unit=time_unit)
        with _time_column_noted(table, time_col, time_unit):
            result = predictor.predict_tracks(table, None if at is None else at * time_unit,
                                              top_k, dt_in=dt_in)
        write_prediction(result.prediction, out, time_unit)
        if plot is not None:
            _plot(plot, table, result, predictor, at is not None, time_unit)
        typer.echo(_summary(table, result, predictor, time_unit, time_col, dt_in), err=True)


@app.command()
def explain(
    tracks: TracksArgument,
    agent: Annotated[str, typer.Option(help="Target agent id, as written in the track file.")],
    at: Annotated[float, typer.Option(
        help="Time of the target's last observation (time-column units, on the model grid).")],
    out: Annotated[Path, typer.Option(
        help="Folder for the figures and explanation.json (made if missing).")],
    model: Annotated[Optional[Path], typer.Option(
        "--model", help="ONNX export with attention outputs (gcf export --with-attention; "
                        f"default: the shipped {SHIPPED_ATTENTION_MODEL}).")] = None,
    time_col: TimeColOption = _COLUMNS.time,
    id_col: IdColOption = _COLUMNS.agent,
    x_col: XColOption = _COLUMNS.x,
    y_col: YColOption = _COLUMNS.y,
    time_unit: TimeUnitOption = 1.0,
    dt_in: DtInOption = None,
    top_k: TopKOption = None,
) -> None:
    """Explain one prediction with its attention maps (paper Figs. 8-10): PNGs and JSON."""
    with _bad_input_exits():
        from gcf_rt.explain_plot import write_figures
        from gcf_rt.plot import require_matplotlib

        require_matplotlib()
        predictor = _attention_predictor(model)
        require_attention(predictor)
        table = read_tracks_csv(tracks, ColumnMap(time_col, id_col, x_col, y_col),
                                time_unit=time_unit)
        with _time_column_noted(table, time_col, time_unit):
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
def info(model: Annotated[Optional[Path], typer.Argument(
        help="ONNX export (default: the model shipped with gcf-rt).")] = None) -> None:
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


def _attention_predictor(model: Path | None) -> Predictor:
    """The given model, or the attention export shipped with gcf-rt."""
    if model is not None:
        return Predictor(model)
    with resources.as_file(resources.files("gcf_rt") / "models" / SHIPPED_ATTENTION_MODEL) as path:
        return Predictor(path)


def _plot(path: Path, table: TrackTable, result: TrackPrediction, predictor: Predictor,
          at_given: bool, time_unit: float) -> None:
    from gcf_rt.plot import busiest_step, plot_step

    step = busiest_step(result.prediction)
    if step is None:
        raise GcfError("nothing was predicted, so there is nothing to plot", path=str(path))
    history_s = (predictor.metadata.t_obs - 1) * predictor.metadata.dt
    plot_step(path, table, result.prediction, step, history_s, time_unit)
    if not at_given:
        typer.echo(f"gcf-rt: plotted t0 = {step * predictor.metadata.dt / time_unit:g}, the time "
                   "with the most predicted agents (choose another with --at)", err=True)


def _summary(table: TrackTable, result: TrackPrediction, predictor: Predictor, time_unit: float,
             time_col: str, dt_in: float | None) -> str:
    """One line for stderr: what was read, predicted, skipped and dropped."""
    prediction, meta = result.prediction, predictor.metadata
    interval = table.median_interval() if dt_in is None else dt_in
    sampled = "" if interval is None else f", sampled every {interval:g} s"
    line = (f"gcf-rt: read {len(table)} rows of {len(table.agent_names)} agents (time column "
            f"{time_col!r} in units of {time_unit:g} s{sampled}); predicted "
            f"{len(prediction)} scenes of {len(set(prediction.agent.tolist()))} agents at "
            f"{len(set(prediction.step.tolist()))} times; skipped {result.n_skipped} agents with "
            f"under {meta.t_obs} steps of {meta.dt:g} s history")
    if result.skipped_agents:
        shown = ", ".join(result.skipped_agents[:_LISTED_SKIPS])
        more = ", ..." if result.n_skipped > _LISTED_SKIPS else ""
        line += f" ({shown}{more})"
    if table.dropped_duplicates:
        line += f"; dropped {table.dropped_duplicates} exact duplicate rows"
    return line


if __name__ == "__main__":
    app()
