"""The speed targets in one run (issue 15), each with its baseline from the same run:

1. segment + fit at 512x1024 (median of --repeat in one process) on an analytic room with
   2 % depth noise, 5° normal noise and 12 gaps in the boundary map; the plane accuracy
   against the exact room; Open3D's own multi-plane detection on the same points
   (``estimate_normals`` + ``detect_planar_patches``) and the ratio.
2. ``build_mesh`` + ``export_glb`` at level 8 on the fitted room (median), and the
   textured variant's ``with_texture_coords``.
3. ``popup run``'s per-panorama task (``process_item``: predict, align, segment, fit,
   layout, mesh, texture, every file written, preview on) at 256x512 on one core
   (1 thread), median of --repeat after a warm-up, and without the preview.

    python benchmarks/bench_speed.py [--repeat 5] [--out benchmarks/results_speed.md]

Aims on the project's 2-core machine: segment + fit < 100 ms and ≥ 30× Open3D's
detection; mesh + GLB < 300 ms; a panorama < 0.6 s.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
from bench_geometry import accuracy, open3d_patches  # noqa: E402
from bench_geometry import timed as median_time  # noqa: E402


def geometry(repeat):
    from popup_cli.analytic import add_noise, analytic_room
    from popup_cli.fit import fit_planes
    from popup_cli.mesh import build_mesh, export_glb, with_texture_coords
    from popup_cli.segment import segment_planes

    gt = analytic_room(512, seed=0, blur_px=3.0)
    scene = add_noise(gt, seed=0, gaps=12)
    valid = scene["depth"] > 0
    segment_planes(scene["boundary"], valid=valid)  # warm-up
    (labels, _), t_seg = median_time(lambda: segment_planes(scene["boundary"], valid=valid),
                                     repeat)
    res, t_fit = median_time(lambda: fit_planes(scene["depth"], scene["normals"], labels),
                             repeat)
    n_patches, t_o3d = median_time(lambda: open3d_patches(scene["depth"]), 1)
    mk = lambda: build_mesh(res.plane_depth, labels=res.labels, planes=res.planes,  # noqa: E731
                            rgb=scene["rgb"], level=8)
    mesh = mk()
    mesh, t_mesh = median_time(mk, repeat)
    _, t_glb = median_time(lambda: export_glb(mesh), repeat)
    _, t_uv = median_time(lambda: with_texture_coords(mesh), max(1, repeat // 2))
    return {"seg": t_seg, "fit": t_fit, "o3d": t_o3d, "patches": n_patches,
            "acc": accuracy(gt, res), "mesh": t_mesh, "glb": t_glb, "uv": t_uv,
            "faces": len(mesh.faces)}


def run_task(repeat):
    import cv2

    from popup_cli.batch.task import RunOptions, process_item
    from popup_cli.synth import synth_scene

    folder = Path(tempfile.mkdtemp(prefix="popup-bench-"))
    rgb = synth_scene(11, 0, size=(256, 512))["rgb"]
    cv2.imwrite(str(folder / "pano.png"), rgb[..., ::-1])
    out = {}
    for name, preview in (("with preview", True), ("without preview", False)):
        opts = RunOptions(threads=1, overwrite=True, preview=preview)
        process_item(str(folder / "pano.png"), str(folder / "warm"), opts)
        k = [0]

        def one():
            k[0] += 1
            rec = process_item(str(folder / "pano.png"), str(folder / f"o{k[0]}"), opts)
            assert rec["status"] == "ok", rec
        _, out[name] = median_time(one, repeat)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    g = geometry(args.repeat)
    r = run_task(args.repeat)
    sf = g["seg"] + g["fit"]
    mg = g["mesh"] + g["glb"]
    load = os.getloadavg()[0]
    lines = [
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; load average {load:.1f} at the end of the run; "
        f"medians of {args.repeat} in one process.",
        "",
        "| what | time | aim | baseline in this run | ratio |",
        "|---|---:|---:|---|---:|",
        f"| segment + fit, 512x1024 (segment {g['seg'] * 1e3:.0f} ms, fit "
        f"{g['fit'] * 1e3:.0f} ms; planes worst {g['acc'][0]:.2f}°, mean {g['acc'][1]:.2f}°, "
        f"d worst {g['acc'][2]:.2f} cm) | {sf * 1e3:.0f} ms | < 100 ms | Open3D "
        f"estimate_normals + detect_planar_patches: {g['o3d'] * 1e3:.0f} ms, "
        f"{g['patches']} patches | {g['o3d'] / sf:.0f}× (aim ≥ 30×) |",
        f"| build_mesh + export_glb, level 8 ({g['faces']:,} faces; mesh "
        f"{g['mesh'] * 1e3:.0f} ms, GLB {g['glb'] * 1e3:.0f} ms) | {mg * 1e3:.0f} ms | "
        f"< 300 ms | with_texture_coords (textured GLB): {g['uv'] * 1e3:.0f} ms | – |",
        f"| popup run's task per panorama, 256x512, 1 thread, preview on | "
        f"{r['with preview']:.2f} s | < 0.6 s | preview off: {r['without preview']:.2f} s | "
        f"{r['with preview'] / r['without preview']:.2f}× |",
    ]
    table = "\n".join(lines)
    print(table)
    if args.out:
        args.out.write_text("# Speed targets (issue 15)\n\n" + table + "\n")


if __name__ == "__main__":
    main()
