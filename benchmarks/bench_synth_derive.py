"""Throughput of `popup synth` and the speed of `popup derive`.

synth: scenes per second at 256x512 with 1 and 2 worker processes, writing real
files (bundle + preview) to a temporary folder; the rate excludes the pool's
start-up (measured from the first finished scene) and is also given overall.
derive: median time at 512x1024 (and 256x512) for both normal methods.

    python benchmarks/bench_synth_derive.py [--count 40] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from popup_cli.analytic import analytic_room
from popup_cli.derive import derive
from popup_cli.synth import synth_many


def synth_rate(count, jobs, size=(256, 512)):
    stamps = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        synth_many(tmp, count, seed=123, size=size, jobs=jobs,
                   progress=lambda: stamps.append(time.perf_counter()))
        total = time.perf_counter() - t0
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    return steady, count / total


def derive_time(h, method, repeat):
    depth = analytic_room(h, seed=0)["depth"]
    derive(depth, normals=method)  # warm-up: caches (icosphere, pixel→face map)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        derive(depth, normals=method)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    lines = ["| benchmark | result |", "|---|---|"]
    for jobs in (1, 2):
        steady, overall = synth_rate(args.count, jobs)
        lines.append(f"| synth 256x512, {jobs} job{'s' if jobs > 1 else ''}, {args.count} "
                     f"scenes | {steady:.1f} scenes/s steady ({overall:.1f}/s with start-up) |")
    for h in (256, 512):
        for method in ("image", "mesh"):
            t = derive_time(h, method, args.repeat)
            lines.append(f"| derive {h}x{2 * h}, normals {method} | {t * 1e3:.0f} ms |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        args.out.write_text(table + "\n")


if __name__ == "__main__":
    main()
