"""Render the example chain's result to a PNG contact sheet (docs/example_chain.png).

Rows: the input (RGB, noisy depth, boundary map with gaps), the result (plane
segmentation over the RGB, popped-up depth, its error against the exact room),
and renders of the mesh from inside the room and from above, coloured by the
panorama and by plane.

    python examples/render_example.py [BUNDLE] [-o docs/example_chain.png]
"""

import argparse
from pathlib import Path

import cv2
import numpy as np

from popup_cli.analytic import analytic_room
from popup_cli.bundle import read_bundle
from popup_cli.mesh import Mesh, build_mesh, plane_palette
from popup_cli.render import render_mesh

HERE = Path(__file__).resolve().parent


def colorize(x, lo, hi, cmap=cv2.COLORMAP_VIRIDIS):
    t = np.clip((x - lo) / (hi - lo), 0, 1)
    return cv2.applyColorMap((t * 255).astype(np.uint8), cmap)[..., ::-1]


def label(img, text):
    img = img.copy()
    cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 2)
    cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    return img


def no_ceiling(mesh):
    keep = (mesh.vertices[mesh.faces][:, :, 1] < 0.2).all(axis=1)
    return Mesh(mesh.vertices, mesh.faces[keep], mesh.colors, mesh.labels)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bundle", nargs="?", default="out/room.popup.npz")
    ap.add_argument("-o", "--output", default=str(HERE.parent / "docs" / "example_chain.png"))
    args = ap.parse_args()
    b = read_bundle(args.bundle)
    truth = analytic_room(256, seed=7)["depth"]
    scale = b.meta.get("scale", {}).get("factor", 1.0)
    rgb, depth, pd, lab = b["rgb"], b["depth"], b["plane_depth"], b["labels"]
    seg = (0.45 * rgb + 0.55 * plane_palette(int(lab.max()))[lab]).astype(np.uint8)
    hi = float(np.percentile(depth, 99))
    row1 = [label(rgb, "rgb"), label(colorize(depth, 0, hi), "input depth (2% noise)"),
            label(colorize(b["boundary"], 0, float(b["boundary"].max())), "boundary (12 gaps)")]
    err = np.abs(pd / scale - truth) * 100
    row2 = [label(seg, "plane segments"), label(colorize(pd, 0, hi), "popped-up depth"),
            label(colorize(err, 0, 5, cv2.COLORMAP_INFERNO), "|error| 0..5 cm")]
    kw = dict(labels=lab, planes=b["planes"], rgb=rgb)
    views = []
    for color in ("rgb", "planes"):
        m = build_mesh(pd, color=color, **kw)
        views.append(render_mesh(m, (0, 0, 0), (0.3, -0.35, -1), width=512, height=256))
        views.append(render_mesh(no_ceiling(m), (0, 7, 0.01), (0, 0, 0), width=512, height=256,
                                 fov_deg=60))
    row3 = [label(views[0], "mesh, inside"), label(views[2], "mesh by plane, inside"),
            label(views[1], "from above (ceiling cut)")]
    sheet = np.vstack([np.hstack(r) for r in (row1, row2, row3)])
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(args.output, sheet[..., ::-1])
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
