"""popup layout: the room shell and a floor plan from a fitted bundle (DESIGN.md §8)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import Debug, Input, Output
from popup_cli.commands.runner import check_option, say, stage


def layout(
    input: Input = "-",
    output: Output = None,
    json_out: Annotated[Optional[str], typer.Option(
        "--json", help="Write meta['layout'] (DESIGN.md §8) as JSON here.",
        show_default=False)] = None,
    plan: Annotated[Optional[str], typer.Option(
        "--plan", help="Write the floor plan here: .svg or .png (walls that neither their "
        "foot nor their ceiling edge in the photo confirms are dashed).",
        show_default=False)] = None,
    camera_height: Annotated[Optional[float], typer.Option(
        "--camera-height", help="Metres from the floor to the camera: lengths in metres "
                                "(else in camera heights).", show_default=False)] = None,
    manhattan: Annotated[bool, typer.Option(
        "--manhattan", help="Every wall along x or z (right angles).")] = False,
    atlanta: Annotated[bool, typer.Option(
        "--atlanta", help="Vertical walls at any angles (no snapping).")] = False,
    columns: Annotated[str, typer.Option(
        "--columns", help="Evidence for the walls: boundary (the network's room shell "
                          "per column, from a model with a 'layout' output), depth (the "
                          "fitted planes and the network's depth), both (the two "
                          "fused), auto (both when the bundle has a boundary, else "
                          "depth).")] = "auto",
    edges: Annotated[bool, typer.Option(
        "--edges/--no-edges", help="Move the walls onto the image's floor and ceiling "
                                   "edges where both agree, and drop short jogs "
                                   "under one straight ceiling edge: the photo's line "
                                   "segments that predict kept, else those of the "
                                   "bundle's RGB (--no-edges: the depth's distances "
                                   "alone).")] = True,
    debug: Debug = False,
):
    """The room shell: floor, ceiling and the walls as one closed polygon around
    the camera, from a fitted bundle (aligned by popup predict). Adds
    'layout_depth' and meta['layout']. By default, when the image's lines vanish
    along both axes of the aligned frame, the walls follow the image's vanishing
    directions (right angles in a Manhattan room) and views through doorways
    are bridged.

    Example: popup predict room.jpg | popup segment | popup fit | popup layout
    --camera-height 1.6 --json room.json --plan room.svg -o room.npz
    """
    import json
    from pathlib import Path

    with stage("layout", debug):
        from popup_cli.bundle import read_bundle, write_bundle
        from popup_cli.errors import InputError
        from popup_cli.fileio import atomic_write, check_binary_target, check_output_path
        from popup_cli.layout import layout_bundle, plan_legend, plan_png, plan_svg

        check_option("--camera-height", camera_height, low=0, low_open=True, high=1000)
        if manhattan and atlanta:
            raise InputError("--manhattan and --atlanta exclude each other")
        from popup_cli.layout import COLUMNS
        if columns not in COLUMNS:
            raise InputError(f"--columns must be one of {', '.join(COLUMNS)}, got {columns!r}")
        if plan and Path(plan).suffix.lower() not in (".svg", ".png"):
            raise InputError(f"--plan must end in .svg or .png, got {plan!r}")
        for target in (json_out, plan):
            if target:
                check_output_path(target)
        import sys

        # the bundle goes on down a pipe (DESIGN §5); on a terminal with --json or
        # --plan the files are the result and no bundle is written
        write_bundle_too = output is not None or not sys.stdout.isatty() or \
            not (json_out or plan)
        if write_bundle_too:
            check_binary_target(output)
        bundle = read_bundle(input)
        mode = "manhattan" if manhattan else "atlanta" if atlanta else "auto"
        lay = layout_bundle(bundle, camera_height=camera_height, mode=mode, columns=columns,
                            edges=edges)
        title = bundle.meta.get("source") or ""
        if json_out:
            atomic_write(json_out, (json.dumps(lay, indent=1) + "\n").encode())
        if plan:
            data = plan_svg(lay, title).encode() if plan.lower().endswith(".svg") \
                else plan_png(lay, title)
            atomic_write(plan, data)
        if write_bundle_too:
            write_bundle(bundle, output)
        seen = "" if lay.get("photo_edges") is None else \
            f", {lay['photo_edges']:.0%} of the walls' view on the photo's edges"
        say("layout", f"{len(lay['walls'])} walls, {plan_legend(lay)[0]}, "
                      f"{'right angles' if lay['manhattan'] else 'general angles'}{seen}")
