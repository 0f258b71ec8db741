"""Picture of one prediction time: observed histories, every agent nearby, the ranked modes.

matplotlib is optional (``pip install 'gcf-rt[plot]'``) and imported only here, only when called.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gcf_rt.atomic import atomic_path
from gcf_rt.errors import GcfError
from gcf_rt.grid import grid_times
from gcf_rt.output import refuse_overwrite
from gcf_rt.results import Prediction
from gcf_rt.tracks import TrackTable

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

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


PLOT_MODES = 6  # modes drawn per agent, most probable first: more only hide each other
LABEL_POINTS = 7  # label font size
HISTORY_COLOUR = "0.15"  # predicted agents' histories: dark, so that colour means prediction


def plot_step(path: str | Path, tracks: TrackTable, prediction: Prediction, step: int,
              history_s: float, time_unit: float = 1.0, focus: int | None = None) -> None:
    """Save `draw_step`'s figure to ``path`` (its suffix is the format)."""
    save_figure(draw_step(tracks, prediction, step, history_s, time_unit, focus), Path(path),
                bbox_inches="tight")


def draw_step(tracks: TrackTable, prediction: Prediction, step: int, history_s: float,
              time_unit: float = 1.0, focus: int | None = None) -> Figure:
    """A figure of the predictions made at grid ``step``, true to scale.

    Grey: every agent's raw positions over the ``history_s`` seconds up to t0 (the neighbours).
    Dark: each predicted agent's history; colour: its `PLOT_MODES` most probable modes, line width
    and opacity growing with the mode's probability (`mode_styles`). The view holds the predicted
    agents, or only agent code ``focus`` and what lies around it (`view_limits`); the focus
    agent's modes are labelled with their probabilities.
    """
    require_matplotlib()
    from matplotlib.figure import Figure  # no pyplot: no global state, safe off the main thread

    t0 = float(grid_times([step], prediction.dt, prediction.time_origin)[0])
    rows = np.flatnonzero(prediction.step == step)
    recent = (tracks.time >= t0 - history_s - 1e-9) & (tracks.time <= t0 + 1e-9)
    histories = [_history(tracks, recent, prediction.agent[row]) for row in rows]
    shown = min(PLOT_MODES, prediction.trajectories.shape[1])
    # Indices into rows of the focus agent (one at most), or of every agent for the whole view.
    in_view = (np.arange(len(rows)) if focus is None
               else np.flatnonzero(prediction.agent[rows] == focus))
    limits = view_limits(np.vstack([prediction.trajectories[rows[in_view], :shown].reshape(-1, 2),
                                    *(histories[i] for i in in_view)]),
                         min_span=20.0 if focus is None else 40.0)
    figure = Figure(figsize=figure_size(limits), dpi=120)
    axes = figure.add_subplot()
    for code in np.unique(tracks.agent[recent]):
        xy = _history(tracks, recent, code)
        axes.plot(xy[:, 0], xy[:, 1], color="0.65", linewidth=1.0, zorder=1)
    starts = np.empty((len(rows), 2))
    for i, (row, history) in enumerate(zip(rows, histories)):
        colour = f"C{i % 10}"
        starts[i] = prediction.trajectories[row, 0, 0] if len(history) == 0 else history[-1]
        # Under the modes: on a lane, one agent's future runs along the history of the next.
        axes.plot(history[:, 0], history[:, 1], color=HISTORY_COLOUR, linewidth=1.2, zorder=2,
                  solid_capstyle="round")
        widths, alphas = mode_styles(prediction.probabilities[row, :shown])
        for mode in range(shown - 1, -1, -1):  # the most probable drawn last, on top
            path_xy = np.vstack([starts[i], prediction.trajectories[row, mode]])
            axes.plot(path_xy[:, 0], path_xy[:, 1], color=colour, linewidth=widths[mode],
                      alpha=alphas[mode], zorder=3, solid_capstyle="round")
    axes.scatter(starts[:, 0], starts[:, 1], c=[f"C{i % 10}" for i in range(len(rows))], s=16,
                 zorder=4, edgecolors="white", linewidths=0.5)
    axes.set_xlim(*limits[0])
    axes.set_ylim(*limits[1])
    axes.set_aspect("equal", adjustable="box")
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")
    names = [str(prediction.agent_names[prediction.agent[row]]) for row in rows]
    focused = [] if focus is None else in_view.tolist()
    # Labels in priority order, placed greedily: the focus agent, its modes' ends, the others.
    labels = [(starts[i], names[i], True) for i in focused]
    labels += [(prediction.trajectories[rows[i], mode, -1],
                f"{prediction.probabilities[rows[i], mode]:.0%}", False)
               for i in focused for mode in range(shown)]
    labels += [(starts[i], names[i], False) for i in range(len(rows)) if i not in focused]
    _draw_labels(axes, figure, labels)
    zoom = "" if focus is None else f", zoomed to agent {prediction.agent_names[focus]}"
    axes.set_title(f"t0 = {t0 / time_unit:g} (input time units): {len(rows)} agents, top "
                   f"{shown} of {prediction.trajectories.shape[1]} modes each, width ~ "
                   f"probability{zoom}", fontsize=9)
    return figure


