"""Picture of one prediction time: observed histories, every agent nearby, the ranked modes.

matplotlib is optional (``pip install 'gcf-rt[plot]'``) and imported only here, only when called.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.output import refuse_overwrite
from gcf_rt.results import Prediction
from gcf_rt.tracks import TrackTable

INSTALL_HINT = "plotting needs matplotlib: pip install 'gcf-rt[plot]'"


def require_matplotlib() -> None:
    """Fail early, with the install hint, when matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise GcfError(INSTALL_HINT) from None


def check_plot_path(path: str | Path, *others: str | Path) -> None:
    """Refuse, before any output is written, a plot path matplotlib cannot write (format, folder)
    or that names one of ``others`` (the inputs, the prediction output)."""
    require_matplotlib()
    from matplotlib.figure import Figure

    path = Path(path)
    formats = Figure().canvas.get_supported_filetypes()
    if path.suffix.lower().lstrip(".") not in formats:
        raise GcfError(f"unknown image format; use one of {', '.join(sorted(formats))}",
                       path=str(path))
    if not path.parent.is_dir():
        raise GcfError("cannot write plot: no such folder", path=str(path))
    refuse_overwrite(path, *others)


def plot_step(path: str | Path, tracks: TrackTable, prediction: Prediction, step: int,
              history_s: float, time_unit: float = 1.0) -> None:
    """Save a figure of the predictions made at grid ``step``.

    Grey: every agent's raw positions over the ``history_s`` seconds up to t0 (the neighbours).
    Colour: each predicted agent's history and its modes, line width and opacity growing with the
    mode's probability.
    """
    require_matplotlib()
    from matplotlib.figure import Figure  # no pyplot: no global state, safe off the main thread

    t0 = step * prediction.dt
    rows = np.flatnonzero(prediction.step == step)
    recent = (tracks.time >= t0 - history_s - 1e-9) & (tracks.time <= t0 + 1e-9)
    figure = Figure(figsize=_figure_size(tracks.xy[recent]), dpi=120)
    axes = figure.add_subplot()
    for code in np.unique(tracks.agent[recent]):
        own = recent & (tracks.agent == code)
        xy = tracks.xy[own][np.argsort(tracks.time[own])]
        axes.plot(xy[:, 0], xy[:, 1], color="0.6", linewidth=1.0, zorder=1)
    for i, row in enumerate(rows):
        colour = f"C{i % 10}"
        code = prediction.agent[row]
        own = recent & (tracks.agent == code)
        history = tracks.xy[own][np.argsort(tracks.time[own])]
        axes.plot(history[:, 0], history[:, 1], color=colour, linewidth=2.0, zorder=3)
        start = prediction.trajectories[row, 0, :1] if len(history) == 0 else history[-1:]
        axes.scatter(start[:, 0], start[:, 1], color=colour, s=18, zorder=4)
        axes.annotate(str(prediction.agent_names[code]), start[0], fontsize=7,
                      xytext=(3, 3), textcoords="offset points")
        probabilities = prediction.probabilities[row]
        for mode in range(probabilities.shape[0]):
            p = probabilities[mode] / probabilities.max()
            path_xy = np.vstack([start, prediction.trajectories[row, mode]])
            axes.plot(path_xy[:, 0], path_xy[:, 1], color=colour, linewidth=0.5 + 2.5 * p,
                      alpha=0.2 + 0.8 * p, zorder=2)
    axes.set_aspect("equal", adjustable="box")
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")
    axes.set_title(f"t0 = {t0 / time_unit:g} (input time units): {len(rows)} agents, "
                   f"{prediction.trajectories.shape[1]} modes each; width ~ probability")
    path = Path(path)
    temp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:  # beside the target, then renamed: a failure leaves no half image
        figure.savefig(temp, bbox_inches="tight", format=path.suffix.lower().lstrip("."))
        os.replace(temp, path)
    except (OSError, ValueError) as err:  # ValueError: an extension matplotlib cannot write
        temp.unlink(missing_ok=True)
        raise GcfError(f"cannot write plot: {err}", path=str(path)) from None


def _figure_size(points: np.ndarray, width: float = 12.0) -> tuple[float, float]:
    """Inches for true-scale axes: a road scene is long and thin, a crossing nearly square."""
    if len(points) == 0:
        return width, width / 2
    span = np.ptp(points, axis=0) + 10.0  # metres, with a margin
    return width, float(np.clip(width * span[1] / span[0], 2.5, 9.0)) + 1.0
