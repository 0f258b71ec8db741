"""C++ end to end of several models side by side: interleaved rounds on 2 pinned cores, each
model's median, and its ratio against the first model's in the same run.

On a shared machine the load changes within minutes, so a model timed minutes after another
carries that change into their ratio. Each round here times every model in turn (batch 1 and
64, 1 and 2 threads), and the figure kept is each model's median over the rounds.

    python -m bench.side_by_side pedestrian-large pedestrian runs/x/best.pt   # --rounds 5

Models are shipped names or checkpoint files, each exported once (fp32, fused as shipped)
before the first round. Writes bench/results/side-by-side-<date>T<HHMM>.json.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from gcf_export.export import metadata_for, write_exports
from gcf_export.writer import DEFAULT_OPSET
from gcf_rt.atomic import AtomicFile
from gcf_train.checkpoint import Checkpoint, load_checkpoint
from gcf_train.shipped import resolve_checkpoint

from bench.timing import ROOT, THREADS, machine_info, pin_to_two_cores, run_cpp

BATCHES = (1, 64)
ROUNDS = 5
KEY = "b64_t1"  # the ratio's figure: batch 64 on one thread
RESULTS = ROOT / "bench" / "results"


def export_fp32(ckpt: Checkpoint, onnx: Path) -> Path:
    """The checkpoint's fp32 export as `gcf export` writes it, without the attention outputs."""
    metadata = metadata_for(ckpt, ckpt.config.model.top_k, ckpt.spec.n_max, with_attention=False)
    write_exports(ckpt.model.eval(), metadata, onnx, DEFAULT_OPSET)
    return onnx


def cpp_round(onnx: Path) -> dict[str, float]:
    """C++ end-to-end ms per agent of one export at each batch and thread count."""
    cpp = {}
    for threads in THREADS:
        for batch in BATCHES:
            timed = run_cpp(onnx, batch, threads)
            if timed is None:
                raise SystemExit("cpp/build/tools/gcf_bench is missing: run `make test-cpp`")
            cpp[f"b{batch}_t{threads}"] = timed["predict"]["p50_ms"] / batch
    return cpp


def interleaved(exports: dict[str, Path], rounds: int = ROUNDS,
                time_one: Callable[[Path], dict[str, float]] = cpp_round) -> dict[str, dict]:
    """Per model: the median of each figure over ``rounds`` rounds, each timing every model in
    turn (``cpp_ms_per_agent``), and the rounds themselves (``cpp_rounds``)."""
    per_round: dict[str, list[dict[str, float]]] = {name: [] for name in exports}
    for _ in range(rounds):
        for name, onnx in exports.items():
            per_round[name].append(time_one(onnx))
    return {name: {"cpp_ms_per_agent": {key: float(np.median([r[key] for r in runs]))
                                        for key in runs[0]},
                   "cpp_rounds": runs}
            for name, runs in per_round.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", help="shipped names or checkpoint files; the "
                        "first is the reference of the ratios")
    parser.add_argument("--rounds", type=int, default=ROUNDS)
    args = parser.parse_args()
    if len(set(args.models)) != len(args.models):
        raise SystemExit("side_by_side: a model is named twice")
    cores = pin_to_two_cores()
    with tempfile.TemporaryDirectory() as tmp:
        exports = {name: export_fp32(load_checkpoint(resolve_checkpoint(name)),
                                     Path(tmp) / f"model{i}.onnx")
                   for i, name in enumerate(args.models)}
        timed = interleaved(exports, args.rounds)
    reference = timed[args.models[0]]["cpp_ms_per_agent"][KEY]
    print(f"C++ end to end, ms per agent, median of {args.rounds} rounds; ratio at {KEY}")
    for name, row in timed.items():
        row["ratio"] = row["cpp_ms_per_agent"][KEY] / reference
        figures = "  ".join(f"{k} {v:.3f}" for k, v in row["cpp_ms_per_agent"].items())
        print(f"{name:40s} {figures}  ratio {row['ratio']:.2f}x")
    now = dt.datetime.now()
    out = RESULTS / f"side-by-side-{now.strftime('%Y-%m-%dT%H%M')}.json"
    record = {"date": now.isoformat(timespec="seconds"), "machine": machine_info(cores),
              "command": " ".join(["python -m bench.side_by_side", *args.models,
                                   "--rounds", str(args.rounds)]),
              "reference": args.models[0], "models": timed}
    with AtomicFile(out) as stream:
        stream.write(json.dumps(record, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
