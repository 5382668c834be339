"""popup layout: speed at 512x1024 and agreement with HorizonNet on its own demo.

    python benchmarks/bench_layout.py [--real ../shared/real-panos]

1. Median of 5 runs of layout_bundle on a fitted analytic room at 512x1024
   (2 % depth and 5° normal noise, 12 boundary gaps), with its 2D IoU; and on the
   shipped model's bundle of EVL_360_B (its outline from the columns, with and
   without the image's edges).
2. When the real-panos folder is there: the shipped model's chain (predict,
   aligned; segment; fit; layout, auto, --manhattan and --no-edges) on demo_aligned_rgb.png,
   2D IoU of popup's polygon against HorizonNet's layout of the same image, both at
   camera height 1; and the EVL room from camera B at 1.535 m against the tape.
3. The EVL room from cameras B and C, one room with no tape for the most of it: each
   camera's four walls along the axes placed in camera_data.txt's frame (B at x -0.385,
   z -0.230, 1.535 m high; C at the origin, 1.585 m), and how far apart the two put each
   wall, at predict's default 256x512 and at --size 512x1024.
4. Every photo of the folder (JPEG/PNG) through the chain, its layout in camera heights
   (EVL B and C in metres at their stated heights): corners, area, ceiling height, the
   walls' lengths, whether the photo's own segments were used — a record that shows, in
   a diff of the results file, which photos a change moves.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np


def horizonnet_polygon(path):
    d = json.loads(Path(path).read_text())
    uv = np.array(d["uv"], float)
    floor = uv[1::2]  # (ceiling, floor) pairs: the floor corner is the second
    lon = (floor[:, 0] - 0.5) * 2 * np.pi
    lat = (0.5 - floor[:, 1]) * np.pi
    r = 1.0 / np.tan(-lat)  # camera height 1
    return np.c_[r * np.sin(lon), -r * np.cos(lon)]


def timed_layout(bundle, repeat=5, **kw):
    """layout_bundle on fresh copies of ``bundle``: (the last layout, median seconds)."""
    from popup_cli.layout import layout_bundle
    times = []
    for _ in range(repeat):
        c = type(bundle)(dict(bundle.arrays), json.loads(json.dumps(bundle.meta)))
        t = time.perf_counter()
        lay = layout_bundle(c, **kw)
        times.append(time.perf_counter() - t)
    return lay, statistics.median(times)


SEGMENT_NORMALS = "off"
EVL_CAMERAS = {"B": (-0.385, -0.230, 1.535), "C": (0.0, 0.0, 1.585)}  # x, z, height (m)


def chain(image, camera_height=None, size=None, **fit):
    from popup_cli.fit import fit_bundle
    from popup_cli.predict import predict_bundle
    from popup_cli.segment import segment_bundle
    b = predict_bundle(image, size=size)
    segment_bundle(b, normals=SEGMENT_NORMALS)
    fit_bundle(b, camera_height=camera_height, rng=0, **fit)  # fit's defaults unless given
    return b


def main():
    global SEGMENT_NORMALS
    ap = argparse.ArgumentParser()
    ap.add_argument("--segment-normals", default="off", help="segment's --normals: off "
                    "(the paper's), auto or manhattan")
    ap.add_argument("--real", default=str(Path(__file__).resolve().parents[2] / "shared"
                                          / "real-panos"))
    args = ap.parse_args()
    SEGMENT_NORMALS = args.segment_normals
    from popup_cli.analytic import add_noise, analytic_room
    from popup_cli.fit import fit_bundle
    from popup_cli.layout import layout_bundle, polygon_iou
    from popup_cli.polygon import ray_distance
    from popup_cli.segment import segment_bundle

    truth = analytic_room(512, seed=0)
    b = add_noise(analytic_room(512, seed=0), seed=0, gaps=12)
    for key in ("labels", "planes"):
        b.arrays.pop(key)
    segment_bundle(b)
    fit_bundle(b, rng=0)
    lay, secs = timed_layout(b, camera_height=truth.meta["analytic"]["camera_height"])
    iou = polygon_iou(lay["polygon"], truth.meta["analytic"]["floor_plan"])
    print("| input | layout (s) | 2D IoU vs truth |")
    print("|---|---|---|")
    print(f"| analytic room 512x1024, noisy, fitted | {secs:.3f} | "
          f"{iou:.4f} |")
    real = Path(args.real)
    if not (real / "demo_aligned_rgb.png").exists():
        return
    b = chain(real / "EVL_360_B.jpg")
    for edges in (True, False):
        lay, secs = timed_layout(b, camera_height=1.535, edges=edges)
        print(f"| EVL_360_B {'x'.join(map(str, b.shape))} from the shipped model "
              f"({lay.get('evidence', 'walls')}{', image edges' if edges else ''}) | "
              f"{secs:.3f} | |")
    hz = horizonnet_polygon(real / "horizonnet_demo_aligned_rgb.layout.json")
    print()
    print("| photo | mode | corners | 2D IoU vs HorizonNet (camera height 1) |")
    print("|---|---|---|---|")
    variants = (("auto", True), ("manhattan", True), ("auto", False))
    for mode, edges in variants:
        b = chain(real / "demo_aligned_rgb.png")
        lay = layout_bundle(b, mode=mode, edges=edges)
        print(f"| demo_aligned_rgb | {mode}{'' if edges else ' --no-edges'} | "
              f"{len(lay['polygon'])} | "
              f"{polygon_iou(lay['polygon'], hz):.3f} |")
    print()
    print("| EVL camera B (1.535 m) | mode | TV wall (tape 2.03 m) | whiteboard wall (tape 0.71 m) |")
    print("|---|---|---|---|")
    for mode, edges in variants:
        b = chain(real / "EVL_360_B.jpg")
        lay = layout_bundle(b, camera_height=1.535, mode=mode, edges=edges)
        # what the tape measured: the distance from the camera to the wall straight
        # ahead along -z (the TV wall) and along -x (the whiteboard wall)
        tv, wb = ray_distance(np.array(lay["polygon"]), np.array([[0.0, -1.0], [-1.0, 0.0]]))
        print(f"| EVL_360_B | {mode}{'' if edges else ' --no-edges'} | "
              f"{tv:.2f} m ({tv / 2.03 - 1:+.0%}) | "
              f"{wb:.2f} m ({wb / 0.71 - 1:+.0%}) |")
    print()
    print("| EVL camera B, planes after fit --camera-height 1.535 | prior | TV wall's largest "
          "plane (tape 2.03 m) | whiteboard wall's (tape 0.71 m) |")
    print("|---|---|---|---|")
    for prior in ("gravity", "manhattan"):
        b = chain(real / "EVL_360_B.jpg", camera_height=1.535, prior=prior)
        planes = np.asarray(b["planes"], float)
        areas = np.array([s["area"] for s in b.meta["planes"]])

        def wall(n_true, tape):  # the largest plane within 30° of the wall's orientation
            cos = planes[:, :3] @ np.asarray(n_true, float)
            ok = np.flatnonzero(cos > np.cos(np.radians(30)))
            if not len(ok):
                return "none within 30°"
            k = ok[np.argmax(areas[ok])]
            ang = np.degrees(np.arccos(np.clip(cos[k], -1, 1)))
            return f"{ang:.1f}° off, {planes[k, 3]:.2f} m ({planes[k, 3] / tape - 1:+.0%})"
        print(f"| EVL_360_B | {prior} | {wall((0, 0, 1), 2.03)} | {wall((1, 0, 0), 0.71)} |")
    print()
    print("| EVL, one room from cameras B and C | size | TV wall z (B, C) | whiteboard wall x | "
          "opposite wall x | back wall z | B and C apart, worst |")
    print("|---|---|---|---|---|---|---|")
    axes = np.array([[0.0, -1.0], [-1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # -z, -x, +x, +z
    for size in ((256, 512), (512, 1024)):
        at = {}
        for cam, (x0, z0, height) in EVL_CAMERAS.items():
            b = chain(real / f"EVL_360_{cam}.jpg", size=size)
            lay = layout_bundle(b, camera_height=height)
            d = ray_distance(np.array(lay["polygon"]), axes)
            # the input's -z is camera_data's +z (the TV wall), its -x camera_data's -x
            at[cam] = np.array([z0 + d[0], x0 - d[1], x0 + d[2], z0 - d[3]])
        cells = " | ".join(f"{at['B'][k]:+.2f}, {at['C'][k]:+.2f}" for k in range(4))
        print(f"| EVL_360_B, EVL_360_C | {size[0]}x{size[1]} | {cells} | "
              f"{np.abs(at['B'] - at['C']).max():.2f} m |")
    print()
    print("| photo | unit | corners | area | ceiling above the floor | walls' lengths | "
          "photo's segments |")
    print("|---|---|---|---|---|---|---|")
    for path in sorted(p for p in real.iterdir() if p.suffix.lower() in (".jpg", ".png")):
        cam = EVL_CAMERAS.get(path.stem.replace("EVL_360_", "")) \
            if path.stem.startswith("EVL_360_") else None
        b = chain(path)
        lay = layout_bundle(b, camera_height=cam[2] if cam else None)
        unit = "m" if lay["metric"] else "h"
        lengths = ", ".join(f"{w['length']:.2f}" for w in lay["walls"])
        print(f"| {path.name} | {unit} | {len(lay['polygon'])} | {lay['area']:.2f} | "
              f"{lay['ceiling_y'] - lay['floor_y']:.2f} | {lengths} | "
              f"{'yes' if b.meta['stages'][-1]['params'].get('segments') else 'no'} |")


if __name__ == "__main__":
    main()
