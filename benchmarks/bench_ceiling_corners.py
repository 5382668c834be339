"""How often the photo's ceiling lines draw a popup synth room's whole outline: per room,
on its true floor plan, the corners where two walls' ceiling lines meet
(``layout._ceiling_corner_pairs``: both end within CEILING_CORNER_DEG of where they
cross) and the walls whose ceiling lines (within 3 % of the wall at the true ceiling
height) cover half of their view. The maps are network-like (as bench_layout_synth's)
and the lines the photo's segments, found on the room rendered at twice the size; the
panorama aligned as ``predict`` aligns it. Sloped and stepped ceilings are listed but
left out of the totals (their ceiling edges lie at several heights).

    python benchmarks/bench_ceiling_corners.py [--count 16] [--rooms home|large]

The measurement behind docs/LAYOUT.md's "ceiling's own outline" (session 25): what a
layout chained from such lines could reach.
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=16)
    ap.add_argument("--size", default="256x512")
    ap.add_argument("--seed", type=int, default=31)
    ap.add_argument("--rooms", default="home")
    args = ap.parse_args(argv)
    from popup_cli import layout as L
    from popup_cli.align import align_bundle, bundle_segments, find_alignment, line_normals, \
        segments_meta
    from popup_cli.analytic import add_network_errors
    from popup_cli.synth import synth_scene

    size = tuple(int(v) for v in args.size.split("x"))
    print("| room | plan | ceiling | corners | lines meet at | walls | ceiling lines over half |")
    print("|---|---|---|---|---|---|---|")
    corners = met = walls = covered = 0
    for i in range(args.count):
        b = add_network_errors(synth_scene(args.seed, i, size=size, rooms=args.rooms), seed=i)
        s = b.meta["synth"]
        render = synth_scene(args.seed, i, size=(2 * size[0], 2 * size[1]), rooms=args.rooms)
        photo = find_alignment(render["rgb"])
        segs = photo.segments if photo.segments is not None else line_normals(render["rgb"])[2]
        b.meta["segments"] = segments_meta(segs)
        true = np.array(s["floor_plan"], float)
        if photo.aligned:  # the plan in the aligned frame, as bench_layout_synth's
            align_bundle(b, rotation=photo.rotation)
            r = np.asarray(photo.rotation)
            true = (np.c_[true[:, 0], np.zeros(len(true)), true[:, 1]] @ r.T)[:, [0, 2]]
        edges = L.image_edges(b["rgb"], bundle_segments(b.meta))
        pairs = {p[0] for p in L._ceiling_corner_pairs(true, edges)}
        n, cover = len(true), 0
        for w in range(n):
            f = L._wall_frame(true, w)
            if f is None:
                continue
            u, d0, lon_a, lon_b = f
            m = np.flatnonzero(~edges["floor"] & (edges["normal"] @ u > math.cos(math.radians(
                L.EDGE_DIR_DEG))) & (np.abs(np.log(np.maximum(edges["k"] * s["ceiling_y"],
                                                              1e-12) / d0)) < 0.03))
            cover += L._covered(edges["ends"][m], *L._arc(lon_a, lon_b)) >= 0.5
        flat = s["ceiling"] == "flat"
        if flat:
            corners, met, walls, covered = corners + n, met + len(pairs), walls + n, \
                covered + cover
        print(f"| {i} | {s['plan']} | {s['ceiling']} | {n} | {len(pairs)} | {n} | {cover} |",
              flush=True)
    print(f"\nflat ceilings: the ceiling lines meet at {met} of {corners} corners and cover half "
          f"the view of {covered} of {walls} walls")


if __name__ == "__main__":
    main()
