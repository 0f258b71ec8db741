"""`gcf-rt`: predict from a track file, or describe a model.

Bad input ends with one line on stderr naming file, line and field, and exit code 2.
"""
from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Optional

import typer

from gcf_rt.errors import GcfError
from gcf_rt.output import check_output_path, write_prediction
from gcf_rt.predictor import Predictor, TrackPrediction
from gcf_rt.tracks import ColumnMap, TrackTable, read_tracks_csv

EXIT_BAD_INPUT = 2
_LISTED_SKIPS = 8  # skipped ids named in the summary line before "..."

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_show_locals=False,
                  help="Lean GContextFormer runtime: multimodal trajectory prediction, no torch.")

ModelOption = Annotated[Optional[Path], typer.Option(
    "--model", help="ONNX export to use (default: the model shipped with gcf-rt).")]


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


@app.command()
def predict(
    tracks: Annotated[Path, typer.Argument(help="Track file: one row per (time, agent) sample.")],
    model: ModelOption = None,
    time_col: Annotated[str, typer.Option(help="Time column.")] = "t",
    id_col: Annotated[str, typer.Option(help="Agent id column.")] = "agent_id",
    x_col: Annotated[str, typer.Option(help="x column (metres).")] = "x",
    y_col: Annotated[str, typer.Option(help="y column (metres).")] = "y",
    time_unit: Annotated[float, typer.Option(
        help="Seconds per unit of the time column: 1 for seconds, 0.1 for 10 Hz frame numbers.")
    ] = 1.0,
    dt_in: Annotated[Optional[float], typer.Option(
        help="Input sampling interval in seconds (inferred when omitted).")] = None,
    at: Annotated[Optional[float], typer.Option(
        help="Predict only from this time (time-column units, on the model grid); "
             "default: every time.")] = None,
    top_k: Annotated[Optional[int], typer.Option(
        help="Keep the k most probable modes (at most the model's).")] = None,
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
        try:
            result = predictor.predict_tracks(table, None if at is None else at * time_unit,
                                              top_k, dt_in=dt_in)
        except GcfError as err:
            if err.path != table.source and err.field != "at":
                raise
            # Coarse sampling and an off-grid --at depend on how the time column was read.
            raise GcfError(f"{err.reason}; time column {time_col!r} read as {time_unit:g} s per "
                           "unit (--time-unit)", path=err.path, line=err.line,
                           field=err.field) from None
        write_prediction(result.prediction, out, time_unit)
        if plot is not None:
            _plot(plot, table, result, predictor, at is not None, time_unit)
        typer.echo(_summary(table, result, predictor, time_unit, time_col, dt_in), err=True)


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
