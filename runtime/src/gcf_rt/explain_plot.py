"""Figures of an `Explanation` for one scene: the scene and the paper's Figs. 8-10, one PNG each.

Weights are averaged over heads, as in the paper (section 3.4.1); the JSON keeps every head.
matplotlib is optional (``pip install 'gcf-rt[plot]'``) and imported only when drawing.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gcf_rt.contract import (ALPHA, CONTEXT_ATTENTION, CONTEXT_WEIGHT, CROSS_ENHANCED,
                             CROSS_STANDARD, GATE)
from gcf_rt.errors import GcfError
from gcf_rt.explain import DecoderAttention, Explanation
from gcf_rt.plot import require_matplotlib, save_figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

DPI = 90  # modest: the committed example set stays small
PANEL_WIDTH = 7.5  # inches of one world-frame panel
WEIGHT_COLOURS = "turbo"  # attention weights, blue (low) to red (high) as in the paper
PROBABILITY_COLOURS = "viridis"
CELL_LABELS_UP_TO = 240  # cross-attention cells; more would be unreadable


@dataclass(frozen=True)
class SceneView:
    """What the figures draw of one scene, world frame: the valid slots only, in slot order."""

    history: np.ndarray  # [T_obs, 2]
    slots: np.ndarray  # valid slot indices
    slot_histories: np.ndarray  # [S, T_obs, 2]
    slot_names: tuple[str, ...]  # agent ids, "(target)" marked
    is_target: np.ndarray  # [S] bool: the slot holds the target itself
    paths: np.ndarray  # [k, 1 + T_pred, 2]: predictions from the last observed point
    probabilities: np.ndarray  # [k]
    mode_ids: np.ndarray  # [k]
    caption: str  # which agent, when

    @classmethod
    def of(cls, explanation: Explanation, row: int, time_unit: float) -> SceneView:
        scenes, prediction = explanation.scenes, explanation.prediction
        history = scenes.target_obs[row]
        slots = explanation.valid_slots(row)
        is_target = np.array([explanation.is_target_slot(int(s)) for s in slots], dtype=bool)
        names = [explanation.slot_agent(row, int(s)) or f"slot {s}" for s in slots]
        names = [f"{n} (target)" if target else n for n, target in zip(names, is_target)]
        start = np.broadcast_to(history[-1], (prediction.trajectories.shape[1], 1, 2))
        who = ("scene" if prediction.agent is None else
               f"agent {prediction.agent_ids[row]} at t0 = {prediction.t0[row] / time_unit:g}")
        return cls(history, slots, scenes.neighbor_obs[row, slots], tuple(names), is_target,
                   np.concatenate([start, prediction.trajectories[row]], axis=1),
                   prediction.probabilities[row], prediction.mode_indices[row], who)

    @property
    def others(self) -> np.ndarray:
        """Positions in ``slots`` of the other agents."""
        return np.flatnonzero(~self.is_target)

    def panel_size(self) -> tuple[float, float]:
        """Inches for a true-scale panel: a road scene is long and thin, a crossing square."""
        points = np.concatenate([self.history, self.paths.reshape(-1, 2),
                                 self.slot_histories.reshape(-1, 2)])
        span = np.ptp(points, axis=0) + 10.0  # metres, with a margin
        return PANEL_WIDTH, float(np.clip(PANEL_WIDTH * span[1] / span[0], 1.6, 6.0)) + 0.6


def write_figures(explanation: Explanation, row: int, out_dir: Path,
                  time_unit: float = 1.0) -> tuple[list[Path], list[str]]:
    """Draw scene ``row`` and every figure its model's maps allow into ``out_dir``.

    Returns the files written and, per figure the variant cannot give, one line saying why.
    """
    require_matplotlib()
    view = SceneView.of(explanation, row, time_unit)
    variant = explanation.metadata.variant
    figures = {"scene.png": _scene_figure(view)}
    notes = []
    alpha, context, pairs = (explanation.mode_weights(name)
                             for name in (ALPHA, CONTEXT_WEIGHT, CONTEXT_ATTENTION))
    if alpha is None or (context is None and pairs is None):
        notes.append(f"Fig. 8 (MAE mode weights) cannot be drawn: the {variant!r} model's encoder "
                     "is standard self-attention, without alpha or context weights (its "
                     "self_attention maps are in the JSON)")
    else:
        weights = {"mode context alpha (eq. 7)": alpha[:, row]}
        if context is not None:
            weights["context-aware transformation softmax(s) (eqs. 9-10)"] = context[:, row]
        else:  # a mode's weight is what the others give it: the K x K map's column mean
            weights["weight each mode receives from all modes (eqs. 9-10, K x K)"] = \
                pairs[:, row].mean(axis=-2)
            figures["fig8_mae_pairs.png"] = _mae_pairs_figure(view, pairs[:, row])
        figures["fig8_mae_modes.png"] = _mae_modes_figure(view, weights)
        figures["fig8_mae_paths.png"] = _mae_paths_figure(view, weights)
    decoder = [layer.mean_over_heads() for layer in explanation.decoder]
    if view.slots.size == 0:
        notes.append("Figs. 9-10 cannot be drawn: the scene has no neighbour slots")
    else:
        if not decoder or any(layer.beta is None for layer in decoder):
            notes.append(f"Fig. 9 (HID neighbour context beta) cannot be drawn: the {variant!r} "
                         "model's decoder is standard cross-attention")
        else:
            figures["fig9_neighbor_context.png"] = _neighbor_context_figure(
                view, [layer.beta[row, view.slots] for layer in decoder])
        if not decoder or any(layer.cross_standard is None for layer in decoder):
            notes.append("Fig. 10 cannot be drawn: the model outputs no cross-attention maps")
        else:
            if any(layer.cross_enhanced is None for layer in decoder):
                notes.append(f"Fig. 10 shows the standard cross-attention only: the {variant!r} "
                             "model's decoder has no context-enhanced path or gate")
            figures["fig10_cross_attention.png"] = _cross_attention_figure(view, decoder, row)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise GcfError(f"cannot create the folder: {err.strerror}", path=str(out_dir)) from None
    written = []
    for name, figure in figures.items():
        written.append(out_dir / name)
        save_figure(figure, written[-1])
    return written, notes


def _new_figure(width: float, height: float) -> Figure:
    from matplotlib.figure import Figure  # no pyplot: no global state, safe off the main thread

    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")



def _world_axes(axes: Axes) -> None:
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")


def _draw_histories(axes: Axes, view: SceneView) -> None:
    """Neighbours in grey, labelled by id, and the target's history in black."""
    for i in view.others:
        xy = view.slot_histories[i]
        axes.plot(xy[:, 0], xy[:, 1], color="0.6", linewidth=1.2, zorder=1)
        axes.annotate(view.slot_names[i], xy[-1], fontsize=7, color="0.35", xytext=(2, 2),
                      textcoords="offset points")
    axes.plot(view.history[:, 0], view.history[:, 1], color="black", linewidth=2.2, zorder=3)
    axes.scatter(*view.history[-1], color="black", s=18, zorder=4)


