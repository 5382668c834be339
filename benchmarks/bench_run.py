"""popup run over a folder: panoramas per minute with 1 and 2 jobs, the Dask
engine, a rerun that finds everything done, and peak memory per worker.

Inputs: N synthetic panoramas (popup synth, seed 99) upscaled to 1024x2048 and
saved as JPEG (q 90), like a camera's output; the shipped model; defaults of
`popup run` (working size = the model's, preview.png on). Each configuration
runs `popup run` as a fresh process into a fresh folder (the rerun reuses the
2-job folder), so the times include start-up, model loading per worker and
writing every file. Peak memory per worker is the largest ru_maxrss a worker
reported in summary.json (for 1 job, the one process doing everything).

    python benchmarks/bench_run.py [--count 48] [--repeat 2] [--out benchmarks/results_run.md]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def make_inputs(folder, count):
    import cv2

    from popup_cli.synth import synth_scene
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        rgb = synth_scene(99, i, size=(256, 512))["rgb"]
        big = cv2.resize(rgb, (2048, 1024), interpolation=cv2.INTER_CUBIC)
        cv2.imwrite(str(folder / f"pano_{i:03d}.jpg"), big[..., ::-1],
                    [cv2.IMWRITE_JPEG_QUALITY, 90])


def popup_run(args):
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "popup_cli", "run", *map(str, args)],
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"popup run failed:\n{proc.stderr}")
    return wall


def summary_of(out):
    s = json.loads((Path(out) / "summary.json").read_text())
    rss = [r.get("peak_rss_mb") or 0 for r in s["items"]]
    return s, max(rss) if rss else 0.0


def dask_run(inp, out):
    """The same folder on a LocalCluster of 2 single-thread workers (started here)."""
    from distributed import LocalCluster

    from popup_cli.batch import RunOptions, run_batch
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        t0 = time.perf_counter()
        run_batch([inp], out, RunOptions(), engine="dask", scheduler=cluster.scheduler_address)
        return time.perf_counter() - t0


CONFIGS = [("local, --jobs 1 (all cores for ONNX Runtime and ray casting)", ["--jobs", "1"]),
           ("local, --jobs 1 --threads 1 (one core)", ["--jobs", "1", "--threads", "1"]),
           ("local, --jobs 2 (1 thread each)", ["--jobs", "2"])]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=48)
    ap.add_argument("--repeat", type=int, default=2, help="runs per configuration "
                    "(interleaved); the table keeps the fastest")
    ap.add_argument("--out", default=str(Path(__file__).with_name("results_run.md")))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        inp = tmp / "panos"
        make_inputs(inp, args.count)
        best = {}
        for r in range(args.repeat):
            for k, (name, flags) in enumerate(CONFIGS):
                out = tmp / f"c{k}_{r}"
                t = popup_run([inp, "-o", out, *flags])
                s, mem = summary_of(out)
                assert s["ok"] == args.count, s
                if name not in best or t < best[name][0]:
                    best[name] = (t, mem)
            td = dask_run(inp, tmp / f"dask_{r}")
            sd, md = summary_of(tmp / f"dask_{r}")
            name = "dask, LocalCluster 2 workers x 1 thread"
            if name not in best or td < best[name][0]:
                best[name] = (td, md)
        two = tmp / "c2_0"
        tr = popup_run([inp, "-o", two, "--jobs", "2"])
        sr, _ = summary_of(two)
        assert sr["skipped"] == args.count, sr
        same = all((two / p.relative_to(tmp / "dask_0")).read_bytes() == p.read_bytes()
                   for p in (tmp / "dask_0").rglob("room.glb"))
    t1, t1s = best[CONFIGS[0][0]][0], best[CONFIGS[1][0]][0]
    t2 = best[CONFIGS[2][0]][0]
    lines = [f"# popup run: {args.count} panoramas (1024x2048 JPEG in, shipped model, "
             f"previews on)", "",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
             f"Python {platform.python_version()}. Fastest of {args.repeat} interleaved runs "
             f"each; wall time of the whole `popup run` process (start-up included).", "",
             "| configuration | wall s | panoramas/min | × jobs 1 | × jobs 1, one core "
             "| peak MB per worker |",
             "|---|---:|---:|---:|---:|---:|"]
    for name, (t, mem) in best.items():
        lines.append(f"| {name} | {t:.1f} | {args.count / t * 60:.1f} | {t1 / t:.2f} | "
                     f"{t1s / t:.2f} | {mem:.0f} |")
    lines += ["", f"Rerun of a 2-job folder (all {args.count} done): {tr:.2f} s, "
                  f"{tr / t2 * 100:.0f} % of a first run.",
              f"Dask meshes byte-identical to the 2-job local run: {same}."]
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
