"""popup align: level a panorama or a bundle from its vanishing points (DESIGN.md §7)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import Debug, Output
from popup_cli.commands.runner import say, stage


def align(
    input: Annotated[str, typer.Argument(
        help="Equirectangular image (JPEG/PNG, any 2:1 size) or bundle (.npz); '-' or "
             "absent reads a bundle from stdin.", show_default=False)] = "-",
    output: Output = None,
    json_out: Annotated[Optional[str], typer.Option(
        "--json", help="Write the alignment (rotation, vanishing points, manhattan, lines) "
                       "as JSON here.", show_default=False)] = None,
    debug: Debug = False,
):
    """Find gravity and the room's wall directions from the image's straight
    lines and resample it so that +y is up and the dominant walls face x or z
    (the smallest yaw change). An image gives an image (PNG or JPEG by the
    extension of -o), a bundle a bundle with every map resampled and
    meta['align'] recorded. With too few lines the input is left as it is, with
    a warning.

    Example: popup align pano.jpg -o level.jpg --json align.json
    """
    import json
    import sys
    from pathlib import Path

    with stage("align", debug):
        from popup_cli.errors import InputError
        from popup_cli.fileio import atomic_write, check_binary_target, check_output_path, \
            is_stream, write_output

        check_binary_target(output, "output")
        if json_out:
            check_output_path(json_out)
        data_is_bundle = is_stream(input) or Path(input).suffix.lower() == ".npz"
        if data_is_bundle:
            from popup_cli.align import align_bundle
            from popup_cli.bundle import read_bundle, write_bundle
            bundle = read_bundle(input)
            info = align_bundle(bundle)
            result = bundle
        else:
            from popup_cli.align import align_panorama
            from popup_cli.maps import read_image_rgb
            if is_stream(output):
                raise InputError("an aligned image needs -o FILE.png or -o FILE.jpg")
            ext = Path(output).suffix.lower()
            if ext not in (".png", ".jpg", ".jpeg"):
                raise InputError(f"cannot tell the image format from {output!r}: use -o "
                                 f"FILE.png or FILE.jpg")
            image = read_image_rgb(input)
            aligned, _, info = align_panorama(image)
            result = aligned
        if not info.aligned:
            say("align", f"warning: not aligned ({info.reason}); left as it is")
        if json_out:
            atomic_write(json_out, (json.dumps(info.meta(), indent=1) + "\n").encode())
        if data_is_bundle:
            write_bundle(result, output)
        else:
            import cv2
            params = [cv2.IMWRITE_JPEG_QUALITY, 95] if ext != ".png" else []
            ok, buf = cv2.imencode(ext, result[..., ::-1], params)
            write_output(buf.tobytes(), output, "image")
        if info.aligned:
            import numpy as np
            r = info.rotation
            tilt = float(np.degrees(np.arccos(np.clip(r[1, 1], -1, 1))))
            yaw = float(np.degrees(np.arctan2(r[0, 2], r[0, 0])))
            say("align", f"{info.lines} lines, {'Manhattan' if info.manhattan else 'Atlanta'}"
                         f" frame: tilt {tilt:.2f}°, yaw {yaw:+.2f}° "
                         f"(residual {info.residual_deg:.2f}°)")
        del sys