def _draw_paths(axes: Axes, view: SceneView, values: np.ndarray, colours: str,
                norm: Normalize, widths: np.ndarray | None = None):
    """The predicted paths coloured by ``values`` (one per kept mode), highest drawn on top."""
    from matplotlib.collections import LineCollection

    order = np.argsort(values, kind="stable")
    lines = LineCollection(list(view.paths[order]), array=values[order], cmap=colours, norm=norm,
                           linewidths=1.6 if widths is None else widths[order], zorder=2)
    axes.add_collection(lines)
    axes.autoscale_view()
    return lines


def _scene_figure(view: SceneView) -> Figure:
    from matplotlib.colors import Normalize

    figure = _new_figure(*view.panel_size())
    axes = figure.add_subplot()
    _draw_histories(axes, view)
    p = view.probabilities
    lines = _draw_paths(axes, view, p, PROBABILITY_COLOURS, Normalize(0.0, p.max()),
                        0.8 + 2.4 * p / p.max())
    for rank in range(min(3, len(p))):
        axes.annotate(f"#{rank} p={p[rank]:.2f}", view.paths[rank, -1], fontsize=7,
                      xytext=(3, -3 - 8 * rank), textcoords="offset points")
    figure.colorbar(lines, ax=axes, label="mode probability", shrink=0.9)
    _world_axes(axes)
    axes.set_title(f"{view.caption}: history (black), {len(view.others)} neighbours (grey), "
                   f"top-{len(p)} predictions", fontsize=9)
    return figure


