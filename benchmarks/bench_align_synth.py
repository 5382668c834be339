"""popup align on popup synth scenes rendered by tilted cameras (tilt 0-20°, any yaw).

    python benchmarks/bench_align_synth.py [--count 24]

Prints per-scene gravity and yaw errors (yaw modulo 90°, for plans other than
free polygons) and a summary: how many were aligned, how many refused (left as
they are, with a warning), median and worst errors of the aligned ones.
"""

from __future__ import annotations

import argparse

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=24)
    ap.add_argument("--size", default="512x1024")
    ap.add_argument("--rooms", default="home", help="popup synth's room sizes: home (default) "
                    "or large (popup synth's earlier default)")
    args = ap.parse_args()
    from popup_cli.align import _rodrigues, find_alignment
    from popup_cli.synth import synth_scene

    h, w = (int(v) for v in args.size.split("x"))
    rng = np.random.default_rng(0)
    grav, yaw, refused = [], [], 0
    print("| scene | plan | tilt (°) | aligned | Manhattan | gravity error (°) | yaw error mod 90 (°) |")
    print("|---|---|---|---|---|---|---|")
    for i in range(args.count):
        tilt = np.radians(rng.uniform(0, 20))
        az = rng.uniform(0, 2 * np.pi)
        yw = rng.uniform(-np.pi, np.pi)
        rot = _rodrigues(np.array([np.cos(az), 0, np.sin(az)]) * tilt) @ _rodrigues(
            np.array([0, yw, 0]))
        b = synth_scene(5, i, size=(h, w), rotation=rot, rooms=args.rooms)
        plan = b.meta["synth"]["plan"]
        info = find_alignment(b["rgb"])
        if not info.aligned:
            refused += 1
            print(f"| {i} | {plan} | {np.degrees(tilt):.1f} | no ({info.reason}) | | | |")
            continue
        e = info.rotation
        g = float(np.degrees(np.arctan2(np.linalg.norm(np.cross(e[1], rot[1])), e[1] @ rot[1])))
        d = e @ rot.T
        y = abs((np.degrees(np.arctan2(d[0, 2], d[0, 0])) + 45) % 90 - 45)
        grav.append(g)
        ytxt = "—"
        if plan != "polygon":
            yaw.append(y)
            ytxt = f"{y:.3f}"
        print(f"| {i} | {plan} | {np.degrees(tilt):.1f} | yes | {info.manhattan} | {g:.3f} | {ytxt} |")
    print()
    print(f"aligned {len(grav)} of {args.count} ({refused} refused); gravity median "
          f"{np.median(grav):.3f}°, worst {max(grav):.3f}°; yaw (non-polygon plans) median "
          f"{np.median(yaw):.3f}°, worst {max(yaw):.3f}°")


if __name__ == "__main__":
    main()
