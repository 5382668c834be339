#!/usr/bin/env bash
# The whole geometry chain on the example scene: segment -> fit -> mesh.
# Usage: bash examples/run_chain.sh [OUT_DIR]   (default: out/)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-out}"
mkdir -p "$out"
popup segment "$here/room.npz" \
  | popup fit --camera-height 1.5 -o "$out/room.popup.npz"
popup mesh "$out/room.popup.npz" -o "$out/room.glb"
popup mesh "$out/room.popup.npz" -o "$out/room_planes.ply" --color planes
popup export "$out/room.popup.npz" -o "$out/maps"
echo "wrote $out/room.glb, $out/room_planes.ply and $out/maps/" >&2