def _mae_modes_figure(view: SceneView, weights: dict[str, np.ndarray]) -> Figure:
    """Fig. 8 as numbers: each submodule's weight of every mode id, per layer and aggregated."""
    from matplotlib.colors import Normalize

    figure = _new_figure(10.0, 1.6 + 1.9 * len(weights))
    for axes, (title, per_layer) in zip(figure.subplots(len(weights), 1, squeeze=False)[:, 0],
                                        weights.items()):
        rows = np.vstack([per_layer, per_layer.mean(0)])  # [L + 1, K]
        image = axes.imshow(rows, aspect="auto", cmap=WEIGHT_COLOURS,
                            norm=Normalize(0.0, rows.max()), interpolation="nearest")
        axes.scatter(view.mode_ids, np.full(len(view.mode_ids), -0.75), marker="v", s=10,
                     color="black", clip_on=False)
        axes.set_yticks(range(len(rows)),
                        [f"layer {i + 1}" for i in range(len(per_layer))] + ["mean of layers"])
        axes.set_xlabel("mode id")
        axes.set_title(title, fontsize=9)
        figure.colorbar(image, ax=axes, label="weight", pad=0.01)
    figure.suptitle(f"Fig. 8, MAE: weight of each of the K modes, {view.caption} "
                    "(head-averaged; \u25bc = the kept top-k modes)", fontsize=10)
    return figure


def _mae_pairs_figure(view: SceneView, pairs: np.ndarray) -> Figure:
    """Fig. 8 for an MAE read mode against mode (dot or pairwise): the K x K context-aware
    attention (row k: how mode k weighs mode j), per layer and aggregated, head-averaged; the
    kept modes are marked on both axes."""
    from matplotlib.colors import Normalize

    maps = list(pairs) + [pairs.mean(0)]  # [K, K] each
    figure = _new_figure(4.2 * len(maps), 4.4)
    for i, (axes, weights) in enumerate(zip(figure.subplots(1, len(maps), squeeze=False)[0],
                                            maps)):
        image = axes.imshow(weights, cmap=WEIGHT_COLOURS, norm=Normalize(0.0, weights.max()),
                            interpolation="nearest")
        for mark in (axes.scatter(view.mode_ids, np.full(len(view.mode_ids), -1.5)),
                     axes.scatter(np.full(len(view.mode_ids), -1.5), view.mode_ids)):
            mark.set(sizes=[8], color="black", clip_on=False)
        axes.set_xlabel("mode j (attended)")
        axes.set_ylabel("mode k (attending)")
        axes.set_title(f"layer {i + 1}" if i < len(pairs) else "mean of layers", fontsize=9)
        figure.colorbar(image, ax=axes, label="weight", pad=0.01, shrink=0.8)
    # "Mode against mode" covers both K x K readings (dot, additive pairwise); the graph's
    # metadata does not say which one it is.
    figure.suptitle(f"Fig. 8, MAE mode against mode: context-aware attention between the K "
                    f"modes, {view.caption} (head-averaged; dots = the kept top-k modes)",
                    fontsize=10)
    return figure


def _mae_paths_figure(view: SceneView, weights: dict[str, np.ndarray]) -> Figure:
    """Fig. 8 drawn: per layer and aggregated, the kept paths coloured by their mode's weight,
    one colour scale per submodule."""
    from matplotlib.colors import Normalize

    width, height = view.panel_size()
    n_rows = len(next(iter(weights.values()))) + 1
    figure = _new_figure(2 * width, n_rows * height + 0.8)
    grid = figure.subplots(n_rows, len(weights), squeeze=False)
    for column, (title, per_layer) in enumerate(weights.items()):
        rows = np.vstack([per_layer, per_layer.mean(0)])[:, view.mode_ids]  # [L + 1, k]
        norm = Normalize(rows.min(), rows.max())
        for r, values in enumerate(rows):
            axes = grid[r, column]
            _draw_histories(axes, view)
            lines = _draw_paths(axes, view, values, WEIGHT_COLOURS, norm)
            _world_axes(axes)
            layer = f"layer {r + 1}" if r < len(per_layer) else "mean of layers"
            axes.set_title(f"{title}, {layer}", fontsize=8)
        figure.colorbar(lines, ax=grid[:, column].tolist(), label="weight of the path's mode",
                        shrink=0.8)
    figure.suptitle(f"Fig. 8, MAE, {view.caption} (head-averaged). The motion modes are not "
                    f"model outputs:\neach path is one of the top-{len(view.mode_ids)} predicted "
                    "trajectories, coloured by its mode's weight", fontsize=10)
    return figure


