"""Does accuracy hold when the prediction instant is off the model's grid?

A vehicle asks for predictions at every 10 Hz tracker frame, most of which fall between the
model's 0.4 s grid points. The runtime resamples each history back from the instant itself
(`Predictor.predict_tracks(..., at=t)`). This scores the shipped ONNX model, through the lean
runtime, on its preset's test recordings with the grid anchored at ``phase + n * dt`` for each
phase (0 is the grid the model was trained and is scored on), the same stride of instants as
``gcf eval``, and compares each phase's minADE / minFDE with phase 0's.

    python -m studies.any_instant [--model highway] [--phases 0 0.1 0.2 0.3]
"""
from __future__ import annotations

import argparse
import json
from datetime import date
from pathlib import Path

import numpy as np

from gcf_rt import Predictor
from gcf_rt.grid import resample
from gcf_rt.registry import registered
from gcf_rt.scene import build_scenes
from gcf_train.checkpoint import load_checkpoint
from gcf_train.data.sources import recordings
from gcf_train.metrics import MinADE, MinFDE, results, update_all
from gcf_train.shipped import resolve_checkpoint

RESULTS = Path(__file__).parent / "results" / "any-instant"
BLOCK = 4096  # scenes per predict call: bounded memory on a long recording


def score_phase(predictor: Predictor, tables: list, phase: float, stride: int) -> dict:
    """minADE / minFDE over every scene whose instant is ``phase + n * dt`` with ``n`` a
    multiple of ``stride`` and whose future is observed, and the scene count."""
    spec = predictor.metadata.spec
    metrics = {"minADE": MinADE(), "minFDE": MinFDE()}
    scenes_scored = 0
    for table in tables:
        grid = resample(table, spec.dt, time_origin=phase)
        scenes = build_scenes(grid, spec, require_future=True)
        scenes = scenes.take(np.flatnonzero(scenes.step % stride == 0))
        for lo in range(0, len(scenes), BLOCK):
            block = scenes.take(slice(lo, lo + BLOCK))
            made = predictor.predict(block)
            update_all(metrics, made.trajectories, made.probabilities, block.target_future)
            scenes_scored += len(block)
    return {"phase_s": phase, "scenes": scenes_scored, **results(metrics)}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default="highway", help="a shipped model's name")
    parser.add_argument("--phases", type=float, nargs="+", default=[0.0, 0.1, 0.2, 0.3])
    parser.add_argument("--split", default="test")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--stride", type=int, default=None,
                        help="grid steps between scored instants (default: the preset's "
                             "eval_stride, as gcf eval)")
    args = parser.parse_args(argv)
    checkpoint = load_checkpoint(resolve_checkpoint(args.model))
    data = checkpoint.config.data
    names, read = recordings(data, args.split)
    tables = [read(name) for name in names]
    predictor = Predictor(registered(args.model).path(), args.threads)
    stride = args.stride or data.eval_stride
    rows = [score_phase(predictor, tables, phase, stride) for phase in args.phases]
    on_grid = next(row for row in rows if row["phase_s"] == 0.0)
    print(f"{args.model} on {data.name} {args.split} (stride {stride} steps), through gcf_rt:")
    print("| instant | scenes | minADE | minFDE | minFDE vs on the grid |")
    print("|---|---|---|---|---|")
    for row in rows:
        row["minFDE_change"] = row["minFDE"] / on_grid["minFDE"] - 1.0
        print(f"| n·dt + {row['phase_s']:g} s | {row['scenes']} | {row['minADE']:.4f} | "
              f"{row['minFDE']:.4f} | {100 * row['minFDE_change']:+.2f} % |")
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"{args.model}-{args.split}-stride{stride}.json"
    out.write_text(json.dumps({"date": date.today().isoformat(), "model": args.model,
                               "data": data.name, "split": args.split, "stride": stride,
                               "command": "python -m studies.any_instant " + " ".join(
                                   argv if argv is not None else []), "rows": rows},
                              indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