def view_limits(points: np.ndarray, margin: float = 4.0, min_span: float = 20.0
                ) -> tuple[tuple[float, float], tuple[float, float]]:
    """(x, y) axis limits in metres around ``points`` [n, 2]: their box grown by ``margin`` on
    every side, each side at least ``min_span`` long (centred), so that a lone parked agent still
    shows its surroundings."""
    low, high = points.min(axis=0) - margin, points.max(axis=0) + margin
    centre, half = (low + high) / 2, np.maximum(high - low, min_span) / 2
    return ((float(centre[0] - half[0]), float(centre[0] + half[0])),
            (float(centre[1] - half[1]), float(centre[1] + half[1])))


def figure_size(limits: tuple[tuple[float, float], tuple[float, float]]
                ) -> tuple[float, float]:
    """Inches for true-scale axes over ``limits``: a crossing gets a near-square 12-inch figure, a
    long road up to 20 inches of width so that its lanes stay apart (plus room for the title and
    the x label)."""
    span_x, span_y = (hi - lo for lo, hi in limits)
    width = float(np.clip(3.0 * span_x / span_y, 12.0, 20.0))
    return width, float(np.clip(width * span_y / span_x, 2.5, 9.0)) + 1.0


def mode_styles(probabilities: np.ndarray, thinnest: float = 0.4, thickest: float = 3.5
                ) -> tuple[np.ndarray, np.ndarray]:
    """Line widths (points) and opacities of modes with these probabilities: both grow with the
    probability itself, not with its rank, so that a confident agent's top mode is bolder than an
    unsure one's. The square root keeps the 2-5 % modes of a 20-mode model visible."""
    strength = np.sqrt(np.clip(probabilities, 0.0, 1.0))
    return thinnest + (thickest - thinnest) * strength, 0.25 + 0.75 * strength


def place_labels(anchors: np.ndarray, sizes: np.ndarray, gap: float = 3.0) -> np.ndarray:
    """Offsets (points) of labels from their ``anchors`` [n, 2] (points) so that the boxes of
    ``sizes`` [n, 2] (width, height in points) do not overlap, greedily in the given order (put
    the important first): each label takes the first free place of eight around its anchor, ring
    after ring further out; where none is free within four rings, the least covered one."""
    directions = np.array([(1, 1), (1, -1), (-1, 1), (-1, -1), (1, 0), (-1, 0), (0, 1), (0, -1)])
    placed: list[np.ndarray] = []  # boxes as (x0, y0, x1, y1)
    offsets = np.empty_like(anchors, dtype=float)
    for i, (anchor, size) in enumerate(zip(anchors, sizes)):
        best, best_cover = None, np.inf
        for ring in range(1, 5):
            for direction in directions:
                # Corner-to-anchor placement: the box grows away from the anchor.
                reach = direction * (gap + (ring - 1) * size)
                low = anchor + reach + np.where(direction < 0, -size, 0) \
                    + np.where(direction == 0, -size / 2, 0)
                box = np.concatenate([low, low + size])
                cover = sum(_overlap(box, other) for other in placed)
                if cover < best_cover:
                    best, best_cover = box, cover
                if cover == 0:
                    break
            if best_cover == 0:
                break
        placed.append(best)
        offsets[i] = best[:2] - anchor
    return offsets


def _overlap(a: np.ndarray, b: np.ndarray) -> float:
    width = min(a[2], b[2]) - max(a[0], b[0])
    height = min(a[3], b[3]) - max(a[1], b[1])
    return max(width, 0.0) * max(height, 0.0)


def _draw_labels(axes: Axes, figure: Figure, labels: list[tuple[np.ndarray, str, bool]]) -> None:
    """Write each (xy, text, bold) label in view next to its point, kept apart by
    `place_labels` in the given order; a label pushed far off gets a leader line."""
    (x0, x1), (y0, y1) = axes.get_xlim(), axes.get_ylim()
    labels = [label for label in labels if x0 <= label[0][0] <= x1 and y0 <= label[0][1] <= y1]
    if not labels:
        return
    axes.apply_aspect()  # the axes box final, so that data -> points is too
    points = np.array([xy for xy, _, _ in labels])
    anchors = axes.transData.transform(points) * 72.0 / figure.dpi
    sizes = np.array([[0.6 * LABEL_POINTS * len(text) + 2.0, LABEL_POINTS + 2.0]
                      for _, text, _ in labels])
    for (xy, text, bold), offset in zip(labels, place_labels(anchors, sizes)):
        far = np.hypot(*offset) > 3 * LABEL_POINTS
        axes.annotate(text, xy, xytext=offset + 1.0, textcoords="offset points",
                      fontsize=LABEL_POINTS, fontweight="bold" if bold else "normal",
                      ha="left", va="bottom", zorder=5,
                      arrowprops={"arrowstyle": "-", "color": "0.4", "linewidth": 0.5}
                      if far else None)


def _history(tracks: TrackTable, recent: np.ndarray, code: int) -> np.ndarray:
    """Agent ``code``'s raw positions among the ``recent`` rows, oldest first."""
    own = recent & (tracks.agent == code)
    return tracks.xy[own][np.argsort(tracks.time[own])]


def save_figure(figure: Figure, path: Path, **options) -> None:
    """Every figure of the project goes to disk through this: renamed into place whole, in the
    format its extension names; a failure is one `GcfError` naming the file."""
    path = Path(path)
    try:
        with atomic_path(path) as temp:
            figure.savefig(temp, format=path.suffix.lower().lstrip("."), **options)
    except (OSError, ValueError) as err:  # ValueError: an extension matplotlib cannot write
        raise GcfError(f"cannot write plot: {err}", path=str(path)) from None
