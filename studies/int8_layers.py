"""Which layers a static int8 twin must keep in fp32 for its top mode to agree with fp32's.

For each shipped model: the static twin with today's exclusions (`KEEP_FP32`), then, one group at
a time, the same twin with one more group of weight layers kept in fp32, each scored on the
export's own validation scenes: the share of scenes whose top mode ends within 0.5 m of fp32's
(the target is 95 %), the end-point distance p95 and the minFDE change. A group is the layers of
one module (``encoder.0/global_*``, ``decoder.0/cross``, ...), named by the ONNX nodes' module
paths. ``--keep REGEX`` scores one more exclusion list as a whole, such as a choice.

    python -m studies.int8_layers highway pedestrian
    python -m studies.int8_layers highway --keep '/(encoder\\.\\d+)/'

Records: ``studies/results/int8/<model>.json``.
"""
from __future__ import annotations

import argparse
import re
import tempfile
from pathlib import Path

import onnx

from gcf_export.export import validation_scenes
from gcf_export.quantize import (AGREEMENT_RADIUS, KEEP_FP32, agreement, fp32_nodes,
                                 keeping_also, predictions, quantize_static_twin)
from gcf_export.verify import session
from gcf_rt.registry import registered
from gcf_rt.session import read_metadata
from gcf_train.checkpoint import load_checkpoint
from gcf_train.shipped import checkpoint_path
from studies import runner

RECORDS = runner.RESULTS / "int8"
# A module path of a weight layer's node: /encoder.0/ffn/net/net.3/Gemm -> encoder.0/ffn.
_MODULE = re.compile(r"^/((?:encoder|decoder)\.\d+/(?:global|cross|context|[a-z]+))")


def layer_groups(proto: onnx.ModelProto) -> list[str]:
    """The module groups of the weight layers that `KEEP_FP32` quantizes, in graph order."""
    kept = set(fp32_nodes(proto))
    groups: list[str] = []
    for node in proto.graph.node:
        found = _MODULE.match(node.name)
        if node.op_type in ("MatMul", "Gemm") and node.name not in kept and found \
                and found.group(1) not in groups:
            groups.append(found.group(1))
    return groups


def group_pattern(group: str) -> re.Pattern:
    """Today's exclusions plus every layer of ``group`` (``encoder.0/global`` takes
    global_query, global_key and global_value)."""
    return keeping_also(f"^/{re.escape(group)}")


def score(fp32: Path, keep: re.Pattern, calibration, val, reference) -> dict:
    """The static twin kept fp32 where ``keep`` finds, against fp32's ``reference`` outputs."""
    with tempfile.TemporaryDirectory() as tmp:
        twin = quantize_static_twin(fp32, read_metadata(fp32), calibration, keep,
                                    Path(tmp) / "twin.onnx")
        agreed = agreement(reference, predictions(session(twin), val), val)
        quantized = len([n for n in onnx.load(str(twin)).graph.node
                         if n.op_type == "DequantizeLinear"])
    return {"within": agreed.within, "p95_m": agreed.p95, "minFDE_change": agreed.minfde_change,
            "dequantize_nodes": quantized}


def analyse(name: str, extra: list[str]) -> dict:
    fp32 = registered(name).path()
    metadata = read_metadata(fp32)
    val, calibration = validation_scenes(load_checkpoint(checkpoint_path(name)), metadata.n_max)
    reference = predictions(session(fp32), val)
    rows = {"today": score(fp32, KEEP_FP32, calibration, val, reference)}
    print(f"{name}: today {_line(rows['today'])}", flush=True)
    patterns = {g: group_pattern(g) for g in layer_groups(onnx.load(str(fp32)))}
    patterns |= {f"keep {p}": keeping_also(p) for p in extra}
    for label, pattern in patterns.items():
        rows[label] = score(fp32, pattern, calibration, val, reference)
        print(f"{name}: + {label:24s} {_line(rows[label])}", flush=True)
    return {"model": name, "scenes": len(val.target_obs), "keep_fp32": KEEP_FP32.pattern,
            "radius_m": AGREEMENT_RADIUS, "rows": rows}


def _line(row: dict) -> str:
    return (f"{row['within']:.1%} within {AGREEMENT_RADIUS:g} m, p95 {row['p95_m']:.2f} m, "
            f"minFDE {row['minFDE_change']:+.2%}, {row['dequantize_nodes']} DequantizeLinear")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", help="shipped model names")
    parser.add_argument("--keep", action="append", default=[],
                        help="one more exclusion regex to score, beside today's")
    args = parser.parse_args()
    for name in args.models:
        record = analyse(name, args.keep)
        record["command"] = "python -m studies.int8_layers " + " ".join(
            [name] + [f"--keep '{k}'" for k in args.keep])
        runner.write_record(RECORDS / f"{name}.json", record)


if __name__ == "__main__":
    main()
