#!/usr/bin/env bash
# The main job end to end on the embedded synthetic highway-ramp default:
# train (with validation selection) -> test metrics beside constant velocity -> ONNX export
# (verified against torch, plus an int8 twin) -> world-frame predictions with the lean runtime.
set -euo pipefail
out=${1:-runs/demo}
mkdir -p "$out"
# Each step is echoed with the time it starts, so that the log shows where the minutes go.
PS4='+ [$(date +%T)] '
set -x
# The demo's budget: 15 epochs of the shipped highway model's preset (its cosine decay spans
# them), so that the whole demo stays under 10 minutes on 2 cores (about 2.5 minutes on this
# project's machine on a fast day, and these 2 cores have run 3x slower); passes of 64 scenes
# keep the training step's memory low (the same gradient as the preset's whole batches of 256).
gcf train --config highway --out "$out" --set train.epochs=15 --set train.micro_batch=64
gcf eval --ckpt "$out/best.pt" --json "$out/test_metrics.json"
gcf export --ckpt "$out/best.pt" --out "$out/model.onnx" --quantize int8
gcf data synth --scenario mixed --seed 999 --duration 60 --out "$out/tracks.csv"
gcf-rt predict "$out/tracks.csv" --model "$out/model.onnx" --out "$out/predictions.csv" \
    --plot "$out/predictions.png"
: demo finished
