#!/usr/bin/env bash
# The whole recipe of the shipped model, on a CPU (one thread; a GPU only makes it faster).
# Usage: bash models/train_shipped.sh [DATA_DIR] [RUN_DIR]
# Resumable from anywhere: rerun it after an interruption (synth skips finished scenes,
# train resumes from RUN_DIR/last.pt), and on a new machine it resumes from the
# checkpoint committed in models/checkpoints/ (copy back there with
# `cp RUN_DIR/last.pt models/checkpoints/popup-small.last.pt` before committing).
set -euo pipefail
data="${1:-data/synth128v2}"
run="${2:-runs/shipped_v2}"
popup synth "$data" --count 2400 --seed 2027 --size 128x256 --rooms large --jobs "${JOBS:-2}"
mkdir -p "$run"
if [ ! -f "$run/last.pt" ] && [ -f models/checkpoints/popup-small.last.pt ]; then
  cp models/checkpoints/popup-small.last.pt "$run/last.pt"
fi
resume=""
[ -f "$run/last.pt" ] && resume="--resume"
OMP_NUM_THREADS="${THREADS:-1}" popup train --data "$data" --out "$run" --size 128x256 \
  --width 0.25 --channels none --normals-frame local --epochs 18 --batch 8 --lr 1e-3 \
  --lr-step 6 --val-count 200 --seed 0 $resume
popup export-onnx "$run/last.pt" -o popup_cli/models/popup-small.onnx --name popup-small
