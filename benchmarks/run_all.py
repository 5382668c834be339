"""One entry point that times every stage of popup at 256x512, 512x1024 and
1024x2048 and reports each stage's peak memory.

Each (stage, size) runs in its own process, so the peak resident memory it
reports is that stage's (with Python and its imports; the `idle` row is that
floor). Inputs are analytic rooms with network-like noise, made once per size.
Times are medians of --repeat runs after one warm-up; the Open3D plane fit runs
on the same segments as popup's, and the table gives their ratio.

    python benchmarks/run_all.py [--sizes 256,512,1024] [--repeat 3] [--out benchmarks/results.md]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STAGES = ["idle", "predict", "import", "segment", "fit", "fit_open3d", "mesh", "derive",
          "derive_mesh", "synth"]


def make_inputs(h, folder):
    """Write the inputs of size h into folder: maps for import, and bundles."""
    from popup_cli.analytic import add_noise, analytic_room
    from popup_cli.bundle import bundle_to_bytes
    from popup_cli.exchange import export_files
    from popup_cli.segment import segment_planes

    gt = analytic_room(h, seed=0, blur_px=1.5 * h / 256)
    scene = add_noise(gt, seed=0, gaps=12)
    scene.arrays.pop("planes")
    labels, _ = segment_planes(scene["boundary"], valid=scene["depth"] > 0)
    scene["labels"] = labels
    (folder / "scene.npz").write_bytes(bundle_to_bytes(scene))
    maps = folder / "maps"
    maps.mkdir(exist_ok=True)
    for name, data in export_files(scene).items():
        (maps / name).write_bytes(data)


def run_stage(stage, h, folder, repeat):
    """In a child process: time ``stage`` and return (median seconds, peak MB)."""
    import numpy as np

    from popup_cli.bundle import read_bundle
    b = read_bundle(folder / "scene.npz")
    maps = folder / "maps"
    if stage == "idle":
        def fn():
            return None
    elif stage == "predict":
        from popup_cli.predict import Model, default_model_path, predict_maps
        model = Model(default_model_path())

        def fn():  # the network at the working size, from the bundle's RGB
            return predict_maps(model, b["rgb"], size=(h, 2 * h), run_size=(h, 2 * h))
    elif stage == "import":
        from popup_cli.exchange import import_maps

        def fn():
            return import_maps(rgb=maps / "rgb.png", depth=maps / "depth.exr",
                               normals=maps / "normals.exr", boundary=maps / "boundary.exr")
    elif stage == "segment":
        from popup_cli.segment import segment_planes

        def fn():
            return segment_planes(b["boundary"], valid=b["depth"] > 0)
    elif stage in ("fit", "fit_open3d"):
        from popup_cli.fit import fit_planes
        kw = {"method": "open3d", "iterations": 1000} if stage == "fit_open3d" else {}

        def fn():
            return fit_planes(b["depth"], b["normals"], b["labels"], **kw)
    elif stage == "mesh":
        from popup_cli.fit import fit_planes
        from popup_cli.mesh import build_mesh, export_glb
        res = fit_planes(b["depth"], b["normals"], b["labels"])

        def fn():
            return export_glb(build_mesh(res.plane_depth, labels=res.labels,
                                         planes=res.planes, rgb=b["rgb"]))
    elif stage in ("derive", "derive_mesh"):
        from popup_cli.derive import derive
        method = "mesh" if stage == "derive_mesh" else "image"

        def fn():
            return derive(b["depth"], normals=method)
    elif stage == "synth":
        from popup_cli.synth import synth_scene
        counter = iter(range(1000))

        def fn():
            return synth_scene(5, next(counter), size=(h, 2 * h))
    else:
        raise SystemExit(f"unknown stage {stage}")
    fn()  # warm-up: imports, caches (icosphere, pixel→face maps)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    del np
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return statistics.median(times), peak


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="256,512,1024")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results.md")
    ap.add_argument("--child", nargs=3, metavar=("STAGE", "H", "FOLDER"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        stage, h, folder = args.child
        print(json.dumps(run_stage(stage, int(h), Path(folder), args.repeat)))
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for h in sizes:
            folder = Path(tmp) / str(h)
            folder.mkdir()
            make_inputs(h, folder)
            for stage in STAGES:
                if stage == "derive_mesh" and h > 512:
                    continue  # the paper's mesh method at 1024x2048 needs a 10M-vertex grid
                out = subprocess.run([sys.executable, __file__, "--repeat", str(args.repeat),
                                      "--child", stage, str(h), str(folder)],
                                     capture_output=True, text=True)
                if out.returncode:
                    print(out.stderr, file=sys.stderr)
                    raise SystemExit(f"{stage} at {h} failed")
                results[(stage, h)] = json.loads(out.stdout.strip().splitlines()[-1])
                print(f"{stage} {h}x{2 * h}: {results[(stage, h)]}", file=sys.stderr)
    head = "| stage | " + " | ".join(f"{h}x{2 * h}" for h in sizes) + " |"
    lines = [f"{platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; median of {args.repeat} runs after a warm-up; "
             f"time / peak resident memory of the stage's process.", "", head,
             "|---" * (len(sizes) + 1) + "|"]
    names = {"idle": "(Python + imports only)", "predict": "predict (shipped model, ONNX Runtime)",
             "import": "import (EXR/PNG maps → bundle)",
             "segment": "segment", "fit": "fit (popup: median normal + 1-parameter RANSAC)",
             "fit_open3d": "fit (Open3D segment_plane, 1000 it.)", "mesh": "mesh + GLB",
             "derive": "derive (image normals)", "derive_mesh": "derive (paper's mesh normals)",
             "synth": "synth (one scene)"}
    for stage in STAGES:
        cells = []
        for h in sizes:
            r = results.get((stage, h))
            cells.append("—" if r is None else
                         (f"{r[1]:.0f} MB" if stage == "idle" else f"{r[0] * 1e3:.0f} ms / {r[1]:.0f} MB"))
        lines.append(f"| {names[stage]} | " + " | ".join(cells) + " |")
    ratio = [f"{results[('fit_open3d', h)][0] / results[('fit', h)][0]:.1f}×" for h in sizes]
    lines.append("| Open3D fit / popup fit | " + " | ".join(ratio) + " |")
    table = "\n".join(lines)
    print(table)
    args.out.write_text(table + "\n")


if __name__ == "__main__":
    main()
