#!/usr/bin/env bash
# The whole recipe of the shipped model, on a CPU (2 cores here; a GPU only makes it faster).
# Usage: bash models/train_shipped.sh [DATA_DIR] [RUN_DIR]
# Resumable: rerun it after an interruption; synth skips finished scenes and train resumes.
set -euo pipefail
data="${1:-data/synth128}"
run="${2:-runs/shipped}"
popup synth "$data" --count 1800 --seed 2026 --size 128x256 --jobs 2
resume=""
[ -f "$run/last.pt" ] && resume="--resume"
popup train --data "$data" --out "$run" --size 128x256 --width 0.25 --channels latlon \
  --epochs 7 --batch 4 --lr 1e-3 --lr-step 3 --val-count 200 --seed 0 $resume
popup export-onnx "$run/last.pt" -o models/popup-small.onnx --name popup-small
