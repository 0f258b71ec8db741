#!/usr/bin/env bash
# Re-make a shipped model (`gcf-rt models` lists them) from its preset: train, keep the checkpoint
# in the training package, export it (verified, temperature fitted on validation scenes, with its
# int8 and attention twins) into the runtime package, which ships it, and score it. The preset,
# the file stem and the split come from the registry (gcf_rt/registry.py).
#   scripts/ship_model.sh highway              # make model: train runs/ship-highway, then export
#   scripts/ship_model.sh pedestrian [RUN]     # make model-pedestrian
#   scripts/ship_model.sh highway-large --export   # re-export the shipped checkpoint as it is
set -euo pipefail
name=${1:-highway}
read -r preset stem split <<<"$(python -m gcf_train.shipped "$name")"
models=runtime/src/gcf_rt/models
checkpoint=train/gcf_train/checkpoints/$stem.pt
set -x
if [[ "${2:-}" != "--export" ]]; then
    run=${2:-runs/ship-$name}
    gcf train --config "$preset" --out "$run" --resume --no-progress
    cp "$run/best.pt" "$checkpoint"
fi
gcf export --ckpt "$checkpoint" --out "$models/$stem.onnx" --quantize int8
gcf export --ckpt "$checkpoint" --out "$models/${stem}_attn.onnx" --with-attention
mv "$models/$stem.calibration.json" "models/$stem.calibration.json"
rm -f "$models/${stem}_attn.calibration.json"  # the same fit again
gcf eval --ckpt "$checkpoint" --split "$split" --json "models/$stem.$split.json"
