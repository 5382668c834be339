"""Time popup's geometry stages (segment, fit, mesh) against Open3D's plane fit.

Inputs are analytic rooms with network-like noise (2 % depth, 5° normals, a noisy
boundary map with 12 gaps) at 256x512, 512x1024 and 1024x2048, so the plane
accuracy of each method is measured against exact ground truth in the same run.
Times are medians of several runs in one process; ratios compare numbers from
this run only.

    python benchmarks/bench_geometry.py [--repeat 5] [--sizes 256,512,1024] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from popup_cli.analytic import add_noise, analytic_room
from popup_cli.fit import fit_planes
from popup_cli.icosphere import icosphere, level_for_width
from popup_cli.mesh import build_mesh, export_glb
from popup_cli.segment import segment_planes
from popup_cli.sphere import solid_angle


def timed(fn, repeat):
    out, times = None, []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, statistics.median(times)


def accuracy(gt, res, min_area=0.005):
    """(worst, mean) normal error in degrees and |Δd| in cm over GT planes ≥ min_area."""
    sa = solid_angle(*gt["labels"].shape) / (4 * np.pi)
    degs, dds = [], []
    for k in range(1, len(gt["planes"]) + 1):
        m = gt["labels"] == k
        if sa[m].sum() < min_area:
            continue
        got = res.labels[m]
        if not (got > 0).any():
            degs.append(180.0)
            dds.append(100.0)
            continue
        p = res.planes[np.bincount(got[got > 0]).argmax() - 1]
        t = gt["planes"][k - 1]
        degs.append(float(np.degrees(np.arccos(np.clip(p[:3] @ t[:3], -1, 1)))))
        dds.append(float(abs(p[3] - t[3]) * 100))
    return max(degs), float(np.mean(degs)), max(dds), float(np.mean(dds))


def open3d_patches(depth, max_points=None):
    """Open3D's own multi-plane detection on the scene's points: normal estimation
    (30 nearest neighbours) + ``detect_planar_patches`` with its defaults. Returns
    the number of patches."""
    import open3d as o3d

    from popup_cli.sphere import equirect_rays
    ok = depth > 0
    pts = (depth[ok, None] * equirect_rays(*depth.shape)[ok]).astype(np.float64)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(30))
    patches = pcd.detect_planar_patches(search_param=o3d.geometry.KDTreeSearchParamKNN(30))
    return len(patches)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sizes", default="256,512,1024")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = ap.parse_args(argv)
    rows = []
    for h in [int(s) for s in args.sizes.split(",")]:
        gt = analytic_room(h, seed=args.seed, blur_px=1.5 * h / 256)  # blur scales with size
        scene = add_noise(gt, seed=args.seed, gaps=12)
        valid = scene["depth"] > 0
        segment_planes(scene["boundary"], valid=valid)  # warm-up (imports)
        (labels, _), t_seg = timed(lambda: segment_planes(scene["boundary"], valid=valid),
                                   args.repeat)
        res, t_fit = timed(lambda: fit_planes(scene["depth"], scene["normals"], labels),
                           args.repeat)
        o3d_res, t_o3d = timed(lambda: fit_planes(scene["depth"], scene["normals"], labels,
                                                  method="open3d", iterations=1000),
                               max(1, args.repeat // 2))
        n_patches, t_patch = timed(lambda: open3d_patches(scene["depth"]), 1) \
            if h <= 512 else (None, float("nan"))
        level = level_for_width(2 * h)
        icosphere(level)  # the grid is cached after its first use
        mesh, t_mesh = timed(lambda: build_mesh(res.plane_depth, labels=res.labels,
                                                planes=res.planes, rgb=scene["rgb"]),
                             max(1, args.repeat // 2))
        _, t_glb = timed(lambda: export_glb(mesh), max(1, args.repeat // 2))
        acc, acc_o3d = accuracy(gt, res), accuracy(gt, o3d_res)
        rows.append((h, t_seg, t_fit, t_o3d, level, t_mesh, t_glb, acc, acc_o3d,
                     len(res.planes), len(o3d_res.planes), t_patch, n_patches))
        print(f"{h}x{2 * h} done", file=sys.stderr)
    lines = [
        f"Machine: {platform.processor() or platform.machine()}, "
        f"{__import__('os').cpu_count()} cores, Python {platform.python_version()}; "
        f"median of {args.repeat} runs (Open3D and mesh: {max(1, args.repeat // 2)}).",
        "Input: analytic room (seed %d) + 2 %% depth noise, 5° normal noise, noisy boundary "
        "map with 12 gaps (edge blur σ = 1.5 px per 256 rows)." % args.seed,
        "",
        "| size | segment | fit (popup) | segment + fit | Open3D patches (normals + "
        "detect_planar_patches) | ÷ popup segment + fit | fit (Open3D RANSAC per segment, "
        "1000 it.) | ÷ popup fit | normal error worst / mean, popup | Open3D RANSAC | "
        "abs. d error worst / mean, popup | Open3D RANSAC | mesh (level) | GLB export | "
        "mesh + GLB |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (h, ts, tf, to, lv, tm, tg, a, b, k1, k2, tp, n_p) in rows:
        patch = (f"{tp * 1e3:.0f} ms ({n_p} patches) | {tp / (ts + tf):.0f}×" if n_p is not None
                 else "not run (> 512 rows) | –")
        lines.append(
            f"| {h}x{2 * h} | {ts * 1e3:.0f} ms | {tf * 1e3:.0f} ms | {(ts + tf) * 1e3:.0f} ms "
            f"| {patch} | {to * 1e3:.0f} ms | {to / tf:.1f}× | {a[0]:.2f}° / {a[1]:.2f}° | "
            f"{b[0]:.2f}° / {b[1]:.2f}° | {a[2]:.2f} / {a[3]:.2f} cm | {b[2]:.2f} / {b[3]:.2f} cm "
            f"| {tm * 1e3:.0f} ms ({lv}) | {tg * 1e3:.0f} ms | {(tm + tg) * 1e3:.0f} ms |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        args.out.write_text(table + "\n")


if __name__ == "__main__":
    main()
