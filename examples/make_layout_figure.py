"""The README's room-layout figures: docs/layout_real.png, the EVL room from camera
B (../shared/real-panos, 1.535 m above the floor) through the shipped model and
``predict | segment | fit | layout --camera-height 1.535``: the floor plan, and the
shell mesh from above with its ceiling cut away, grey-shaded (the photograph is not
in the repository, so neither are its colours); and docs/plans_real.png, the plans of
all six real photos (in camera heights; the EVL room's three cameras in metres).

    python examples/make_layout_figure.py [--real ../shared/real-panos] [--out docs]
"""

import argparse
import dataclasses
from pathlib import Path

import cv2
import numpy as np

from popup_cli.fit import fit_bundle
from popup_cli.layout import layout_bundle, plan_png, shell_mesh
from popup_cli.predict import predict_bundle
from popup_cli.render import render_mesh
from popup_cli.segment import segment_bundle

HERE = Path(__file__).resolve().parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--real", default=str(HERE.parents[1] / "shared" / "real-panos"))
    ap.add_argument("--out", default=str(HERE.parent / "docs"))
    args = ap.parse_args()
    b = predict_bundle(Path(args.real) / "EVL_360_B.jpg")
    segment_bundle(b)
    fit_bundle(b, rng=0)
    lay = layout_bundle(b, camera_height=1.535)
    plan = cv2.imdecode(np.frombuffer(plan_png(lay, "EVL_360_B (camera 1.535 m)"), np.uint8),
                        cv2.IMREAD_COLOR)
    mesh = shell_mesh(lay)
    cy = lay["ceiling_y"]
    span = float(np.ptp(np.asarray(lay["polygon"]), axis=0).max())
    eye = np.array([0.6 * span, cy + 1.6 * span, 1.0 * span])
    # a dollhouse: no ceiling, and no wall whose inside faces away from the eye
    tri = mesh.vertices[mesh.faces].astype(np.float64)
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    facing = np.einsum("ij,ij->i", nrm, eye - tri.mean(1)) > 0
    keep = facing & ~np.all(np.isclose(tri[..., 1], cy), axis=1)
    mesh = dataclasses.replace(mesh, faces=mesh.faces[keep])
    view = render_mesh(mesh, eye, np.array([0.0, lay["floor_y"], 0.0]), width=800, height=920,
                       fov_deg=55.0, background=(255, 255, 255))
    sheet = np.hstack([plan, view[..., ::-1]])
    Path(args.out).mkdir(parents=True, exist_ok=True)
    out = Path(args.out) / "layout_real.png"
    if not cv2.imwrite(str(out), sheet):
        raise SystemExit(f"could not write {out}")
    print(f"wrote {out}")
    heights = {"EVL_360_B.jpg": 1.535, "EVL_360_C.jpg": 1.585}  # camera_data.txt
    plans = []
    for name in ("0001_rgb.jpg", "EVL_360_A.jpg", "EVL_360_B.jpg", "EVL_360_C.jpg",
                 "demo_aligned_rgb.png", "pano_asmasuxybohhcj.png"):
        b = predict_bundle(Path(args.real) / name)
        segment_bundle(b)
        fit_bundle(b, rng=0)
        lay = layout_bundle(b, camera_height=heights.get(name))
        png = plan_png(lay, name)
        plans.append(cv2.resize(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR),
                                (640, 368), interpolation=cv2.INTER_AREA))
    out = Path(args.out) / "plans_real.png"
    if not cv2.imwrite(str(out), np.vstack([np.hstack(plans[:3]), np.hstack(plans[3:])])):
        raise SystemExit(f"could not write {out}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
