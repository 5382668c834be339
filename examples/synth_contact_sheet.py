"""A contact sheet of 16 random `popup synth` scenes (docs/synth_contact_sheet.png).

    python examples/synth_contact_sheet.py [--seed 2026] [-o docs/synth_contact_sheet.png]
"""

import argparse
from pathlib import Path

import cv2
import numpy as np

from popup_cli.synth import synth_scene

HERE = Path(__file__).resolve().parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("-o", "--output", default=str(HERE.parent / "docs" / "synth_contact_sheet.png"))
    args = ap.parse_args()
    tiles = []
    for i in range(16):
        b = synth_scene(args.seed, i, size=(256, 512))
        img = cv2.resize(b["rgb"], (384, 192), interpolation=cv2.INTER_AREA)
        m = b.meta["synth"]
        text = f"{i}: {m['plan']}, {m['walls']} walls, {m['ceiling']}"
        cv2.putText(img, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 2)
        cv2.putText(img, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
        tiles.append(img)
    sheet = np.vstack([np.hstack(tiles[r * 4:(r + 1) * 4]) for r in range(4)])
    cv2.imwrite(args.output, sheet[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
