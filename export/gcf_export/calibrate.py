"""The export's temperature: fitted on validation scenes, reported before and after, drawn.

`gcf export` fits T (``gcf_train.calibration``) on the scenes that verify the export, sets it on
the model before tracing (so the graph's probabilities carry it) and writes this report beside
the ONNX file as ``<name>.calibration.json``; `gcf calibration` draws its reliability diagram.
The numbers are in-sample for the one fitted parameter.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from gcf_rt.atomic import AtomicFile
from gcf_rt.plot import check_plot_path, save_figure
from gcf_rt.scene import NormalizedScenes
from gcf_train.calibration import fit_temperature, scores_from_probabilities
from gcf_train.inference import predict_normalized
from gcf_train.metrics import calibration_metrics, compute_all
from gcf_train.metrics.calibration import closest_mode
from gcf_train.model import GContextFormer


@dataclass
class CalibrationReport:
    temperature: float
    fitted: bool  # False: --no-calibrate, or a temperature given rather than fitted
    scenes: int
    before: dict[str, float]  # at T = 1: the raw scores' softmax
    after: dict[str, float]  # at `temperature`
    # Per ECE bin: scene count, mean top-mode probability, accuracy, before and after.
    reliability: dict[str, dict[str, list[float]]]

    def lines(self) -> list[str]:
        how = "fitted" if self.fitted else "given"
        head = f"temperature {self.temperature:.4f} ({how}, {self.scenes} validation scenes):"
        return [head] + [f"  {name:13s} {self.before[name]:.4f} -> {self.after[name]:.4f}"
                         for name in self.before]

    def write(self, model_path: Path) -> Path:
        """``<model>.calibration.json`` beside the model; returns its path."""
        path = Path(model_path).with_suffix(".calibration.json")
        with AtomicFile(path) as stream:
            stream.write(json.dumps(asdict(self), indent=2, allow_nan=False) + "\n")
        return path


def calibrate_model(model: GContextFormer, val: NormalizedScenes, top_k: int,
              temperature: float | None = None) -> CalibrationReport:
    """Fit T on ``val`` (or take ``temperature``), set it on ``model`` and report the metrics of
    the top-k probabilities the model outputs before (T = 1) and after."""
    model.set_temperature(1.0)
    trajectories, probabilities, _ = predict_normalized(model, val, top_k)
    scores = scores_from_probabilities(probabilities)
    fitted = temperature is None
    if fitted:
        temperature = fit_temperature(scores, closest_mode(trajectories, val.target_future))
    model.set_temperature(temperature)
    tempered = predict_normalized(model, val, top_k)[1]  # what the graph will output
    tables, metrics = {}, {}
    for when, p in (("before", probabilities), ("after", tempered)):
        scored = calibration_metrics()
        metrics[when] = compute_all(scored, trajectories, p, val.target_future)
        count, confidence, accuracy = scored["ECE"].table()
        tables[when] = {"count": count.tolist(), "confidence": _nan_to_none(confidence),
                        "accuracy": _nan_to_none(accuracy)}
    return CalibrationReport(float(temperature), fitted, len(val.target_obs), metrics["before"],
                             metrics["after"], tables)


def _nan_to_none(values: np.ndarray) -> list:
    """JSON has no NaN: an empty bin's mean is null."""
    return [None if np.isnan(v) else float(v) for v in values]


def plot_reliability(report: CalibrationReport, out: Path) -> None:
    """A reliability diagram of the top mode: accuracy against mean probability per bin, before
    and after the temperature, with the diagonal of perfect calibration."""
    check_plot_path(out)
    from matplotlib.figure import Figure  # optional (the `plot` extra); no pyplot global state

    figure = Figure(figsize=(4.5, 4.5), dpi=120)
    axes = figure.add_subplot()
    axes.plot([0, 1], [0, 1], color="0.6", linewidth=1.0, linestyle="--")
    for when, label in (("before", "T = 1"), ("after", f"T = {report.temperature:.3g}")):
        table = report.reliability[when]
        kept = [i for i, n in enumerate(table["count"]) if n]
        axes.plot([table["confidence"][i] for i in kept], [table["accuracy"][i] for i in kept],
                  marker="o", label=f"{label}: ECE {getattr(report, when)['ECE']:.3f}")
    axes.set(xlim=(0, 1), ylim=(0, 1), xlabel="top-mode probability",
             ylabel="share where the top mode is the closest",
             title=f"Reliability, {report.scenes} validation scenes")
    axes.legend(loc="upper left")
    save_figure(figure, out, bbox_inches="tight")
