"""popup predict: depth, normals and boundary map from a panorama (ONNX Runtime)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import (Debug, ModelPath, Normals, Output, RunSize, Views,
                                        WorkSize)
from popup_cli.commands.runner import check_option, say, stage
from popup_cli.constants import VIEWS


def predict(
    pano: Annotated[str, typer.Argument(help="Panorama (JPEG/PNG, 8/16-bit, grey or RGBA, 2:1).")],
    output: Output = None,
    model: ModelPath = None,
    size: WorkSize = None,
    run_size: RunSize = None,
    normals: Normals = "auto",
    views: Views = VIEWS,
    threads: Annotated[Optional[int], typer.Option(
        "--threads", help="ONNX Runtime threads (default: all cores).", show_default=False)]
    = None,
    no_align: Annotated[bool, typer.Option(
        "--no-align", help="Do not level the panorama first (popup align); the bundle "
                           "stays in the camera's own frame.")] = False,
    debug: Debug = False,
):
    """Predict depth, surface normals and the plane-boundary map with the
    network and write a scene bundle. With no -o and a terminal on stdout it
    writes PANO.popup.npz beside the input.

    Example: popup predict room.jpg | popup segment | popup fit | popup mesh -o room.glb
    """
    import sys
    from pathlib import Path

    with stage("predict", debug):
        check_option("--threads", threads, low=1, high=1024)
        from popup_cli.bundle import write_bundle
        from popup_cli.fileio import is_stream
        from popup_cli.maps import parse_size
        from popup_cli.predict import check_views, load_model, predict_bundle
        check_views(views, "--views")

        target = output
        if is_stream(output) and sys.stdout.isatty():
            target = str(Path(pano).with_suffix("")) + ".popup.npz"
        m = load_model(model, threads)
        bundle = predict_bundle(pano, model=m, size=parse_size(size) if size else None,
                                run_size=parse_size(run_size) if run_size else None,
                                normals=normals, align=not no_align, views=views,
                                warn=lambda line: say("predict", f"warning: {line}"))
        write_bundle(bundle, target)
        h, w = bundle.shape
        say("predict", f"{Path(pano).name} → {target or 'stdout'} ({h}x{w}, model {m.name})")
