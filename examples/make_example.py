"""Make examples/room.npz: an analytic room (exact planes) with network-like noise.

The bundle holds what a network gives popup: rgb, depth (2 % noise), normals
(5° noise) and a noisy boundary map with six gaps where segments leak. Its exact
ground truth is ``popup_cli.analytic.analytic_room(256, seed=7)``.

    python examples/make_example.py            # rewrites examples/room.npz
"""

import io
import json
from pathlib import Path

import numpy as np

from popup_cli.analytic import add_noise, analytic_room
from popup_cli.fileio import atomic_write

HERE = Path(__file__).resolve().parent


def main():
    scene = add_noise(analytic_room(256, seed=7), seed=7, gaps=6)
    for key in ("labels", "planes"):  # what popup segment | fit must find
        scene.arrays.pop(key)
    scene.meta["source"] = "examples/room.npz (analytic_room(256, seed=7) + add_noise(seed=7, gaps=6))"
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.array(json.dumps(scene.meta)), **scene.arrays)
    atomic_write(HERE / "room.npz", buf.getvalue())
    print(f"wrote {HERE / 'room.npz'} ({len(buf.getvalue()) / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
