"""popup derive: normals and the plane-boundary map from depth alone."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import Debug, Input, Output
from popup_cli.commands.runner import check_option, say, stage


def derive(
    input: Input = "-",
    output: Output = None,
    normals: Annotated[str, typer.Option(
        "--normals", help="image: smoothed differences of back-projected points (fast); "
                          "mesh: the paper's icosphere mesh.")] = "image",
    window: Annotated[Optional[int], typer.Option(
        "--window", help="Odd side (pixels) of the curvature fit; default from the width "
                         "and the estimated depth noise.", show_default=False)] = None,
    smooth: Annotated[Optional[int], typer.Option(
        "--smooth", help="Odd side (pixels) of the point smoothing before image normals; "
                         "default from the estimated noise.", show_default=False)] = None,
    keep_normals: Annotated[bool, typer.Option(
        "--keep-normals", help="Keep the bundle's own normals; write only the boundary.")]
    = False,
    debug: Debug = False,
):
    """Derive normals and principal curvature from 'depth' (paper §4.1): writes
    'normals' and 'boundary' = ‖(κ1, κ2)‖ in 1/m.

    Example: popup import --depth scan.exr | popup derive -o with_gt.npz
    """
    from popup_cli.bundle import read_bundle, write_bundle
    from popup_cli.derive import derive_bundle
    from popup_cli.fileio import check_binary_target

    with stage("derive", debug):
        check_option("--window", window, low=3, high=255, odd=True)
        check_option("--smooth", smooth, low=1, high=255, odd=True)
        check_binary_target(output)
        bundle = read_bundle(input)
        res = derive_bundle(bundle, normals=normals, window=window, smooth=smooth,
                            keep_normals=keep_normals)
        write_bundle(bundle, output)
        say("derive", f"normals ({res.params['normals']}) and boundary (smooth "
                      f"{res.params['smooth']}, window {res.params['window']})")
