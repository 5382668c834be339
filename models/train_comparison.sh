#!/usr/bin/env bash
# The paper's comparison (Tables 1-2) at the shipped model's budget: the recipe of
# models/train_shipped.sh (same data, steps, schedule and seed); only the loss or the input
# channels change. The shipped model is the plane-aware_rgb row (its run is not repeated).
# One CPU thread per run; runs one after another, the loss row first.
# Usage: bash models/train_comparison.sh [DATA_DIR] [OUT_DIR]      (resumable: rerun it)
# Resumable across machines: each run starts from models/checkpoints/comparison/NAME.last.pt
# when its own last.pt is missing (copy RUN/last.pt and RUN/history.json there to commit).
# Then:  python models/comparison_table.py OUT_DIR DATA_DIR  > table.md
set -euo pipefail
data="${1:-data/synth128v2}"
out="${2:-runs/comparison_v2}"
popup synth "$data" --count 2400 --seed 2027 --size 128x256 --rooms large --jobs "${JOBS:-2}"
common=(--data "$data" --size 128x256 --width 0.25 --normals-frame local --epochs 18
        --batch 8 --lr 1e-3 --lr-step 6 --val-count 200 --seed 0)
run() {  # NAME ARGS...
  local name="$1"; shift
  local saved="models/checkpoints/comparison/$name"
  if [ -f "$out/$name/done" ]; then return; fi
  mkdir -p "$out/$name"
  if [ ! -f "$out/$name/last.pt" ] && [ -f "$saved.last.pt" ]; then
    cp "$saved.last.pt" "$out/$name/last.pt"
    [ -f "$saved.history.json" ] && cp "$saved.history.json" "$out/$name/history.json"
  fi
  local resume=""
  [ -f "$out/$name/last.pt" ] && resume="--resume"
  OMP_NUM_THREADS="${THREADS:-1}" popup train "${common[@]}" --out "$out/$name" "$@" $resume
  touch "$out/$name/done"
}
run baseline_rgb       --loss baseline    --channels none
run plane-aware_latlon --loss plane-aware --channels latlon
run baseline_latlon    --loss baseline    --channels latlon
run plane-aware_lat    --loss plane-aware --channels lat
