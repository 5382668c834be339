"""Score a model on held-out synthetic scenes, as in the model card.

For each held-out bundle: predict (the model, at the bundle's size, from its
RGB), then segment | fit; then popup eval's figures for the network's depth,
the popped-up depth, predicted vs derived normals, and the plane metrics.

    python models/evaluate_model.py MODEL.onnx DATA_DIR [--count 200] [--out DIR]
        [--run-size HxW]   (run the network at HxW, e.g. its training size, and
                            upsample its maps to the bundles' size)
    python models/evaluate_model.py MODEL.onnx analytic:HxW [--count 60] [--out DIR]
        (scenes from another renderer than popup synth: the analytic rooms, flat-shaded
         with stripes and posters, seeds 1000.., at HxW)
"""

import argparse
import json
from pathlib import Path

from popup_cli.bundle import Bundle, new_meta, read_bundle, write_bundle
from popup_cli.evaluate import evaluate
from popup_cli.fit import fit_planes
from popup_cli.predict import Model, normals_source, predict_maps
from popup_cli.segment import segment_planes


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("data")
    ap.add_argument("--count", type=int, default=200, help="the last COUNT bundles (held out)")
    ap.add_argument("--out", type=Path, default=Path("runs/eval"))
    ap.add_argument("--run-size", default=None, help="HxW the network runs at")
    ap.add_argument("--normals", default="auto", help="normals segment | fit uses: auto, "
                    "network or depth (the scored 'predicted' normals are the network's)")
    args = ap.parse_args()
    model = Model(args.model)
    run_size = tuple(int(v) for v in args.run_size.split("x")) if args.run_size else None
    if args.data.startswith("analytic:"):
        from popup_cli.analytic import analytic_room
        ah = int(args.data.split(":")[1].split("x")[0])
        files = [(f"analytic_{1000 + i}.npz", lambda i=i: analytic_room(ah, seed=1000 + i))
                 for i in range(args.count)]
    else:
        files = [(f.name, lambda f=f: read_bundle(f))
                 for f in sorted(Path(args.data).glob("*.npz"))[-args.count:]]
    pred_dir = args.out / "pred"
    pred_dir.mkdir(parents=True, exist_ok=True)
    pairs, used = [], []
    for name, load in files:
        gt = load()
        depth, normals, boundary = predict_maps(model, gt["rgb"], size=gt.shape,
                                                run_size=run_size)
        fit_normals = normals
        if normals_source(model, args.normals) == "depth":  # what popup predict gives
            fit_normals = predict_maps(model, gt["rgb"], size=gt.shape, run_size=run_size,
                                       normals="depth")[1]
        labels, _ = segment_planes(boundary, valid=depth > 0)
        res = fit_planes(depth, fit_normals, labels)
        b = Bundle({"rgb": gt["rgb"], "depth": depth, "normals": normals, "boundary": boundary,
                    "labels": res.labels, "planes": res.planes,
                    "plane_depth": res.plane_depth}, new_meta(name))
        write_bundle(b, pred_dir / name)
        pairs.append((name, b, gt))
        used.append((name, Bundle({"depth": depth, "normals": fit_normals},
                                    new_meta(name)), gt))
    out = {}
    for use in ("depth", "plane_depth"):
        r = evaluate(pairs, use=use, derived=(use == "depth"))
        out[use] = {k: v for k, v in r.items() if k != "per_image"}
    # the normals segment | fit used (the network's, or derived as popup predict does)
    out["depth"]["normals_used"] = evaluate(used)["normals"]
    (args.out / "scores.json").write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
