"""Checkpoint tools of the training recipe (models/train_shipped.sh).

    python models/checkpoint_tools.py slim RUN/last.pt OUT.pt
        the checkpoint of a finished run without its optimizer state (a third of the
        size: models/checkpoints/ keeps finished stages so, within its 20 MB);
    python models/checkpoint_tools.py interpolate A.pt B.pt ALPHA OUT.pt
        the weights (1 - ALPHA)·A + ALPHA·B (WiSE-FT: a fine-tune pulled back towards
        the network it started from; popup-small v5 is v4 and its fine-tune at 0.3).
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("slim")
    s.add_argument("checkpoint")
    s.add_argument("out")
    i = sub.add_parser("interpolate")
    i.add_argument("a")
    i.add_argument("b")
    i.add_argument("alpha", type=float)
    i.add_argument("out")
    args = ap.parse_args(argv)
    from popup_cli.errors import PopupError
    from popup_cli.train.loop import interpolate_checkpoints, slim_checkpoint
    try:
        if args.cmd == "slim":
            slim_checkpoint(args.checkpoint, args.out)
        else:
            interpolate_checkpoints(args.a, args.b, args.alpha, args.out)
    except PopupError as exc:
        print(f"checkpoint_tools: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
