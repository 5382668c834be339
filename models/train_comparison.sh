#!/usr/bin/env bash
# The paper's comparison (Tables 1-2) at small scale: same data, same budget, same seed;
# only the loss or the input channels change. One CPU thread per run, runs one after another.
# Usage: bash models/train_comparison.sh [DATA_DIR] [OUT_DIR]      (resumable: rerun it)
# Then:  python models/comparison_table.py OUT_DIR  > table.md
set -euo pipefail
data="${1:-data/synth128}"
out="${2:-runs/comparison}"
common=(--data "$data" --size 64x128 --width 0.25 --batch 8 --lr 1e-3 --lr-step 4
        --epochs 10 --val-count 200 --seed 0)
run() {  # NAME ARGS...
  local name="$1"; shift
  local resume=""
  [ -f "$out/$name/last.pt" ] && resume="--resume"
  if [ -f "$out/$name/done" ]; then return; fi
  OMP_NUM_THREADS="${THREADS:-1}" popup train "${common[@]}" --out "$out/$name" "$@" $resume
  touch "$out/$name/done"
}
run plane-aware_latlon --loss plane-aware --channels latlon
run baseline_latlon    --loss baseline    --channels latlon
run plane-aware_rgb    --loss plane-aware --channels none
run baseline_rgb       --loss baseline    --channels none
run plane-aware_lat    --loss plane-aware --channels lat
