"""Temperature calibration: the fit, the metrics, and the same T in torch, ONNX and C++."""
from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

import gcf_rt.cli
from gcf_export.export import export
from gcf_rt.errors import GcfError
from gcf_rt.predictor import Predictor
from gcf_rt.scene import normalize
from gcf_rt.session import read_metadata
from gcf_train.calibration import (fit_temperature, nll, scores_from_probabilities,
                                   tempered_probabilities)
from gcf_train.checkpoint import load_checkpoint
from gcf_cli import app
from gcf_train.data.sources import load_split
from gcf_train.inference import predict_normalized
from gcf_train.metrics import ClosestModeNLL, TopModeECE
from gcf_train.metrics.calibration import closest_mode

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "runtime" / "src" / "gcf_rt" / "data" / "sample_tracks.csv"
GCF_PREDICT = Path(os.environ.get("GCF_PREDICT", REPO / "cpp" / "build" / "tools" / "gcf_predict"))
runner = CliRunner()


def test_fit_recovers_the_temperature_of_labels_drawn_at_it():
    """Labels drawn from softmax(z) but scored with 2 z: the NLL is least at T = 2."""
    rng = np.random.default_rng(0)
    z = rng.normal(0, 1.5, size=(20000, 6))
    p = tempered_probabilities(z, 1.0)
    target = (p.cumsum(-1) > rng.random((len(z), 1))).argmax(-1)
    t = fit_temperature(2 * z, target)
    assert t == pytest.approx(2.0, rel=0.03)
    assert nll(2 * z, target, t) < min(nll(2 * z, target, 1.0), nll(2 * z, target, 3.0))
    # Scores recovered from T = 1 probabilities give the same fit (softmax is shift-invariant).
    same = fit_temperature(scores_from_probabilities(tempered_probabilities(2 * z, 1.0)), target)
    assert same == pytest.approx(t, rel=1e-6)


def test_fit_needs_scenes():
    with pytest.raises(GcfError, match="no validation scenes"):
        fit_temperature(np.zeros((0, 3)), np.zeros(0, int))


# Two scenes, three modes, two steps; the truth is at the origin.
PRED = np.array([[[[0, 0], [1, 0]], [[5, 0], [1, 0]], [[0, 0], [3, 0]]],    # FDE tie 0/1: ADE picks 0
                 [[[0, 0], [4, 0]], [[0, 0], [2, 0]], [[0, 0], [1, 0]]]], float)  # mode 2
TRUTH = np.zeros((2, 2, 2))


def test_closest_mode_is_the_smallest_fde_then_ade():
    assert closest_mode(PRED, TRUTH).tolist() == [0, 2]


def test_nll_and_ece_by_hand():
    prob = np.array([[0.7, 0.2, 0.1], [0.5, 0.1, 0.4]])
    nll_metric = ClosestModeNLL()
    nll_metric.update(PRED, prob, TRUTH)
    assert nll_metric.compute() == pytest.approx(-(math.log(0.7) + math.log(0.4)) / 2)
    ece = TopModeECE(bins=10)
    ece.update(PRED, prob, TRUTH)  # scene 0: p 0.7, right; scene 1: p 0.5, wrong (mode 0 != 2)
    more = np.array([[0.72, 0.18, 0.1]])  # p 0.72 in the same bin as 0.7, right
    ece.update(PRED[:1], more, TRUTH[:1])
    # Bins (0.4, 0.5]: {0.5 wrong} gap 0.5; (0.6, 0.7]: {0.7} gap 0.3; (0.7, 0.8]: {0.72} 0.28.
    assert ece.compute() == pytest.approx((0.5 + 0.3 + 0.28) / 3)
    count, confidence, accuracy = ece.table()
    assert count.tolist() == [0, 0, 0, 0, 1, 0, 1, 1, 0, 0]
    assert accuracy[4] == 0.0 and confidence[6] == pytest.approx(0.7) and np.isnan(accuracy[0])


@pytest.fixture(scope="module")
def tempered(smoke_run, tmp_path_factory):
    """The smoke model exported calibrated (its fitted T is far from 1) and uncalibrated."""
    folder = tmp_path_factory.mktemp("tempered")
    ckpt = smoke_run / "best.pt"
    calibrated = export(load_checkpoint(ckpt), folder / "t.onnx", top_k=5)
    raw = export(load_checkpoint(ckpt), folder / "raw.onnx", top_k=5, calibrate=False)
    return ckpt, calibrated, raw


