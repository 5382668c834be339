"""popup preview: a contact sheet of a bundle (maps, segments, mesh renders)."""

from __future__ import annotations

from typing import Annotated

import typer

from popup_cli.commands.options import Debug, Input, Output
from popup_cli.commands.runner import check_option, say, stage


def preview(
    input: Input = "-",
    output: Output = None,
    width: Annotated[int, typer.Option(
        "--width", help="Width of each of the 3×3 panels in pixels.", min=64)] = 512,
    no_photo: Annotated[bool, typer.Option(
        "--no-photo", help="Leave the photograph out (grey instead of the RGB).")] = False,
    debug: Debug = False,
):
    """Render a PNG contact sheet: RGB, depth with a scale bar in metres,
    normals, boundary map, plane segments over the RGB, popped-up depth, and
    renders of the mesh from inside and from above (Open3D ray casting; no GPU
    or display needed). Works on a bundle from any stage.

    Example: popup preview fitted.npz -o preview.png
    """
    with stage("preview", debug):
        check_option("--width", width, low=64, high=4096)
        from popup_cli.bundle import read_bundle
        from popup_cli.fileio import check_binary_target, write_output
        from popup_cli.preview import preview_png

        check_binary_target(output, "PNG")
        bundle = read_bundle(input)
        write_output(preview_png(bundle, width=width, photo=not no_photo), output, "PNG")
        say("preview", f"{bundle.meta.get('source') or 'bundle'} → {output or 'stdout'}")
