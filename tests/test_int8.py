"""int8 twins: the default answers the same whatever a scene's batch-mates, the dynamic one is
reported as not doing so, and the export's checks against fp32 are computed as they say."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import onnx
import pytest
from typer.testing import CliRunner

from gcf_cli import app
from gcf_export import quantize as int8
from gcf_export.export import export, validation_scenes
from gcf_export.fuse import optimized_graph, weighted_sums_as_matmuls
from gcf_export.verify import session
from gcf_rt.contract import TRAJECTORIES, model_feed
from gcf_rt.errors import GcfError
from gcf_rt.session import read_metadata
from gcf_train.checkpoint import load_checkpoint

# Linears the exclusion list names in the smoke model's graph: they must stay fp32.
KEPT = ("/mode_embedding/Gemm", "/neighbor_embedding/Gemm", "/classifier/Gemm", "/regressor/Gemm",
        "/encoder.0/value/Gemm", "/encoder.0/out/Gemm", "/encoder.1/out/Gemm")
QUANTIZED = ("/encoder.1/ffn/net/net.0/Gemm", "/decoder.0/gate/Gemm")


def _export(smoke_run, tmp_path_factory, quantize: str):
    out = tmp_path_factory.mktemp(quantize) / "model.onnx"
    return export(load_checkpoint(smoke_run / "best.pt"), out, top_k=5, quantize=quantize)


@pytest.fixture(scope="module")
def static(smoke_run, tmp_path_factory):
    """The twin of the first exclusion level, whatever its agreement: the tests name its layers."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(int8, "AGREEMENT_TARGET", 0.0)
        patch.setattr(int8, "MAX_MINFDE_LOSS", float("inf"))
        return _export(smoke_run, tmp_path_factory, "int8")


@pytest.fixture(scope="module")
def dynamic(smoke_run, tmp_path_factory):
    return _export(smoke_run, tmp_path_factory, "int8-dynamic")


@pytest.fixture(scope="module")
def val(smoke_run, static):
    return validation_scenes(load_checkpoint(smoke_run / "best.pt"), static.metadata.n_max)[0]


def _alone_and_together(path, val) -> tuple[np.ndarray, np.ndarray]:
    """Trajectories of 64 scenes run as one batch, and each run alone."""
    model = session(path)
    feed = {k: v[:64] for k, v in model_feed(val).items()}
    together = model.run([TRAJECTORIES], feed)[0]
    alone = np.concatenate([model.run([TRAJECTORIES], {k: v[i:i + 1] for k, v in feed.items()})[0]
                            for i in range(64)])
    return alone, together


def test_default_int8_is_static_and_independent_of_batch_mates(static, val):
    assert static.int8_accuracy.method == int8.STATIC
    assert read_metadata(str(static.int8_path)).precision == "int8-static"
    alone, together = _alone_and_together(static.int8_path, val)
    np.testing.assert_allclose(alone, together, rtol=0, atol=1e-5)  # one int8 rounding: 1e-4 m
    report = static.int8_accuracy
    assert report.int8_batch.ok and report.fp32_batch.ok and report.problem is None
    assert report.int8_batch.max_traj_diff == pytest.approx(np.abs(alone - together).max(),
                                                            abs=1e-6)


def test_dynamic_int8_is_reported_as_depending_on_batch_mates(dynamic, val):
    ops = {n.op_type for n in onnx.load(str(dynamic.int8_path)).graph.node}
    assert {"MatMulInteger", "DynamicQuantizeLinear"} <= ops
    assert read_metadata(str(dynamic.int8_path)).precision == "int8"
    alone, together = _alone_and_together(dynamic.int8_path, val)
    report = dynamic.int8_accuracy
    assert report.int8_batch.max_traj_diff == pytest.approx(np.abs(alone - together).max())
    assert report.int8_batch.moved > 0 and not report.int8_batch.ok
    assert report.problem is None  # excused: the method says so
    warning = next(line for line in report.lines() if "int8 scene alone" in line)
    assert warning.startswith("WARN") and "depends on its batch-mates" in warning


def test_cli_fails_a_batch_dependent_twin_unless_it_is_dynamic(dynamic, smoke_run, monkeypatch):
    import gcf_export.export as module

    args = ["export", "--ckpt", str(smoke_run / "best.pt"), "--out", str(dynamic.path)]
    monkeypatch.setattr(module, "export", lambda *a, **k: dynamic)
    warned = CliRunner().invoke(app, args)
    assert warned.exit_code == 0 and "WARN int8 scene alone" in warned.output, warned.output
    as_static = replace(dynamic, int8_accuracy=replace(dynamic.int8_accuracy, method=int8.STATIC))
    monkeypatch.setattr(module, "export", lambda *a, **k: as_static)
    failed = CliRunner().invoke(app, args)
    assert failed.exit_code == 2
    assert "int8 verification failed: the int8 twin's prediction of a scene changes with its " \
           "batch-mates" in failed.output and "Traceback" not in failed.output


