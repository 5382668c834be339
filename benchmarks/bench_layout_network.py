"""popup layout from a model's own maps on held-out popup synth rooms, against each
room's true floor plan: the walls from the network's room shell per column (``--columns
boundary``, a model trained with ``--layout``), from its fitted planes and depth
(``--columns depth``) and from both (``--columns both``), in one run.

    python benchmarks/bench_layout_network.py [--model M.onnx] [--data data/synth128v3]
        [--count 50]

Each scene: its photo through ``predict`` (the model at its training size; no
alignment: the scenes are level) | segment | fit | layout ``--camera-height`` (the
true one), 2D IoU with the true plan and the metric area ratio. The held-out scenes
are the folder's last ``--count`` names (the training runs hold out the last 200). The
data is not in the repository: on a fresh machine make the 50 held-out scenes of
``models/train_shipped.sh``'s set alone (``popup synth data/synth128v3 --count 50
--start 2350 --seed 2028 --size 128x256 --rooms home``: scene i of a seed is always
the same bytes); on session 25's machine these gave results_layout_network.md's
table but for `depth`'s median, 0.822 for 0.821.
Prints the medians and means per evidence, and the network's boundary error in degrees
where the room's boundary is known (a flat ceiling for the ceiling's).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="ONNX model (default: the shipped one)")
    ap.add_argument("--data", default="data/synth128v3")
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--no-edges", dest="edges", action="store_false",
                    help="layout --no-edges: the walls from the maps alone")
    args = ap.parse_args(argv)
    import cv2

    from popup_cli.bundle import read_bundle
    from popup_cli.errors import PopupError
    from popup_cli.fit import fit_bundle
    from popup_cli.layout import layout_bundle, polygon_iou
    from popup_cli.polygon import polygon_area
    from popup_cli.predict import load_model, predict_bundle
    from popup_cli.segment import segment_bundle
    from popup_cli.train.data import layout_targets

    model = load_model(args.model)
    files = sorted(Path(args.data).glob("*.npz"))[-args.count:]
    rows = {"boundary": [], "depth": [], "both": []}
    lat_err = []
    import tempfile
    tmp = Path(tempfile.mkdtemp(prefix="popup-bench-")) / "scene.png"
    for f in files:
        truth = read_bundle(f)
        s = truth.meta["synth"]
        plan = np.asarray(s["floor_plan"], float)
        cv2.imwrite(str(tmp), truth["rgb"][..., ::-1])
        b = predict_bundle(tmp, model=model, align=False)
        segment_bundle(b)
        fit_bundle(b, rng=0)
        if "layout_boundary" in b.meta:
            lb = b.meta["layout_boundary"]
            want = layout_targets(truth.meta, len(lb["floor_lat"]))
            lat_err.append(np.degrees(np.abs(np.array([lb["floor_lat"], lb["ceiling_lat"]])
                                             - want)))
        for cols in rows:
            if cols != "depth" and "layout_boundary" not in b.meta:
                continue
            c = type(b)(dict(b.arrays), {**b.meta})
            try:
                lay = layout_bundle(c, camera_height=s["camera_height"], columns=cols,
                                    edges=args.edges)
                rows[cols].append((polygon_iou(np.array(lay["polygon"]), plan),
                                   lay["area"] / polygon_area(plan)))
            except PopupError:
                rows[cols].append((0.0, 0.0))
    print(f"model: {model.name} ({model.path.name}), {len(files)} held-out scenes of "
          f"{args.data}")
    print()
    print("| walls from | 2D IoU median | mean | area ratio median | scenes |")
    print("|---|---:|---:|---:|---:|")
    for cols, r in rows.items():
        if not r:
            continue
        iou = [a for a, _ in r]
        area = [b for _, b in r]
        print(f"| {cols} | {statistics.median(iou):.3f} | {np.mean(iou):.3f} | "
              f"{statistics.median(area):.3f} | {len(r)} |")
    if lat_err:
        e = np.concatenate(lat_err, axis=1)
        print()
        print(f"network boundary error: floor {np.nanmean(e[0]):.2f}° mean "
              f"({np.nanmedian(e[0]):.2f}° median), ceiling {np.nanmean(e[1]):.2f}° mean "
              f"({np.nanmedian(e[1]):.2f}° median; flat ceilings)")


if __name__ == "__main__":
    main()
