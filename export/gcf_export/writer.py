"""Trace to ONNX, embed the metadata, check the graph and write it atomically."""
from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import onnx
import torch

from gcf_export.graph import InferenceGraph, example_inputs
from gcf_rt.atomic import atomic_path
from gcf_rt.contract import INPUT_NAMES, OUTPUT_NAMES, ModelMetadata
from gcf_rt.errors import GcfError

DEFAULT_OPSET = 18


def trace_to_onnx(graph: InferenceGraph, opset: int) -> onnx.ModelProto:
    """Trace with a dynamic batch axis; the motion modes and weights become constants."""
    outputs = list(OUTPUT_NAMES) + graph.attention_names()
    dynamic = {name: {0: "batch"} for name in list(INPUT_NAMES) + outputs}
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tracer warnings about python values are expected
        path = Path(tmp) / "graph.onnx"
        torch.onnx.export(graph, example_inputs(graph.model), str(path),
                          input_names=list(INPUT_NAMES), output_names=outputs,
                          dynamic_axes=dynamic, opset_version=opset, do_constant_folding=True,
                          dynamo=False)
        return onnx.load(str(path), load_external_data=True)


def attach_metadata(proto: onnx.ModelProto, metadata: ModelMetadata) -> None:
    del proto.metadata_props[:]
    for key, value in metadata.to_props().items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    proto.producer_name = "gcf"
    proto.producer_version = metadata.package_version


def check_writable(out: Path) -> None:
    """Fail early, before tracing, when the output cannot be written."""
    out = Path(out)
    if not out.parent.is_dir():
        raise GcfError("output folder does not exist", path=str(out.parent))
    if not os.access(out.parent, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise GcfError("output is not writable", path=str(out))


def write_model(proto: onnx.ModelProto, out: Path) -> None:
    """Check the graph fully, then write a single self-contained file, renamed into place."""
    onnx.checker.check_model(proto, full_check=True)
    out = Path(out)
    check_writable(out)
    with atomic_path(out) as temp:
        onnx.save_model(proto, str(temp), save_as_external_data=False)
