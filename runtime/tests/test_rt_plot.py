"""`gcf-rt predict --plot`: the view, the mode styles, label placement and the --agent zoom."""
from __future__ import annotations

import numpy as np
import pytest

from gcf_rt.plot import PLOT_MODES, figure_size, mode_styles, place_labels, view_limits

from rt_helpers import invoke_cli

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_view_limits_hold_the_points_with_a_margin_and_a_least_span():
    points = np.array([[10.0, 5.0], [70.0, 6.0]])
    (x0, x1), (y0, y1) = view_limits(points, margin=4.0, min_span=20.0)
    assert (x0, x1) == (6.0, 74.0)
    assert (y0, y1) == pytest.approx((5.5 - 10.0, 5.5 + 10.0))  # 1 m of lane -> 20 m, centred
    (x0, x1), (y0, y1) = view_limits(np.array([[3.0, -2.0]]), margin=1.0, min_span=40.0)
    assert (x1 - x0, y1 - y0) == (40.0, 40.0) and (x0 + x1) / 2 == 3.0 and (y0 + y1) / 2 == -2.0


def test_figure_size_follows_the_view_shape():
    road = figure_size(((0.0, 600.0), (-50.0, 10.0)))
    crossing = figure_size(((0.0, 60.0), (0.0, 60.0)))
    assert road[0] > crossing[0] and road[1] < crossing[1]
    assert crossing == (12.0, 9.0 + 1.0)
    assert 12.0 <= road[0] <= 20.0 and road[1] >= 2.5 + 1.0


def test_mode_styles_grow_with_probability():
    p = np.array([0.5, 0.3, 0.1, 0.05, 0.05, 0.0])
    widths, alphas = mode_styles(p)
    assert np.all(np.diff(widths) <= 0) and np.all(np.diff(alphas) <= 0)
    assert widths[0] > widths[2] > widths[-1] > 0
    assert widths[3] == widths[4] and 0 < alphas[-1] < alphas[0] <= 1
    # Absolute, not per agent: an unsure agent's top mode is thinner than a sure one's.
    assert mode_styles(np.array([0.2]))[0][0] < mode_styles(np.array([0.9]))[0][0]


def _boxes(anchors, sizes, offsets):
    low = anchors + offsets
    return np.concatenate([low, low + sizes], axis=1)


def test_labels_do_not_overlap_even_on_one_crowded_point():
    rng = np.random.default_rng(0)
    anchors = np.vstack([np.zeros((6, 2)), rng.uniform(0, 80, (14, 2))])
    sizes = np.column_stack([rng.uniform(10, 30, 20), np.full(20, 9.0)])
    boxes = _boxes(anchors, sizes, place_labels(anchors, sizes))
    for i in range(len(boxes)):
        for j in range(i):
            a, b = boxes[i], boxes[j]
            assert min(a[2], b[2]) <= max(a[0], b[0]) or min(a[3], b[3]) <= max(a[1], b[1]), (i, j)


def test_a_lone_label_sits_just_up_and_right_of_its_point():
    offsets = place_labels(np.array([[100.0, 50.0]]), np.array([[20.0, 9.0]]), gap=3.0)
    assert offsets.tolist() == [[3.0, 3.0]]


@pytest.fixture
def drawn(predictor, sample_window):
    pytest.importorskip("matplotlib")
    from gcf_rt.plot import draw_step

    prediction = predictor.predict_tracks(sample_window).prediction
    steps, counts = np.unique(prediction.step, return_counts=True)
    step = int(steps[np.argmax(counts)])
    history_s = (predictor.metadata.t_obs - 1) * predictor.metadata.dt
    at_step = prediction.take(prediction.step == step)
    focus = int(at_step.agent[len(at_step) // 2])
    return (at_step, step, focus,
            lambda focus=None: draw_step(sample_window, at_step, step, history_s, focus=focus))


def test_plot_is_true_to_scale_and_zooms_to_the_agent(drawn):
    prediction, step, focus, draw = drawn
    whole, zoomed = draw().axes[0], draw(focus).axes[0]
    assert whole.get_aspect() == zoomed.get_aspect() == 1.0
    own = prediction.agent == focus
    points = prediction.trajectories[own, :PLOT_MODES].reshape(-1, 2)
    (x0, x1), (y0, y1) = zoomed.get_xlim(), zoomed.get_ylim()
    assert np.all((points >= [x0, y0]) & (points <= [x1, y1]))
    # Zoomed in: the whole view's box holds the zoomed one.
    (wx0, wx1), (wy0, wy1) = whole.get_xlim(), whole.get_ylim()
    assert wx0 <= x0 and x1 <= wx1 and (x1 - x0) * (y1 - y0) < (wx1 - wx0) * (wy1 - wy0)
    name = str(prediction.agent_names[focus])
    bold = [t.get_text() for t in zoomed.texts if t.get_fontweight() == "bold"]
    assert bold == [name]


def test_cli_agent_zoom_writes_the_plot(sample_window_csv, predictor, sample_window, tmp_path):
    pytest.importorskip("matplotlib")
    agent = predictor.predict_tracks(sample_window).prediction.agent_ids[0]
    picture = tmp_path / "zoom.png"
    done = invoke_cli("predict", sample_window_csv, "--out", tmp_path / "o.csv",
                      "--plot", picture, "--agent", agent)
    assert done.returncode == 0, done.stderr
    assert picture.read_bytes()[:8] == PNG_SIGNATURE
    assert f"of those predicting {agent!r}" in done.stderr


@pytest.mark.parametrize("args, fragment", [
    (["--agent", "nobody"], "agent 'nobody' is not in"),
    (["--agent", "0", "--no-plot"], "--agent chooses what --plot draws"),
    (["--agent", "0", "--at", "0"], "field 'agent': agent '0' is not predicted then"),
], ids=["unknown", "without-plot", "not-predicted"])
def test_cli_agent_refusals_are_one_line(sample_window_csv, tmp_path, args, fragment):
    pytest.importorskip("matplotlib")
    plot = [] if "--no-plot" in args else ["--plot", tmp_path / "p.png"]
    args = [a for a in args if a != "--no-plot"]
    done = invoke_cli("predict", sample_window_csv, "--out", tmp_path / "o.csv", *plot, *args)
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and fragment in done.stderr
