"""popup layout on popup synth rooms (4-10 walls, Manhattan or not, furniture against
the walls, sometimes a doorway, flat, sloped and stepped ceilings) against each room's
true floor plan (``meta["synth"]["floor_plan"]``).

    python benchmarks/bench_layout_synth.py [--count 12] [--size 256x512] [--align]
        [--rooms home|large] [--segments]

Two inputs per room: the exact maps (depth, derived normals and boundary) through
``segment | fit | layout --camera-height``, and the same maps with network-like errors
(``analytic.add_network_errors``: blur, 6 % low-frequency depth error, ~10° normal
error, boundary gaps). Prints per room the 2D IoU, the metric area ratio, the corner
count and whether the fitted walls or the per-column fallback made the polygon; for the
exact maps also the 3D IoU (rooms with flat ceilings: the plan's prism between the floor
and the ceiling) and the distance from the true corner farthest from any layout corner;
and over all rooms, each true corner the camera sees (no wall of the true plan between;
furniture ignored) to its nearest layout corner.
"""

from __future__ import annotations

import argparse

import numpy as np


def one(bundle, camera_height, true, align=False, outline="lines", edges=True, photo=None):
    from popup_cli.errors import PopupError
    from popup_cli.fit import fit_bundle
    from popup_cli.layout import layout_bundle, polygon_iou
    from popup_cli.polygon import polygon_area, ray_distance
    from popup_cli.segment import segment_bundle

    bundle.arrays.pop("planes", None)
    if align:  # as predict does: level the panorama, find its Manhattan frame
        from popup_cli.align import align_bundle
        if photo is None:
            info = align_bundle(bundle)
        else:  # predict's: the photo's own alignment (AlignInfo), found at its full width
            info = photo
            if info.aligned:
                align_bundle(bundle, rotation=info.rotation)
                bundle.meta["align"] = info.meta()
        if info.aligned:  # the plan in the aligned frame (a yaw of the true one)
            r = np.asarray(bundle.meta["align"]["rotation"])
            t3 = np.c_[true[:, 0], np.zeros(len(true)), true[:, 1]] @ r.T
            true = t3[:, [0, 2]]
    segment_bundle(bundle)
    fit_bundle(bundle, rng=0)
    try:
        lay = layout_bundle(bundle, camera_height=camera_height, outline=outline, edges=edges)
    except PopupError as exc:
        return 0.0, 0.0, 0, str(exc), None, None, None
    poly = np.array(lay["polygon"])
    iou = polygon_iou(poly, true)
    s = bundle.meta["synth"]
    iou3d = None
    if s["ceiling"] == "flat":  # a prism: 2D intersection times the common height
        a_t, a_l = polygon_area(true), lay["area"]
        inter2 = iou * (a_t + a_l) / (1 + iou)
        h_t, h_l = s["ceiling_y"] + camera_height, lay["ceiling_y"] - lay["floor_y"]
        common = max(0.0, min(s["ceiling_y"], lay["ceiling_y"]) -
                     max(-camera_height, lay["floor_y"]))
        iou3d = inter2 * common / (a_t * h_t + a_l * h_l - inter2 * common)
    # the farthest true corner from its nearest layout corner (metres), of all and of
    # those the camera sees (no wall of the true plan between; furniture ignored)
    near = np.linalg.norm(true[:, None] - poly[None], axis=-1).min(1)
    dist = np.linalg.norm(true, axis=1)
    seen = ray_distance(true, true / dist[:, None]) >= dist - 1e-3
    return iou, lay["area"] / polygon_area(true), len(poly), lay.get("evidence", "walls"), \
        iou3d, float(near.max()), near[seen]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=12)
    ap.add_argument("--size", default="256x512")
    ap.add_argument("--seed", type=int, default=31)
    ap.add_argument("--outline", default="lines", help="the column fallback's outline: "
                    "lines (default) or trace (Douglas-Peucker, as before)")
    ap.add_argument("--rooms", default="home", help="popup synth's room sizes: home "
                    "(default) or large (popup synth's earlier default)")
    ap.add_argument("--align", action="store_true",
                    help="align each panorama first, as predict does (Manhattan frame)")
    ap.add_argument("--segments", action="store_true",
                    help="the image's line segments from the room rendered at twice the size "
                    "(1024 columns for 256x512), as predict keeps those it finds on a photo "
                    "(meta['segments']), instead of those of the bundle's own RGB; with "
                    "--align, the alignment found on that render too, as predict aligns the "
                    "photo before it shrinks it")
    ap.add_argument("--no-edges", dest="edges", action="store_false",
                    help="layout --no-edges: the walls from the depth's distances alone")
    args = ap.parse_args(argv)
    from popup_cli.analytic import add_network_errors
    from popup_cli.synth import synth_scene

    size = tuple(int(v) for v in args.size.split("x"))
    print("| room | plan | walls | doorway | ceiling | exact: 2D IoU | area ratio | corners | "
          "from | 3D IoU | corner error (m) | network-like: 2D IoU | area ratio | corners | "
          "from |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    res = {"exact": [], "network-like": []}
    iou3d, corners, seen = [], [], []
    for i in range(args.count):
        b = synth_scene(args.seed, i, size=size, rooms=args.rooms)
        s = b.meta["synth"]
        true = np.array(s["floor_plan"])
        nb = add_network_errors(synth_scene(args.seed, i, size=size, rooms=args.rooms), seed=i)
        photo = None
        if args.segments:
            from popup_cli.align import find_alignment, line_normals, segments_meta
            render = synth_scene(args.seed, i, size=(2 * size[0], 2 * size[1]), rooms=args.rooms)
            photo = find_alignment(render["rgb"])  # its segments: line_normals' at 1024
            segs = photo.segments if photo.segments is not None else \
                line_normals(render["rgb"])[2]  # (too small to align: none searched)
            b.meta["segments"] = nb.meta["segments"] = segments_meta(segs)
        ex = one(b, s["camera_height"], true, args.align, args.outline, args.edges, photo)
        nl = one(nb, s["camera_height"], true, args.align, args.outline, args.edges, photo)
        res["exact"].append(ex[0])
        res["network-like"].append(nl[0])
        if ex[4] is not None:
            iou3d.append(ex[4])
        if ex[5] is not None:
            corners.append(ex[5])
            seen.extend(ex[6])
        i3 = "—" if ex[4] is None else f"{ex[4]:.3f}"
        ce = "—" if ex[5] is None else f"{ex[5]:.3f}"
        print(f"| {i} | {s['plan']} | {s['walls']} | {'yes' if s['doorway'] else ''} | "
              f"{s['ceiling']} | {ex[0]:.3f} | {ex[1]:.3f} | {ex[2]} | {ex[3]} | {i3} | {ce} | "
              f"{nl[0]:.3f} | "
              f"{nl[1]:.3f} | {nl[2]} | {nl[3]} |", flush=True)
    for k, v in res.items():
        v = np.array(v)
        print(f"\n{k}: 2D IoU median {np.median(v):.3f}, mean {v.mean():.3f}, worst "
              f"{v.min():.3f}; ≥ 0.97: {(v >= 0.97).sum()} of {len(v)}, ≥ 0.90: "
              f"{(v >= 0.90).sum()} of {len(v)}")
    if iou3d:
        v = np.array(iou3d)
        print(f"\nexact, flat ceilings: 3D IoU median {np.median(v):.3f}, worst {v.min():.3f}; "
              f"≥ 0.95: {(v >= 0.95).sum()} of {len(v)}")
    if corners:
        v = np.array(corners)
        print(f"\nexact: farthest true corner from a layout corner median {np.median(v):.3f} m; "
              f"within 5 cm: {(v <= 0.05).sum()} of {len(v)}")
        s = np.array(seen)
        print(f"\nexact: the corners the camera sees (no wall between), each to its nearest "
              f"layout corner: median {np.median(s):.3f} m; within 5 cm: {(s <= 0.05).sum()} "
              f"of {len(s)}")


if __name__ == "__main__":
    main()
