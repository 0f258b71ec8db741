"""int8 twin of an fp32 export (onnxruntime dynamic quantization) and its accuracy change."""
from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnxruntime.quantization import QuantType, quantize_dynamic

from gcf_export.writer import attach_metadata, write_model
from gcf_rt.contract import PROBABILITIES, TRAJECTORIES, ModelMetadata, model_feed
from gcf_rt.scene import NormalizedScenes
from gcf_train.metrics import MinADE, MinFDE, compute_all


def int8_path(fp32_path: Path) -> Path:
    return fp32_path.with_name(fp32_path.stem + ".int8.onnx")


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


def quantize(fp32_path: Path, metadata: ModelMetadata) -> Path:
    """Dynamic int8 weights (per channel) for the weight MatMul/Gemm layers; written beside the
    fp32 file with its metadata."""
    out = int8_path(fp32_path)
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "int8.onnx"
        quantize_dynamic(str(fp32_path), str(raw), weight_type=QuantType.QInt8,
                         op_types_to_quantize=["MatMul", "Gemm"], per_channel=True,
                         nodes_to_exclude=fp32_nodes(onnx.load(str(fp32_path))))
        proto = onnx.load(str(raw))
    attach_metadata(proto, replace(metadata, precision="int8"))
    write_model(proto, out)
    return out


def accuracy(path: Path, val: NormalizedScenes) -> dict[str, float]:
    """minADE/minFDE of an ONNX file on validation scenes (target frame = metres)."""
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    traj, prob = session.run([TRAJECTORIES, PROBABILITIES], model_feed(val))
    return compute_all({"minADE": MinADE(), "minFDE": MinFDE()}, traj, prob, val.target_future)


def compare(fp32: Path, int8: Path, val: NormalizedScenes) -> dict[str, float]:
    a, b = accuracy(fp32, val), accuracy(int8, val)
    return {"fp32_minADE": a["minADE"], "fp32_minFDE": a["minFDE"], "int8_minADE": b["minADE"],
            "int8_minFDE": b["minFDE"],
            "minFDE_change": (b["minFDE"] - a["minFDE"]) / a["minFDE"],
            "fp32_bytes": fp32.stat().st_size, "int8_bytes": int8.stat().st_size,
            "scenes": int(np.asarray(val.target_obs).shape[0])}
