"""popup align: speed at 1024x512 and agreement with HorizonNet's published alignment.

    python benchmarks/bench_align.py [--real ../shared/real-panos]

Prints a table: median of 5 runs of align_panorama on a 1024x512 panorama (the
HorizonNet demo when the real-panos folder is there, else a popup synth scene),
the ratio to HorizonNet's preprocess.py (12.8 s for the same image on the 2-core
development machine, measured once with pylsd-nova; not re-run here), and the
angle between popup's and HorizonNet's gravity and horizontal directions.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

HORIZONNET_S = 12.8
HORIZONNET_R = np.array([[1.0000, 0.0002, 0.0011],
                         [-0.0023, 0.8658, 0.5004],
                         [-0.0009, -0.5005, 0.8658]])


def _angle(a, b):
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), abs(a @ b))))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--real", default=str(Path(__file__).resolve().parents[2] / "shared"
                                          / "real-panos"))
    args = ap.parse_args()
    from popup_cli.align import align_panorama, find_alignment
    from popup_cli.maps import read_image_rgb

    demo = Path(args.real) / "horizonnet_demo.png"
    if demo.exists():
        img, name = read_image_rgb(demo), demo.name
    else:
        from popup_cli.synth import synth_scene
        img, name = synth_scene(5, 0, size=(512, 1024))["rgb"], "synth(5, 0)"
    times_find, times_all = [], []
    for _ in range(5):
        t = time.perf_counter()
        info = find_alignment(img)
        times_find.append(time.perf_counter() - t)
        t = time.perf_counter()
        align_panorama(img)
        times_all.append(time.perf_counter() - t)
    med = statistics.median(times_all)
    print("| image | size | find R (s) | align + resample (s) | HorizonNet (s) | ratio |")
    print("|---|---|---|---|---|---|")
    print(f"| {name} | {img.shape[1]}x{img.shape[0]} | {statistics.median(times_find):.3f} "
          f"| {med:.3f} | {HORIZONNET_S} (quoted) | {HORIZONNET_S / med:.0f}x |")
    if demo.exists():
        r = info.rotation
        print()
        print(f"vs HorizonNet's R: gravity {_angle(r[1], HORIZONNET_R[1]):.2f}°, "
              f"x {_angle(r[0], HORIZONNET_R[0]):.2f}°, z {_angle(r[2], HORIZONNET_R[2]):.2f}° "
              f"({info.lines} lines, manhattan={info.manhattan})")


if __name__ == "__main__":
    main()
