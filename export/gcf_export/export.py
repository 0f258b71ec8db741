"""`gcf export`: checkpoint -> verified ONNX file (and optional int8 twin)."""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import onnxruntime as ort

from gcf_export import quantize as int8
from gcf_export.graph import InferenceGraph
from gcf_export.verify import VerifyReport, verify
from gcf_export.writer import (DEFAULT_OPSET, attach_metadata, check_writable, trace_to_onnx,
                               write_model)
from gcf_rt.errors import GcfError
from gcf_rt.contract import ModelMetadata, check_top_k
from gcf_rt.scene import NormalizedScenes, normalize
from gcf_train import __version__
from gcf_train.checkpoint import Checkpoint
from gcf_train.data.sources import load_split

# Validation scenes used by the built-in checks (enough for the statistics, quick to run).
VERIFY_SCENES = 2048


@dataclass
class ExportResult:
    path: Path
    metadata: ModelMetadata
    report: VerifyReport
    int8_path: Path | None = None
    int8_accuracy: dict | None = None


def metadata_for(ckpt: Checkpoint, top_k: int, n_max: int, with_attention: bool
                 ) -> ModelMetadata:
    """The checkpoint's scene spec (with the export's N_max) and the model facts beyond it."""
    return ModelMetadata.for_spec(
        replace(ckpt.spec, n_max=n_max), k_modes=ckpt.config.model.k_modes, top_k=top_k,
        variant=ckpt.config.model.variant, data=ckpt.config.data.name,
        package_version=__version__, checkpoint_sha256=ckpt.sha256,
        with_attention=with_attention,
        val_metrics={k: float(v) for k, v in ckpt.val_metrics.items()})


def validation_scenes(ckpt: Checkpoint, n_max: int) -> NormalizedScenes:
    """Real validation scenes of the checkpoint's own data, built with the export's N_max."""
    spec = replace(ckpt.spec, n_max=n_max)
    scenes = load_split(ckpt.config.data, spec, "val")
    pick = np.random.default_rng(0).permutation(len(scenes))[:VERIFY_SCENES]
    return normalize(scenes.take(np.sort(pick)))


def export(ckpt: Checkpoint, out: Path, *, top_k: int | None = None, n_max: int | None = None,
           opset: int = DEFAULT_OPSET, with_attention: bool = False,
           quantize: str | None = None) -> ExportResult:
    k_modes = ckpt.config.model.k_modes
    top_k = top_k or ckpt.config.model.top_k
    check_top_k(top_k, k_modes, "--top-k {top_k} must be between 1 and the model's K={limit}")
    n_max = n_max or ckpt.spec.n_max
    if n_max < (2 if ckpt.spec.target_as_neighbor else 1):
        raise GcfError(f"--n-max {n_max} leaves no neighbour slot")
    if quantize not in (None, "int8"):
        raise GcfError(f"--quantize {quantize!r}: only 'int8' is supported")
    check_writable(out)
    model = ckpt.model.eval()
    model.spec = replace(ckpt.spec, n_max=n_max)  # the padded width the graph is traced with
    metadata = metadata_for(ckpt, top_k, n_max, with_attention)
    proto = trace_to_onnx(InferenceGraph(model, top_k, with_attention), opset)
    attach_metadata(proto, metadata)
    write_model(proto, out)
    val = validation_scenes(ckpt, n_max)
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    result = ExportResult(out, metadata, verify(model, session, val, n_max, top_k))
    if quantize == "int8":
        result.int8_path = int8.quantize(out, metadata)
        result.int8_accuracy = int8.compare(out, result.int8_path, val)
    return result