def test_top_mode_agreement_and_minfde_change_match_the_outputs(static, val):
    feed = model_feed(val)
    traj = {}
    for name, path in (("fp32", static.path), ("int8", static.int8_path)):
        model = session(path)
        traj[name] = np.concatenate([model.run([TRAJECTORIES], {k: v[i:i + 100] for k, v in
                                                                feed.items()})[0]
                                     for i in range(0, len(val.target_obs), 100)])
    distance = np.hypot(*(traj["int8"][:, 0, -1] - traj["fp32"][:, 0, -1]).T)
    min_fde = {name: np.hypot(*np.moveaxis(t[:, :, -1] - val.target_future[:, None, -1], -1, 0))
               .min(1).mean() for name, t in traj.items()}
    report = static.int8_accuracy
    assert 0.0 < report.within < 1.0  # the tiny model's twin disagrees on some scenes
    assert report.within == pytest.approx(np.mean(distance <= 0.5), abs=2 / len(distance))
    assert report.p95 == pytest.approx(np.percentile(distance, 95), rel=1e-3, abs=1e-4)
    assert report.p99 == pytest.approx(np.percentile(distance, 99), rel=1e-3, abs=1e-4)
    assert report.minfde_change == pytest.approx(min_fde["int8"] / min_fde["fp32"] - 1, abs=1e-5)
    lines = "\n".join(report.lines())
    assert f"{report.within:.1%} of scenes end within 0.5 m" in lines
    assert f"p95 {report.p95:.2f} m" in lines and f"({report.minfde_change:+.2%})" in lines


def test_excluded_layers_stay_fp32_and_the_others_run_int8(static):
    proto = onnx.load(str(static.int8_path))
    produced_by = {o: n.op_type for n in proto.graph.node for o in n.output}
    nodes = {n.name: n for n in proto.graph.node}
    for name in KEPT:
        assert nodes[name].op_type == "Gemm"
        assert not any(produced_by.get(i) == "DequantizeLinear" for i in nodes[name].input), name
    for name in QUANTIZED:
        assert all(produced_by.get(i) == "DequantizeLinear" for i in nodes[name].input[:2]), name
    run = {n.name: n.op_type for n in optimized_graph(static.int8_path).graph.node}
    assert all(run[name] in ("Gemm", "FusedGemm") for name in KEPT), run
    assert all(run[name] == "QGemm" for name in QUANTIZED), run


def test_the_first_exclusion_level_that_meets_the_target_is_kept(static):
    (kept,) = static.int8_accuracy.tries
    assert kept.level == next(iter(int8.KEEP_LEVELS)) and kept.agreement.meets
    assert kept.agreement.within == pytest.approx(static.int8_accuracy.within)
    assert kept.agreement.minfde_change == pytest.approx(static.int8_accuracy.minfde_change)
    line = next(x for x in static.int8_accuracy.lines() if "layers kept in fp32" in x)
    assert line.startswith("ok   int8 layers kept in fp32: level 'analysis'"), line


def test_a_twin_that_misses_the_target_keeps_the_encoder_in_fp32(smoke_run, tmp_path_factory,
                                                                  monkeypatch):
    monkeypatch.setattr(int8, "AGREEMENT_TARGET", 1.01)  # no level reaches it: the last is kept
    result = _export(smoke_run, tmp_path_factory, "int8")
    report = result.int8_accuracy
    assert [t.level for t in report.tries] == list(int8.KEEP_LEVELS) == ["analysis", "encoder"]
    assert report.tries[-1].agreement.within == pytest.approx(report.within)
    proto = onnx.load(str(result.int8_path))
    produced_by = {o: n.op_type for n in proto.graph.node for o in n.output}
    dequantized = {n.name for n in proto.graph.node
                   if any(produced_by.get(i) == "DequantizeLinear" for i in n.input)}
    encoder = [n.name for n in proto.graph.node if n.op_type in ("Gemm", "MatMul")
               and n.name.startswith("/encoder.")]
    assert encoder and not dequantized & set(encoder)
    assert {"/decoder.0/gate/Gemm", "/decoder.0/ffn/net/net.0/Gemm"} <= dequantized
    line = next(x for x in report.lines() if "layers kept in fp32" in x)
    assert line.startswith("WARN int8 layers kept in fp32: level 'encoder'"), line
    assert f"'analysis' gave {report.tries[0].agreement.within:.1%} within 0.5 m" in line


def test_weighted_sums_become_matmuls_of_the_same_value(static, val, tmp_path):
    proto = onnx.load(str(static.path))
    assert weighted_sums_as_matmuls(proto) == 3  # the encoder layers' and the decoder's
    assert weighted_sums_as_matmuls(proto) == 0  # none of that form is left
    ops = {n.name: n.op_type for n in proto.graph.node}
    assert all(ops[f"/{layer}/ReduceSum_1/MatMul"] == "MatMul"
               for layer in ("encoder.0", "encoder.1", "decoder.0"))
    rewritten = tmp_path / "rewritten.onnx"
    onnx.save(proto, str(rewritten))
    np.testing.assert_allclose(_alone_and_together(rewritten, val)[1],
                               _alone_and_together(static.path, val)[1], rtol=0, atol=1e-5)
    alone, together = _alone_and_together(rewritten, val)
    np.testing.assert_allclose(alone, together, rtol=0, atol=1e-6)  # fp32's 1e-5 m noise gone


def test_speedup_of_a_file_over_itself_is_one(static, val):
    model = session(static.path)
    for batch, ratio in int8.speedups(model, model, val).items():
        assert 0.5 < ratio < 2.0, (batch, ratio)
    assert set(static.int8_accuracy.speedup) == {1, 64}


def test_quantize_values():
    assert int8.method_of("int8-static") == int8.method_of("int8") == int8.STATIC
    with pytest.raises(GcfError, match="use one of int8, int8-dynamic, int8-static"):
        int8.method_of("int4")