def test_export_fits_stores_and_reports_the_temperature(tempered):
    _, calibrated, raw = tempered
    t = calibrated.calibration.temperature
    assert abs(math.log(t)) > 0.1 and calibrated.report.ok, calibrated.report.lines()
    assert read_metadata(str(calibrated.path)).temperature == t
    assert read_metadata(str(raw.path)).temperature == 1.0 and not raw.calibration.fitted
    report = json.loads(calibrated.calibration_path.read_text())
    assert report["temperature"] == t and report["fitted"]
    assert set(report["before"]) == set(report["after"]) == {"NLL", "ECE", "brier-minFDE"}
    assert report["after"]["NLL"] <= report["before"]["NLL"]  # what the fit minimises
    assert raw.calibration.after == raw.calibration.before


def test_torch_and_onnx_apply_the_same_temperature(tempered):
    ckpt, calibrated, raw = tempered
    t = calibrated.calibration.temperature
    checkpoint = load_checkpoint(ckpt)
    model = checkpoint.model
    scenes = load_split(checkpoint.config.data, checkpoint.spec, "val").take(np.arange(64))
    val = normalize(scenes)
    raw_prob = predict_normalized(model, val, 5)[1]
    model.set_temperature(t)
    torch_prob = predict_normalized(model, val, 5)[1]
    onnx_prob = Predictor(calibrated.path).predict(scenes).probabilities  # world-frame scenes
    np.testing.assert_allclose(onnx_prob, torch_prob, atol=1e-5)
    expected = tempered_probabilities(scores_from_probabilities(raw_prob), t)
    np.testing.assert_allclose(torch_prob, expected, atol=1e-5)
    assert not np.allclose(torch_prob, raw_prob, atol=1e-3)


@pytest.mark.skipif(not GCF_PREDICT.is_file(), reason=f"no C++ CLI at {GCF_PREDICT}")
def test_cpp_applies_the_temperature_as_python_does(tempered, tmp_path):
    _, calibrated, raw = tempered
    outs = {}
    for name, model in (("t", calibrated.path), ("raw", raw.path)):
        py, cpp = tmp_path / f"{name}.py.csv", tmp_path / f"{name}.cpp.csv"
        done = runner.invoke(gcf_rt.cli.app, ["predict", str(SAMPLE), "--model", str(model),
                                              "--out", str(py)])
        assert done.exit_code == 0, done.output
        subprocess.run([str(GCF_PREDICT), str(SAMPLE), "--model", str(model), "--out", str(cpp)],
                       check=True, capture_output=True, timeout=300)
        assert py.read_bytes() == cpp.read_bytes()
        outs[name] = py.read_text()
    assert outs["t"] != outs["raw"]


def test_eval_takes_a_temperature_and_calibration_draws(tempered, tmp_path):
    ckpt, calibrated, _ = tempered
    scores = {}
    for t in ("1.0", str(calibrated.calibration.temperature)):
        out = tmp_path / f"eval{t}.json"
        done = runner.invoke(app, ["eval", "--ckpt", str(ckpt), "--split", "val",
                                   "--temperature", t, "--json", str(out)])
        assert done.exit_code == 0, done.output
        scores[t] = json.loads(out.read_text())["gcf"]
    before, after = scores.values()
    assert before["minFDE"] == after["minFDE"] and before["brier-minFDE"] != after["brier-minFDE"]
    assert runner.invoke(app, ["eval", "--ckpt", str(ckpt), "--temperature", "0"]).exit_code == 2
    figure = tmp_path / "reliability.png"
    done = runner.invoke(app, ["calibration", "--ckpt", str(ckpt), "--onnx",
                               str(calibrated.path), "--out", str(figure)])
    assert done.exit_code == 0, done.output
    assert figure.stat().st_size > 0 and "(given, " in done.output


def test_set_temperature_refuses_non_positive_values(smoke_run):
    model = load_checkpoint(smoke_run / "best.pt").model
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(GcfError, match="must be a positive number"):
            model.set_temperature(bad)
    assert float(model.temperature) == 1.0 and "temperature" not in model.state_dict()
    assert torch.equal(model.temperature, torch.ones(()))
