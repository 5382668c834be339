#!/usr/bin/env bash
# The whole recipe of the shipped model, on a CPU (one thread; a GPU only makes it faster).
# Usage: bash models/train_shipped.sh [DATA_DIR] [RUN_DIR]
# Resumable: rerun it after an interruption; synth skips finished scenes and train resumes.
# It is the plane-aware_rgb run of models/train_comparison.sh (same flags).
set -euo pipefail
data="${1:-data/synth128}"
run="${2:-runs/shipped}"
popup synth "$data" --count 1800 --seed 2026 --size 128x256 --jobs 2
resume=""
[ -f "$run/last.pt" ] && resume="--resume"
OMP_NUM_THREADS="${THREADS:-1}" popup train --data "$data" --out "$run" --size 64x128 \
  --width 0.25 --channels none --epochs 10 --batch 8 --lr 1e-3 --lr-step 4 --val-count 200 \
  --seed 0 $resume
popup export-onnx "$run/last.pt" -o popup_cli/models/popup-small.onnx --name popup-small
