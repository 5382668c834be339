#!/usr/bin/env bash
# The main job: a panorama through the shipped network and the geometry chain.
# Usage: bash examples/run_predict.sh [PANO] [OUT_DIR]   (defaults: examples/room.png, out/)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
pano="${1:-$here/room.png}"
out="${2:-out}"
mkdir -p "$out"
popup predict "$pano" --size 256x512 \
  | popup segment \
  | popup fit --camera-height 1.13 -o "$out/pano.popup.npz"   # the example camera: 1.13 m
popup mesh "$out/pano.popup.npz" --texture "$pano" -o "$out/pano.glb"
echo "wrote $out/pano.popup.npz and $out/pano.glb" >&2
# the room shell: floor plan, JSON and the closed low-poly room
popup layout "$out/pano.popup.npz" --json "$out/pano.layout.json" --plan "$out/pano.plan.svg" \
  -o "$out/pano.layout.npz"
popup mesh "$out/pano.layout.npz" --shell -o "$out/pano.shell.glb"
popup preview "$out/pano.popup.npz" -o "$out/pano.preview.png"
# the same through popup run (a folder per panorama: bundle, room.glb, planes.json, preview)
popup run "$pano" -o "$out/run" --camera-height 1.13
