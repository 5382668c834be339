"""popup import: a bundle from separate map files."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import Debug, Output
from popup_cli.commands.runner import check_option, say, stage

MapPath = Optional[str]


def import_(
    rgb: Annotated[MapPath, typer.Option("--rgb", help="Colour panorama (JPEG/PNG).",
                                         show_default=False)] = None,
    depth: Annotated[MapPath, typer.Option(
        "--depth", help="Depth (range along the ray): EXR, 16-bit PNG or .npy.",
        show_default=False)] = None,
    depth_scale: Annotated[Optional[float], typer.Option(
        "--depth-scale", help="Metres per stored depth unit (default: 1 for float files, "
                              "0.001 for integer PNG).", show_default=False)] = None,
    normals: Annotated[MapPath, typer.Option(
        "--normals", help="Normals: EXR/.npy (x, y, z) or PNG ((n+1)/2 colouring).",
        show_default=False)] = None,
    boundary: Annotated[MapPath, typer.Option(
        "--boundary", help="Plane-boundary map: PNG, EXR or .npy.", show_default=False)] = None,
    size: Annotated[Optional[str], typer.Option(
        "--size", help="Working size HxW (default: the depth map's size).",
        show_default=False)] = None,
    output: Output = None,
    debug: Debug = False,
):
    """Build a scene bundle from maps made by any network or dataset.

    Example: popup import --rgb pano.jpg --depth depth.exr --normals normals.png
    --boundary boundary.png -o scene.npz
    """
    from popup_cli.bundle import write_bundle
    from popup_cli.exchange import import_maps
    from popup_cli.fileio import check_binary_target
    from popup_cli.maps import parse_size

    with stage("import", debug):
        check_binary_target(output)
        check_option("--depth-scale", depth_scale, low=0, low_open=True)
        work = parse_size(size) if size else None
        bundle = import_maps(rgb=rgb, depth=depth, normals=normals, boundary=boundary,
                             size=work, depth_scale=depth_scale)
        bundle.add_stage("import", {"size": list(bundle.shape), "depth_scale": depth_scale})
        write_bundle(bundle, output)
        h, w = bundle.shape
        say("import", f"{', '.join(sorted(bundle.arrays))} at {h}x{w} → {output or 'stdout'}")
