"""popup segment: plane segments from the boundary map."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import Debug, Input, MinArea, Output
from popup_cli.commands.runner import check_option, say, stage
from popup_cli.constants import MIN_AREA


def segment(
    input: Input = "-",
    output: Output = None,
    min_area: MinArea = MIN_AREA,
    no_fill: Annotated[bool, typer.Option(
        "--no-fill", help="Leave boundary pixels unlabelled (the paper's 'fat edges').")] = False,
    threshold: Annotated[Optional[float], typer.Option(
        "--threshold", help="Fixed boundary threshold (1/m) instead of Otsu's.",
        show_default=False)] = None,
    normals: Annotated[str, typer.Option(
        "--normals", help="off: segments from the boundary map alone (the paper's); auto: "
                          "also split them by orientation (floor, ceiling, walls along ±x, "
                          "±z) when the bundle is aligned to a Manhattan frame; manhattan: "
                          "always (the bundle must be in one).")] = "off",
    debug: Debug = False,
):
    """Segment planes: Otsu threshold on the boundary map, connected components
    (wrapping at ±180°), small segments dropped, edges filled by watershed.

    Writes 'labels' (0 = no plane). Pixels with unknown depth get label 0.

    Example: popup segment scene.npz -o segmented.npz
    """
    from popup_cli.bundle import read_bundle, write_bundle
    from popup_cli.fileio import check_binary_target
    from popup_cli.segment import segment_bundle

    with stage("segment", debug):
        check_option("--threshold", threshold, low=0, low_open=True)
        check_binary_target(output)
        bundle = read_bundle(input)
        info = segment_bundle(bundle, min_area=min_area, fill=not no_fill, threshold=threshold,
                              normals=normals)
        write_bundle(bundle, output)
        say("segment", f"{info['n_segments']} segments (threshold "
                       f"{info['threshold'] if info['threshold'] is None else round(info['threshold'], 4)}, "
                       f"{info['n_dropped']} small dropped)")
