#!/usr/bin/env bash
# The whole recipe of the shipped model, popup-small v5, on a CPU (one thread; a GPU only
# makes it faster). Four stages and a weight interpolation:
#   1. popup-small v2: 18 epochs on 2,400 popup synth rooms of the large sizes (seed 2027);
#   2. v3: v2's weights fine-tuned for 1 epoch on those rooms together with 2,400 rooms of
#      real homes' sizes (--rooms home, seed 2028): v2 had learned the large rooms' sizes
#      and saw real rooms too large (models/MODEL_CARD.md). The held-out scenes are the home
#      set's last 200; the large set's last 200 (v2's held-out) stay out of training.
#   3. v4: v3's weights with a new layout head (--layout: the room shell per column), one
#      more epoch on the same mix, the layout targets from the home rooms' floor plans
#      only (--layout-rooms home: v4's run had v2's scenes from an earlier popup synth
#      whose meta had no floor plans; today's synth writes them, the same arrays). A second epoch was better on
#      popup synth and worse on every other renderer and photo (models/MODEL_CARD.md).
#   4. v5's fine-tune: v4's weights, one epoch on v4's mix with 2,400 fully furnished home
#      rooms added (popup synth --furnish full, seed 2029: pictures, TVs, rugs, 6-14 pieces),
#      the layout targets from home and large rooms (--layout-rooms home,large); then
#   5. v5 = 0.7·v4 + 0.3·(4.)'s weights (WiSE-FT, models/checkpoint_tools.py interpolate):
#      the fine-tune alone is better on popup synth and worse on the other renderer and on
#      the real photos; the interpolation keeps most of both (models/MODEL_CARD.md).
# Usage: bash models/train_shipped.sh
# Resumable from anywhere: rerun it after an interruption (synth skips finished scenes,
# train resumes from RUN/last.pt), and on a new machine each stage resumes from its
# checkpoint committed in models/checkpoints/ (copy back there before committing:
# `cp runs/shipped_v2/last.pt models/checkpoints/popup-small-v2.last.pt`,
# `cp runs/shipped_mix/last.pt models/checkpoints/popup-small-v3.last.pt`,
# `cp runs/shipped_layout/last.pt models/checkpoints/popup-small-v4.last.pt`,
# `cp runs/shipped_full/last.pt models/checkpoints/popup-small-v5-ft.last.pt`; finished
# stages are kept slimmed, without their optimizer state: `python
# models/checkpoint_tools.py slim RUN/last.pt models/checkpoints/NAME.last.pt`).
set -euo pipefail
common=(--size 128x256 --width 0.25 --channels none --normals-frame local --batch 8
        --val-count 200 --seed 0)
stage() {  # RUN SAVED ARGS...: train RUN, starting from SAVED when RUN has no checkpoint
  local run="runs/$1" saved="$2"; shift 2
  mkdir -p "$run"
  if [ ! -f "$run/last.pt" ] && [ -f "$saved" ]; then cp "$saved" "$run/last.pt"; fi
  local resume=""
  [ -f "$run/last.pt" ] && resume="--resume"
  OMP_NUM_THREADS="${THREADS:-1}" popup train --out "$run" "${common[@]}" "$@" $resume
}
popup synth data/synth128v2 --count 2400 --seed 2027 --size 128x256 --rooms large \
  --jobs "${JOBS:-2}"
stage shipped_v2 models/checkpoints/popup-small-v2.last.pt --data data/synth128v2 \
  --epochs 18 --lr 1e-3 --lr-step 6
popup synth data/synth128v3 --count 2400 --seed 2028 --size 128x256 --rooms home \
  --jobs "${JOBS:-2}"
mkdir -p data/synth128mix  # both sets in one folder, v2's held-out scenes left out
for i in $(seq -f "%06g" 0 2199); do
  ln -sf ../synth128v2/scene_$i.npz data/synth128mix/v2_scene_$i.npz
done
for i in $(seq -f "%06g" 0 2399); do
  ln -sf ../synth128v3/scene_$i.npz data/synth128mix/v3_scene_$i.npz
done
stage shipped_mix models/checkpoints/popup-small-v3.last.pt --data data/synth128mix \
  --epochs 1 --lr 2.5e-4 --lr-step 1 --init runs/shipped_v2/last.pt
stage shipped_layout models/checkpoints/popup-small-v4.last.pt --data data/synth128mix \
  --epochs 1 --lr 2.5e-4 --lr-step 1 --init runs/shipped_mix/last.pt --layout \
  --layout-rooms home
popup synth data/synth128full --count 2400 --seed 2029 --size 128x256 --rooms home \
  --furnish full --jobs "${JOBS:-2}"
mkdir -p data/synth128mix5  # v4's mix and the furnished rooms (their last 200 held out)
for i in $(seq -f "%06g" 0 2199); do
  ln -sf ../synth128v2/scene_$i.npz data/synth128mix5/v2_scene_$i.npz
  ln -sf ../synth128full/scene_$i.npz data/synth128mix5/f_scene_$i.npz
done
for i in $(seq -f "%06g" 0 2399); do
  ln -sf ../synth128v3/scene_$i.npz data/synth128mix5/v3_scene_$i.npz
done
stage shipped_full models/checkpoints/popup-small-v5-ft.last.pt --data data/synth128mix5 \
  --epochs 1 --lr 2.5e-4 --lr-step 1 --init runs/shipped_layout/last.pt --layout \
  --layout-rooms home,large
python models/checkpoint_tools.py interpolate runs/shipped_layout/last.pt \
  runs/shipped_full/last.pt 0.3 runs/shipped_v5.pt
popup export-onnx runs/shipped_v5.pt -o popup_cli/models/popup-small.onnx --name popup-small
