"""Every cost switch of issue "edge cost" is a config key whose model exports and runs the same in
torch, the Python runtime and (where it is built) the C++ runtime: width, heads, FFN expansion,
encoder and decoder layers, K, the MAE form and mode pre-selection."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from gcf_export.export import write_exports
from gcf_export.writer import DEFAULT_OPSET
from gcf_rt.contract import ModelMetadata
from gcf_rt.predictor import Predictor
from gcf_rt.scene import normalize
from gcf_rt.spec import SceneSpec
from gcf_train.config import load_config
from gcf_train.inference import predict_normalized
from gcf_train.model import GContextFormer

ROOT = Path(__file__).resolve().parents[1]
GCF_PREDICT = ROOT / "cpp" / "build" / "tools" / "gcf_predict"
SAMPLE = ROOT / "runtime" / "src" / "gcf_rt" / "data" / "sample_tracks.csv"
SPEC = SceneSpec(n_max=8)
SWITCHES = {"d_model": ["model.d_model=24", "model.heads=2"],
            "heads": ["model.heads=8"],
            "ffn_mult": ["model.ffn_mult=1"],
            "encoder_layers": ["model.encoder_layers=1"],
            "decoder_layers": ["model.decoder_layers=2"],
            "k_modes": ["model.k_modes=12", "model.top_k=6"],
            "mae_literal": ['model.mae_attention="literal"'],
            "preselect": ["model.preselect=10"],
            "preselect_base": ["model.preselect=10", "model.encoder=\"standard\""]}


def exported(tmp_path: Path, overrides: list[str], with_attention: bool = False
             ) -> tuple[GContextFormer, Path]:
    base = ["model.d_model=32", "model.k_modes=16", "model.top_k=6", "model.dropout=0.0"]
    config = load_config(None, base + overrides)
    torch.manual_seed(0)
    model = GContextFormer(config.model, SPEC,
                           torch.randn(config.model.k_modes, SPEC.t_pred, 2) * 3).eval()
    metadata = ModelMetadata.for_spec(
        SPEC, k_modes=config.model.k_modes, top_k=config.model.top_k,
        variant=config.model.variant, data="switch-test", agent_type="vehicle", license="MIT",
        package_version="test", checkpoint_sha256="untrained", with_attention=with_attention)
    path = tmp_path / "model.onnx"
    write_exports(model, metadata, path, DEFAULT_OPSET)
    return model, path


@pytest.mark.parametrize("switch", sorted(SWITCHES))
def test_each_cost_switch_exports_and_runs_as_in_torch(switch, tmp_path):
    model, path = exported(tmp_path, SWITCHES[switch])
    rng = np.random.default_rng(0)
    history = np.cumsum(rng.normal(0.5, 0.2, (5, SPEC.t_obs, 2)), axis=1)
    predictor = Predictor(path, threads=1)
    scenes = predictor.scenes_from_arrays(history)
    normalized = normalize(scenes)
    ours = predictor.predict(scenes)
    trajectories, probabilities, modes = predict_normalized(model, normalized,
                                                            predictor.metadata.top_k)
    np.testing.assert_array_equal(ours.mode_indices, modes)
    np.testing.assert_allclose(ours.probabilities, probabilities, atol=1e-5)
    world = normalized.frame.inverse(trajectories)
    np.testing.assert_allclose(ours.trajectories, world, atol=1e-4)


def test_a_preselecting_export_runs_in_the_cpp_runtime_as_in_python(tmp_path):
    """The C++ runtime runs whatever graph the export holds: pre-selection's TopK, Gather and
    ScatterAdd included (gcf_predict against gcf-rt predict on the sample)."""
    if not GCF_PREDICT.is_file():
        pytest.skip(f"{GCF_PREDICT} is not built (make test-cpp builds it)")
    _, path = exported(tmp_path, SWITCHES["preselect"])
    cpp, py = tmp_path / "cpp.csv", tmp_path / "py.csv"
    subprocess.run([str(GCF_PREDICT), str(SAMPLE), "--model", str(path), "--out", str(cpp)],
                   check=True, capture_output=True)
    subprocess.run([sys.executable, "-m", "gcf_rt.cli", "predict", str(SAMPLE), "--model",
                    str(path), "--out", str(py)], check=True, capture_output=True)
    want, got = (list(csv.reader(f.open())) for f in (py, cpp))
    assert len(want) == len(got) > 100 and want[0] == got[0]
    numbers = [(float(a), float(b)) for w, g in zip(want[1:], got[1:])
               for a, b in zip(w[1:], g[1:])]
    assert max(abs(a - b) for a, b in numbers) < 1e-3


def test_a_preselecting_attention_export_explains_over_all_modes(tmp_path):
    """`gcf-rt explain` reads encoder maps by mode id over all K; with pre-selection the maps
    hold the M kept modes' weights there and zero for the rest."""
    model, path = exported(tmp_path, SWITCHES["preselect"], with_attention=True)
    k, kept = model.config.k_modes, model.kept_modes
    history = np.cumsum(np.random.default_rng(0).normal(0.5, 0.2, (5, SPEC.t_obs, 2)), axis=1)
    explainer = Predictor(path, threads=1)
    explanation = explainer.explain(explainer.scenes_from_arrays(history))
    for layer in explanation.encoder:
        assert layer.alpha.shape == (5, model.config.heads, k)
        assert layer.context_attention.shape == (5, model.config.heads, k, k)
        seen = (layer.alpha != 0).any(axis=1)  # [B, K]: the modes the encoder saw
        assert (seen.sum(axis=1) == kept).all()
        assert set(explanation.prediction.mode_indices.ravel()) <= set(np.flatnonzero(seen.any(0)))
        np.testing.assert_allclose(layer.alpha.sum(-1), 1.0, atol=1e-5)
