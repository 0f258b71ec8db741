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
# Shipped at T = 1: the fitted T (1.44) lowers the closest-mode NLL (2.579 -> 2.519) but raises
# the top-mode ECE (0.017 -> 0.057) and brier-minFDE (1.636 -> 1.668) on 2048 validation scenes.
gcf export --ckpt models/gcf_synth.pt --out runtime/src/gcf_rt/models/gcf_synth.onnx --quantize int8 \
    --no-calibrate
gcf export --ckpt models/gcf_synth.pt --out runtime/src/gcf_rt/models/gcf_synth_attn.onnx \
    --with-attention --no-calibrate
gcf eval --ckpt models/gcf_synth.pt --json models/gcf_synth.test.json
