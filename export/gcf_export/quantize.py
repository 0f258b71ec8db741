"""int8 twins of an fp32 export and their accuracy change.

Two methods (``gcf export --quantize``), both onnxruntime's:
- ``int8``: dynamic quantization, int8 weights and activation scales computed per batch at run
  time, so a scene's output depends slightly on its batch-mates;
- ``int8-static``: QDQ with activation scales calibrated once on validation scenes of the
  checkpoint's own data, so a scene's output is the same whatever its batch-mates.
"""
from __future__ import annotations

import tempfile
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnxruntime.quantization import (CalibrationDataReader, CalibrationMethod, QuantFormat,
                                      QuantType, quantize_dynamic, quantize_static)

from gcf_export.writer import attach_metadata, write_model
from gcf_rt.contract import PROBABILITIES, TRAJECTORIES, ModelMetadata, model_feed
from gcf_rt.scene import NormalizedScenes
from gcf_train.inference import INFERENCE_BATCH
from gcf_train.metrics import MinADE, MinFDE, results, update_all

DYNAMIC, STATIC = "int8", "int8-static"
METHODS = (DYNAMIC, STATIC)
# Scenes per calibration batch: the calibrator keeps every batch's activations in memory.
CALIBRATION_BATCH = 64


def int8_path(fp32_path: Path) -> Path:
    """The int8 twin of a model, whichever the method: the metadata's ``precision`` tells."""
    return fp32_path.with_name(f"{fp32_path.stem}.int8.onnx")


# Layers kept in fp32: the input embeddings and the output heads map metres and scores directly,
# and int8 there cost the shipped synth model +2.8 % validation minFDE (+0.3 % without them).
KEEP_FP32 = ("mode_embedding", "neighbor_embedding", "classifier", "regressor")


def fp32_nodes(proto: onnx.ModelProto) -> list[str]:
    """MatMul/Gemm nodes to leave unquantized: those of `KEEP_FP32`, and products of two
    activations (attention scores and weighted values), whose dynamic scales are per batch."""
    constants = {i.name for i in proto.graph.initializer} | {
        o for n in proto.graph.node if n.op_type == "Constant" for o in n.output}
    return [n.name for n in proto.graph.node if n.op_type in ("MatMul", "Gemm") and (
        any(f"/{layer}/" in n.name for layer in KEEP_FP32) or n.input[1] not in constants)]


def quantize_dynamic_twin(unfused: onnx.ModelProto, fp32_path: Path,
                          metadata: ModelMetadata) -> Path:
    """Dynamic int8 weights (per channel) for the weight MatMuls, written beside the fp32 file.

    ``unfused`` is the graph with its Linears as MatMul + Add: onnxruntime's dynamic quantizer
    handles MatMul but not Gemm.
    """
    with tempfile.TemporaryDirectory() as tmp:
        source, raw = Path(tmp) / "fp32.onnx", Path(tmp) / "int8.onnx"
        onnx.save_model(unfused, str(source))
        quantize_dynamic(str(source), str(raw), weight_type=QuantType.QInt8,
                         op_types_to_quantize=["MatMul"], per_channel=True,
                         nodes_to_exclude=fp32_nodes(unfused))
        return _write_twin(raw, metadata, DYNAMIC, int8_path(fp32_path))


class _Scenes(CalibrationDataReader):
    """Calibration feeds: the scenes in batches of `CALIBRATION_BATCH`."""

    def __init__(self, scenes: NormalizedScenes) -> None:
        feed = model_feed(scenes)
        rows = len(scenes.target_obs)
        self._batches: Iterator[dict[str, np.ndarray]] = iter(
            [{k: v[i:i + CALIBRATION_BATCH] for k, v in feed.items()}
             for i in range(0, rows, CALIBRATION_BATCH)])

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self._batches, None)


def quantize_static_twin(fp32_path: Path, metadata: ModelMetadata,
                         calibration: NormalizedScenes) -> Path:
    """QDQ int8 (uint8 activations, per-channel int8 weights) for the weight MatMul/Gemm layers,
    activation ranges calibrated on ``calibration``; written beside the fp32 file.

    The ranges are the 99.999th percentiles: min/max ranges cost the shipped synth model +0.9 %
    validation minFDE, percentiles +0.1 %.
    """
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "int8.onnx"
        quantize_static(str(fp32_path), str(raw), _Scenes(calibration),
                        quant_format=QuantFormat.QDQ, op_types_to_quantize=["MatMul", "Gemm"],
                        per_channel=True, activation_type=QuantType.QUInt8,
                        weight_type=QuantType.QInt8, calibrate_method=CalibrationMethod.Percentile,
                        nodes_to_exclude=fp32_nodes(onnx.load(str(fp32_path))))
        return _write_twin(raw, metadata, STATIC, int8_path(fp32_path))


def _write_twin(raw: Path, metadata: ModelMetadata, method: str, out: Path) -> Path:
    proto = onnx.load(str(raw))
    attach_metadata(proto, replace(metadata, precision=method))
    write_model(proto, out)
    return out


def accuracy(path: Path, val: NormalizedScenes) -> dict[str, float]:
    """minADE/minFDE of an ONNX file on validation scenes (target frame = metres), run in batches
    of `INFERENCE_BATCH` so that the session's arena stays that batch's size."""
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    metrics = {"minADE": MinADE(), "minFDE": MinFDE()}
    feed = model_feed(val)
    for lo in range(0, len(val.target_obs), INFERENCE_BATCH):
        batch = {name: array[lo:lo + INFERENCE_BATCH] for name, array in feed.items()}
        traj, prob = session.run([TRAJECTORIES, PROBABILITIES], batch)
        update_all(metrics, traj, prob, val.target_future[lo:lo + INFERENCE_BATCH])
    return results(metrics)


def compare(fp32: Path, int8: Path, val: NormalizedScenes) -> dict[str, float]:
    a, b = accuracy(fp32, val), accuracy(int8, val)
    return {"fp32_minADE": a["minADE"], "fp32_minFDE": a["minFDE"], "int8_minADE": b["minADE"],
            "int8_minFDE": b["minFDE"],
            "minFDE_change": (b["minFDE"] - a["minFDE"]) / a["minFDE"],
            "fp32_bytes": fp32.stat().st_size, "int8_bytes": int8.stat().st_size,
            "scenes": int(np.asarray(val.target_obs).shape[0])}
