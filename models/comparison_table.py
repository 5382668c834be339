"""The model card's comparison table from the runs of models/train_comparison.sh.

For each run: export its last checkpoint to ONNX, score it on the 200 held-out
scenes with models/evaluate_model.py at the training size (``--run-size``, default
128x256, the budget of v2's recipe; 64x128 for the small-scale table of v1's time),
and print one markdown table: depth (network), normals (predicted, and derived from
the predicted depth), and plane metrics after segment | fit with the derived normals
for every run (the baseline trains no normals, so the planes compare the depth
alone). The plane-aware RGB row is the shipped recipe's own run (v2): its checkpoint
is ``--plane-aware-rgb`` (default models/checkpoints/popup-small-v2.last.pt) unless
RUNS_DIR has that run.

    python models/comparison_table.py RUNS_DIR DATA_DIR [--run-size 128x256]
        [--out RUNS_DIR/table.md]
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

RUNS = [("plane-aware_latlon", "plane-aware (eqs. 1–6)", "RGB + lat + lon"),
        ("baseline_latlon", "OmniDepth baseline (L2 + smoothness)", "RGB + lat + lon"),
        ("plane-aware_rgb", "plane-aware (eqs. 1–6)", "RGB only"),
        ("baseline_rgb", "OmniDepth baseline (L2 + smoothness)", "RGB only"),
        ("plane-aware_lat", "plane-aware (eqs. 1–6)", "RGB + lat")]


def score(run, data, run_size, checkpoint=None):
    """Scores of ``checkpoint`` (default RUN/last.pt), cached under RUN/eval-SIZE."""
    run.mkdir(parents=True, exist_ok=True)
    onnx = run / "model.onnx"
    if not onnx.exists():
        subprocess.run(["popup", "export-onnx", str(checkpoint or run / "last.pt"), "-o",
                        str(onnx), "--name", run.name], check=True)
    scores = run / f"eval-{run_size}" / "scores.json"
    if not scores.exists():
        subprocess.run([sys.executable, str(Path(__file__).with_name("evaluate_model.py")),
                        str(onnx), str(data), "--out", str(scores.parent),
                        "--run-size", run_size, "--normals", "depth"], check=True,
                       stdout=subprocess.DEVNULL)
    return json.loads(scores.read_text())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", type=Path)
    ap.add_argument("data", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--run-size", default="128x256")
    ap.add_argument("--plane-aware-rgb", type=Path, default=Path(__file__).parent /
                    "checkpoints" / "popup-small-v2.last.pt")
    ap.add_argument("--plane-aware-rgb-history", type=Path, default=Path(__file__).parent /
                    "checkpoints" / "popup-small-v2.history.json")
    args = ap.parse_args()
    head = ("| loss | input | steps | AbsRel ↓ | RMS ↓ | δ<1.25 ↑ | normals mean° ↓ (predicted) "
            "| within 15° ↑ | normals mean° ↓ (from depth) | planes after fit: RI ↑ | VOI ↓ "
            "| SC ↑ |")
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, loss, chans in RUNS:
        run = args.runs / name
        checkpoint, history = None, run / "history.json"
        if name == "plane-aware_rgb" and not (run / "done").exists() and \
                args.plane_aware_rgb.exists():
            checkpoint, history = args.plane_aware_rgb, args.plane_aware_rgb_history
        elif not (run / "done").exists():
            lines.append(f"| {loss} | {chans} | not run | | | | | | | | | |")
            continue
        s = score(run, args.data, args.run_size, checkpoint)
        hist = json.loads(history.read_text())
        d, n = s["depth"]["depth"], s["depth"].get("normals", {})
        dn = s["depth"].get("normals_used", {})
        pl = s["depth"].get("planes", {})
        pred_n = "n/a (not trained)" if name.startswith("baseline") else \
            f"{n.get('mean_deg', float('nan')):.1f}"
        within = "n/a" if name.startswith("baseline") else f"{n.get('within_15', 0):.2f}"
        lines.append(f"| {loss} | {chans} | {hist[-1]['step']} | {d['abs_rel']:.3f} | "
                     f"{d['rms_lin']:.3f} | {d['delta1']:.3f} | {pred_n} | {within} | "
                     f"{dn.get('mean_deg', float('nan')):.1f} | {pl.get('ri', float('nan')):.3f} | "
                     f"{pl.get('voi', float('nan')):.2f} | {pl.get('sc', float('nan')):.3f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
