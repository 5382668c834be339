"""The model card's tables from evaluate_model.py's scores.json and a run's history.json.

    python models/card_tables.py models/popup-small.scores.json models/popup-small.history.json
"""

import json
import sys


def depth_row(name, d):
    return (f"| {name} | {d['abs_rel']:.4f} | {d['sq_rel']:.4f} | {d['rms_lin']:.4f} | "
            f"{d['rms_log']:.4f} | {d['delta1']:.4f} | {d['delta2']:.4f} | {d['delta3']:.4f} |")


def normal_row(name, n):
    return (f"| {name} | {n['mean_deg']:.2f}° | {n['median_deg']:.2f}° | {n['within_7_5']:.4f} | "
            f"{n['within_15']:.4f} | {n['within_30']:.4f} | {n['within_45']:.4f} |")


def main():
    scores = json.load(open(sys.argv[1]))
    hist = json.load(open(sys.argv[2]))
    s = scores["depth"]
    out = ["Depth:", "",
           "| depth map | AbsRel | SqRel | RMSLin | RMSLog | δ<1.25 | δ<1.25² | δ<1.25³ |",
           "|---|---|---|---|---|---|---|---|",
           depth_row("network", s["depth"]),
           depth_row("popped up (`segment \\| fit`)", scores["plane_depth"]["depth"]), "",
           "Normals (the paper's Table 2 rows):", "",
           "| normals | mean | median | <7.5° | <15° | <30° | <45° |",
           "|---|---|---|---|---|---|---|",
           normal_row("predicted", s["normals"]),
           normal_row("derived from the predicted depth (`popup eval --derived`)",
                      s["normals_derived"])]
    if "normals_used" in s:
        out.append(normal_row("used by segment \\| fit (`--normals auto`)", s["normals_used"]))
    out.append("")
    p = s["planes"]
    rp, rx = p["recall_plane"], p["recall_pixel"]
    out.append(f"Planes after `segment | fit` (mean per image): RI {p['ri']:.3f}, VOI "
               f"{p['voi']:.3f}, SC {p['sc']:.3f}; {p['n_planes_gt']:.1f} GT planes vs "
               f"{p['n_planes_pred']:.1f} predicted per image; plane recall "
               f"{rp['0.10']:.2f} / {rp['0.30']:.2f} / {rp['0.60']:.2f} and pixel recall "
               f"{rx['0.10']:.2f} / {rx['0.30']:.2f} / {rx['0.60']:.2f} at 0.10 / 0.30 / 0.60 m.")
    out += ["", "Per epoch (held-out, network depth and normals):", "",
            "| epoch | step | train loss | AbsRel | δ<1.25 | normals mean | <15° | minutes |",
            "|---|---|---|---|---|---|---|---|"]
    for e in hist:
        d, n = e["held_out"]["depth"], e["held_out"]["normals"]
        out.append(f"| {e['epoch']} | {e['step']} | {e['train_loss']:.4f} | {d['abs_rel']:.4f} | "
                   f"{d['delta1']:.3f} | {n['mean_deg']:.2f}° | {n['within_15']:.3f} | "
                   f"{e['wall_s'] / 60:.1f} |")
    print("\n".join(out))


if __name__ == "__main__":
    main()
