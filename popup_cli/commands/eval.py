"""popup eval: the paper's metrics and plane metrics, predictions vs ground truth."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import Debug
from popup_cli.commands.runner import check_option, stage


def _table(res):
    """Rich tables of the pooled figures."""
    from rich.table import Table

    tables = []
    t = Table(title=f"depth ({res['protocol']['use']}, {res['protocol']['n_images']} images, "
                    f"GT ≤ {res['protocol']['max_depth_m']:.2f} m, median scaling "
                    f"{'on' if res['protocol']['median_scaling'] else 'off'})")
    keys = ["abs_rel", "sq_rel", "rms_lin", "rms_log", "delta1", "delta2", "delta3", "n_pixels"]
    for k in keys:
        t.add_column(k, justify="right")
    t.add_row(*[f"{res['depth'][k]:.4f}" if k != "n_pixels" else str(res['depth'][k])
                for k in keys])
    tables.append(t)
    for name in ("normals", "normals_derived"):
        if name in res:
            t = Table(title=name)
            for k, v in res[name].items():
                t.add_column(k, justify="right")
            t.add_row(*[f"{v:.4f}" for v in res[name].values()])
            tables.append(t)
    if "planes" in res:
        p = res["planes"]
        t = Table(title="planes (mean per image)")
        for k in ("ri", "voi", "sc", "n_planes_gt", "n_planes_pred"):
            t.add_column(k, justify="right")
        t.add_row(*[f"{p[k]:.4f}" if isinstance(p[k], float) else str(p[k])
                    for k in ("ri", "voi", "sc", "n_planes_gt", "n_planes_pred")])
        tables.append(t)
        t = Table(title="plane recall at depth thresholds (m)")
        t.add_column("")
        for th in p["recall_plane"]:
            t.add_column(th, justify="right")
        t.add_row("plane", *[f"{v:.3f}" for v in p["recall_plane"].values()])
        t.add_row("pixel", *[f"{v:.3f}" for v in p["recall_pixel"].values()])
        tables.append(t)
    return tables


def eval_(
    pred: Annotated[str, typer.Argument(help="Predicted bundle or folder of bundles.")],
    gt: Annotated[str, typer.Option("--gt", help="Ground-truth bundle or folder.")],
    json_out: Annotated[Optional[str], typer.Option(
        "--json", help="Write the figures as JSON here.", show_default=False)] = None,
    csv_out: Annotated[Optional[str], typer.Option(
        "--csv", help="Write per-image figures as CSV here.", show_default=False)] = None,
    max_depth: Annotated[Optional[float], typer.Option(
        "--max-depth", help="T_depth in metres (default: mean + 4.375·std of the GT depths).",
        show_default=False)] = None,
    no_median_scaling: Annotated[bool, typer.Option(
        "--no-median-scaling", help="Score depth as predicted (metric).")] = False,
    use: Annotated[str, typer.Option(
        "--use", help="depth (the network's) or plane_depth (the popped-up depth).")]
    = "depth",
    derived: Annotated[bool, typer.Option(
        "--derived", help="Also score normals derived from the predicted depth.")] = False,
    debug: Debug = False,
):
    """Score predictions against ground truth with the paper's protocol: depth
    (AbsRel, SqRel, RMS, RMSlog, δ<1.25^k) and normal (mean/median angle, share
    within 7.5°/15°/30°/45°) tables, and RI, VOI, SC and plane recall when both
    sides have 'labels'. Folders are matched by file name.

    Example: popup eval predictions/ --gt data/ --json scores.json
    """
    import csv
    import io
    import json
    import sys

    from rich.console import Console

    from popup_cli.evaluate import evaluate, flatten, pair_bundles
    from popup_cli.fileio import atomic_write

    with stage("eval", debug):
        check_option("--max-depth", max_depth, low=0, low_open=True)
        from popup_cli.fileio import check_output_path
        for target in (json_out, csv_out):
            if target:
                check_output_path(target)
        res = evaluate(pair_bundles(pred, gt), max_depth=max_depth,
                       median_scaling=not no_median_scaling, use=use, derived=derived)
        tty = sys.stdout.isatty()
        console = Console(file=sys.stdout if tty else sys.stderr, width=None if tty else 140)
        for t in _table(res):
            console.print(t)
        if json_out:
            atomic_write(json_out, (json.dumps(res, indent=1) + "\n").encode())
        if csv_out:
            rows = [flatten(r) for r in res["per_image"]]
            cols = sorted({k for r in rows for k in r}, key=lambda k: (k != "name", k))
            buf = io.StringIO()
            w = csv.DictWriter(buf, fieldnames=cols)
            w.writeheader()
            w.writerows(rows)
            atomic_write(csv_out, buf.getvalue().encode())
