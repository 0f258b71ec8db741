#!/usr/bin/env bash
# Re-make a shipped model (`gcf-rt models` lists them) from its preset: train, keep the checkpoint
# in models/, export it (verified, temperature fitted on validation scenes, with its int8 and
# attention twins) into the runtime package, which ships it, and score it.
#   scripts/ship_model.sh highway      # configs/synth.toml: the synthetic ramp (make model)
#   scripts/ship_model.sh pedestrian   # configs/pedestrian.toml: every ETH/UCY recording
set -euo pipefail
name=${1:-highway}
case "$name" in
    # The preset's own budget, to convergence (30 epochs, patience 5): the accuracy study's
    # synth-gcf-s0 run, 66 minutes on one AVX2 core beside another run.
    highway) preset=synth stem=gcf_synth split=test ;;
    # Every recording is trained on, so there is no test split; the leave-one-scene-out models
    # of bench/accuracy.py give its held-out figures. The preset's own budget too (40 epochs,
    # patience 8).
    pedestrian) preset=pedestrian stem=gcf_pedestrian split=val ;;
    *) echo "usage: $0 [highway|pedestrian]" >&2; exit 2 ;;
esac
run=${2:-runs/ship-$name}
models=runtime/src/gcf_rt/models
set -x
gcf train --config "configs/$preset.toml" --out "$run" --resume --no-progress
cp "$run/best.pt" "models/$stem.pt"
gcf export --ckpt "models/$stem.pt" --out "$models/$stem.onnx" --quantize int8
gcf export --ckpt "models/$stem.pt" --out "$models/${stem}_attn.onnx" --with-attention
mv "$models/$stem.calibration.json" "models/$stem.calibration.json"
rm -f "$models/${stem}_attn.calibration.json"  # the same fit again
gcf eval --ckpt "models/$stem.pt" --split "$split" --json "models/$stem.$split.json"
