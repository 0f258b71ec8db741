"""The int8 layer analysis groups a graph's quantized weight layers by module, and each group's
exclusion keeps exactly that module's layers in fp32 beside today's list."""
from __future__ import annotations

import onnx
import torch

from gcf_export.export import write_exports
from gcf_export.quantize import KEEP_FP32, fp32_nodes
from gcf_export.writer import DEFAULT_OPSET
from gcf_rt.contract import ModelMetadata
from gcf_rt.spec import SceneSpec
from gcf_train.config import load_config
from gcf_train.model import GContextFormer
from studies.int8_layers import group_pattern, layer_groups


def test_groups_cover_the_quantized_weight_layers_once(tmp_path):
    spec = SceneSpec(n_max=4)
    config = load_config(None, ["model.d_model=16", "model.heads=2", "model.k_modes=8",
                                "model.top_k=4"])
    model = GContextFormer(config.model, spec, torch.randn(8, spec.t_pred, 2)).eval()
    metadata = ModelMetadata.for_spec(spec, k_modes=8, top_k=4, variant="gcf", data="test",
                                      agent_type="vehicle", license="MIT",
                                      package_version="test", checkpoint_sha256="untrained")
    write_exports(model, metadata, tmp_path / "model.onnx", DEFAULT_OPSET)
    proto = onnx.load(str(tmp_path / "model.onnx"))
    groups = layer_groups(proto)
    assert groups[:3] == ["encoder.0/global", "encoder.0/query", "encoder.0/key"]
    assert "decoder.0/cross" in groups and "encoder.0/value" not in groups  # KEEP_FP32 has it
    quantized = set(n.name for n in proto.graph.node if n.op_type in ("MatMul", "Gemm")) - set(
        fp32_nodes(proto))
    for group in groups:
        newly_kept = set(fp32_nodes(proto, group_pattern(group))) - set(fp32_nodes(proto))
        assert newly_kept and all(name.startswith(f"/{group}") for name in newly_kept), group
        quantized -= newly_kept
    assert not quantized  # every quantized layer is in some group
    assert group_pattern("decoder.0/gate").pattern.startswith(KEEP_FP32.pattern)
