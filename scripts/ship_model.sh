#!/usr/bin/env bash
# Re-make the shipped synthetic-ramp GCF model: train the synth preset, keep its checkpoint in
# models/, export it (verified, with the int8 twin) into the runtime package, which ships it.
set -euo pipefail
run=${1:-runs/ship}
set -x
# More windows and one more epoch than the demo preset: the shipped model can afford them.
gcf train --config configs/synth.toml --out "$run" --resume --set data.train_stride=5 \
    --set data.eval_stride=5 --set train.epochs=5
cp "$run/best.pt" models/gcf_synth.pt
gcf export --ckpt models/gcf_synth.pt --out runtime/src/gcf_rt/models/gcf_synth.onnx --quantize int8
gcf export --ckpt models/gcf_synth.pt --out runtime/src/gcf_rt/models/gcf_synth_attn.onnx \
    --with-attention
gcf eval --ckpt models/gcf_synth.pt --json models/gcf_synth.test.json
