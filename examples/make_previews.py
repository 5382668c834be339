"""The README's preview contact sheets (docs/previews_synth.jpg, docs/previews_real.jpg).

Synthetic: three held-out `popup synth` scenes (seed 7), each twice side by
side: left, `popup run` with the shipped model; right, the scene's exact maps
through segment | fit (what the geometry does with a perfect network).
Real: `popup run --no-photo` on the photos in ../shared/real-panos (the sheets
leave the photographs out; the photos themselves stay out of the repository).

    python examples/make_previews.py [--real ../shared/real-panos] [--out docs]
"""

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

from popup_cli.batch import RunOptions, run_batch
from popup_cli.bundle import Bundle, new_meta, read_bundle
from popup_cli.fit import fit_bundle
from popup_cli.preview import preview_sheet
from popup_cli.segment import segment_bundle
from popup_cli.synth import synth_scene

HERE = Path(__file__).resolve().parent
WIDTH = 256  # panel width in the README sheets


def caption(img, text):
    bar = np.full((22, img.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([bar, img])


def synth_sheets(tmp):
    folder = tmp / "synth"
    folder.mkdir()
    truths = []
    for i in range(3):
        gt = synth_scene(7, 10 + i, size=(256, 512))
        name = f"synth_seed7_{10 + i}"
        cv2.imwrite(str(folder / f"{name}.png"), gt["rgb"][..., ::-1])
        truths.append((name, gt))
    run_batch([folder], tmp / "synth_out", RunOptions(), jobs=2)
    rows = []
    for name, gt in truths:
        pred = read_bundle(tmp / "synth_out" / name / "bundle.npz")
        left = caption(preview_sheet(pred, width=WIDTH), f"{name}: shipped model, popup run")
        b = Bundle({k: gt[k] for k in ("rgb", "depth", "normals", "boundary")},
                   new_meta(f"{name} (exact maps)"))
        segment_bundle(b)
        fit_bundle(b)
        right = caption(preview_sheet(b, width=WIDTH),
                        f"{name}: exact maps through segment | fit")
        rows.append(np.hstack([left, np.full((left.shape[0], 8, 3), 255, np.uint8), right]))
    return np.vstack(rows)


def real_sheets(tmp, real):
    out = tmp / "real_out"
    run_batch([real], out, RunOptions(photo=False, camera_height=1.6), jobs=2)
    sheets = []
    for png in sorted(out.glob("*/preview.png")):
        b = read_bundle(png.parent / "bundle.npz")
        sheets.append(caption(preview_sheet(b, width=WIDTH, photo=False),
                              f"{png.parent.name}: shipped model, popup run --no-photo"))
    if len(sheets) % 2:
        sheets.append(np.full_like(sheets[0], 255))
    gap = np.full((sheets[0].shape[0], 8, 3), 255, np.uint8)
    return np.vstack([np.hstack([sheets[i], gap, sheets[i + 1]])
                      for i in range(0, len(sheets), 2)])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--real", type=Path, default=HERE.parent.parent / "shared" / "real-panos")
    ap.add_argument("--out", type=Path, default=HERE.parent / "docs")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cv2.imwrite(str(args.out / "previews_synth.jpg"), synth_sheets(tmp)[..., ::-1],
                    [cv2.IMWRITE_JPEG_QUALITY, 85])
        print(f"wrote {args.out / 'previews_synth.jpg'}")
        if args.real.is_dir():
            cv2.imwrite(str(args.out / "previews_real.jpg"), real_sheets(tmp, args.real)[..., ::-1],
                        [cv2.IMWRITE_JPEG_QUALITY, 85])
            print(f"wrote {args.out / 'previews_real.jpg'}")
        else:
            print(f"no {args.real}: skipped the real photos")


if __name__ == "__main__":
    main()
