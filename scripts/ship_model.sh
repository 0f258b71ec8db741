#!/usr/bin/env bash
# Re-make a shipped model (`gcf-rt models` lists them) from its preset: train, keep the checkpoint
# in the training package, export it (verified, temperature fitted on validation scenes, with its
# int8 and attention twins) into the runtime package that ships it (gcf_rt, or gcf_rt_research for
# the research-use models), and score it. The preset, that package's models folder and the split
# come from the registry (gcf_rt/registry.py).
#   scripts/ship_model.sh highway              # make model: train runs/ship-highway, then export
#   scripts/ship_model.sh pedestrian [RUN]     # make model-pedestrian
#   scripts/ship_model.sh highway-large --export   # re-export the shipped checkpoint as it is
set -euo pipefail
name=${1:-highway}
read -r preset models split <<<"$(python -m gcf_train.shipped "$name")"
checkpoint=train/gcf_train/checkpoints/$name.pt
set -x
if [[ "${2:-}" != "--export" ]]; then
    run=${2:-runs/ship-$name}
    gcf train --config "$preset" --out "$run" --resume --no-progress
    cp "$run/best.pt" "$checkpoint"
fi
gcf export --ckpt "$checkpoint" --out "$models/$name.onnx" --quantize int8
gcf export --ckpt "$checkpoint" --out "$models/$name.attn.onnx" --with-attention
mv "$models/$name.calibration.json" "models/$name.calibration.json"
rm -f "$models/$name.attn.calibration.json"  # the same fit again
gcf eval --ckpt "$checkpoint" --split "$split" --json "models/$name.$split.json"