def _neighbor_context_figure(view: SceneView, betas: list[np.ndarray]) -> Figure:
    """Fig. 9: per decoder layer, the slots drawn coloured by beta and ranked in a bar chart."""
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    width, height = view.panel_size()
    figure = _new_figure(width + 1.0, len(betas) * (height + 2.6))
    norm = Normalize(0.0, max(beta.max() for beta in betas))
    colours = colormaps[WEIGHT_COLOURS]
    for layer, (scene_axes, bar_axes) in enumerate(figure.subplots(2 * len(betas), 1)
                                                   .reshape(-1, 2)):
        beta = betas[layer]
        rank = np.argsort(-beta, kind="stable")
        for place, i in enumerate(rank):
            xy = view.slot_histories[i]
            scene_axes.plot(xy[:, 0], xy[:, 1], color=colours(norm(beta[i])), linewidth=2.4,
                            zorder=2 + beta[i])
            scene_axes.scatter(*xy[-1], color=colours(norm(beta[i])), s=20, zorder=3,
                               marker="*" if view.is_target[i] else "o")
            scene_axes.annotate(f"#{place + 1} {view.slot_names[i]}", xy[-1], fontsize=7,
                                xytext=(3, 3), textcoords="offset points")
        _world_axes(scene_axes)
        scene_axes.set_title(f"decoder layer {layer + 1}: agents coloured by beta, ranked "
                             "(star = the target)", fontsize=8)
        bars = bar_axes.bar(range(len(rank)), beta[rank], color=colours(norm(beta[rank])))
        bar_axes.bar_label(bars, fmt="%.3f", fontsize=7)
        bar_axes.set_xticks(range(len(rank)), [view.slot_names[i] for i in rank], fontsize=7,
                            rotation=30, ha="right")
        bar_axes.set_ylabel("beta (eq. 14)")
        bar_axes.set_ylim(0.0, norm.vmax * 1.15)
    figure.suptitle(f"Fig. 9, HID neighbour context: {view.caption} (head-averaged)",
                    fontsize=10)
    return figure


def _cross_attention_figure(view: SceneView, decoder: list[DecoderAttention],
                            row: int) -> Figure:
    """Fig. 10: per decoder layer, rows = kept modes, columns = slots (0 = target when the model
    puts it there), for each cross-attention path, with the gate g of each mode."""
    from matplotlib.colors import Normalize

    n_slots, k = len(view.slots), len(view.mode_ids)
    panels = [("context-enhanced", CROSS_ENHANCED), ("standard", CROSS_STANDARD), ("", GATE)]
    panels = [p for p in panels if getattr(decoder[0], p[1]) is not None]
    ratios = [max(n_slots, 3) if name != GATE else 2 for _, name in panels]
    figure = _new_figure(1.6 + 0.55 * sum(ratios), len(decoder) * (0.9 + 0.24 * k))
    grid = figure.subplots(len(decoder), len(panels), squeeze=False,
                           gridspec_kw={"width_ratios": ratios})
    mode_labels = [f"#{r} mode {m} p={p:.2f}" for r, (m, p) in
                   enumerate(zip(view.mode_ids, view.probabilities))]
    slot_labels = [f"{slot}: {name}" for slot, name in zip(view.slots, view.slot_names)]
    for layer, (maps, row_axes) in enumerate(zip(decoder, grid)):
        cross = {name: getattr(maps, name)[row][:, view.slots] for _, name in panels
                 if name != GATE}
        norm = Normalize(0.0, max(m.max() for m in cross.values()))
        for axes, (title, name) in zip(row_axes, panels):
            axes.set_yticks(range(k), mode_labels if axes is row_axes[0] else [], fontsize=7)
            if name == GATE:
                _draw_gate(axes, maps.gate[row], k)
                continue
            image = axes.imshow(cross[name], aspect="auto", cmap=WEIGHT_COLOURS, norm=norm,
                                interpolation="nearest")
            if k * n_slots <= CELL_LABELS_UP_TO:
                for (r, c), value in np.ndenumerate(cross[name]):
                    axes.text(c, r, f"{value:.2f}", ha="center", va="center", fontsize=6,
                              color="white" if norm(value) < 0.25 or norm(value) > 0.8
                              else "black")
            axes.set_xticks(range(n_slots), slot_labels, fontsize=7, rotation=30, ha="right")
            axes.set_title(f"layer {layer + 1}: {title} cross-attention", fontsize=8)
        figure.colorbar(image, ax=row_axes.tolist(), label="weight", shrink=0.9, pad=0.01)
    figure.suptitle(f"Fig. 10, HID cross-attention: {view.caption} (head-averaged; rows = "
                    "modes by probability, columns = agent slots)", fontsize=10)
    return figure


def _draw_gate(axes: Axes, gate: np.ndarray, k: int) -> None:
    """Per mode, g of eq. (17): 1 favours the standard path, 0 the context-enhanced one."""
    g = gate.mean(axis=-1)  # a vector gate: the mean over its features
    axes.barh(range(k), g, color="0.45", height=0.7)
    axes.set_xlim(0.0, 1.0)
    axes.set_ylim(k - 0.5, -0.5)  # rows aligned with the heatmaps'
    axes.set_title("gate g" + (" (mean of d)" if gate.shape[-1] > 1 else ""), fontsize=8)
    axes.set_xlabel("1 = standard", fontsize=7)
