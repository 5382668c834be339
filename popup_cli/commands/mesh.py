"""popup mesh: the popped-up model on an icosahedral grid, as PLY or GLB."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import Debug, Input, Level, Output
from popup_cli.commands.runner import say, stage
from popup_cli.constants import OCCLUSION_RATIO


def mesh(
    input: Input = "-",
    output: Output = None,
    format: Annotated[Optional[str], typer.Option(
        "--format", help="ply, glb or obj (+ .mtl and, with --texture, .jpg beside it); "
                         "default from the -o extension.",
        show_default=False)] = None,
    level: Level = None,
    keep_occlusions: Annotated[bool, typer.Option(
        "--keep-occlusions", help="Keep triangles across occlusion edges.")] = False,
    no_fill_cracks: Annotated[bool, typer.Option(
        "--no-fill-cracks", help="Cut occlusion faces without repeating them at their far "
                                 "depth (the paper's mesh: the background shows through "
                                 "along outlines).")] = False,
    color: Annotated[str, typer.Option(
        "--color", help="rgb (the panorama) or planes (a colour per plane).")] = "rgb",
    occlusion_ratio: Annotated[float, typer.Option(
        "--occlusion-ratio", help="Depth ratio across a triangle that marks an "
                                  "occlusion edge.")] = OCCLUSION_RATIO,
    texture: Annotated[Optional[str], typer.Option(
        "--texture", help="GLB/OBJ: texture the mesh with this panorama (the photo the "
                          "bundle came from, at its full resolution; turned by the bundle's "
                          "alignment) instead of vertex colours; with --shell each wall, "
                          "the floor and the ceiling get a rectified patch of it in one "
                          "texture atlas.", show_default=False)] = None,
    texture_width: Annotated[Optional[int], typer.Option(
        "--texture-width", help="Cap the texture's width in pixels (default: the photo's).",
        min=64, show_default=False)] = None,
    shell: Annotated[bool, typer.Option(
        "--shell", help="The closed low-poly room of popup layout (floor, ceiling, walls) "
                        "instead of the full popped-up mesh; in the layout's units.")] = False,
    onto_shell: Annotated[Optional[float], typer.Option(
        "--onto-shell", help="After popup layout: pixels within this relative distance "
                             "of the room shell (e.g. 0.1) sit exactly on its floor, "
                             "ceiling and walls; furniture and views through doors keep "
                             "their own depth.", show_default=False)] = None,
    frame: Annotated[str, typer.Option(
        "--frame", help="aligned (the bundle's frame: +y up after popup align) or input "
                        "(rotated back into the camera's own frame).")] = "aligned",
    debug: Debug = False,
):
    """Mesh the popped-up depth: icosphere vertices at their planes' exact
    depths, occlusion edges cut, faces facing the camera.

    Uses 'plane_depth', 'labels' and 'planes' (or just 'depth' before fit).

    Example: popup mesh fitted.npz -o room.glb
    """
    from pathlib import Path

    from popup_cli.bundle import read_bundle
    from popup_cli.errors import InputError
    from popup_cli.fileio import is_stream, write_output
    from popup_cli.mesh import EXPORTERS, export_glb, mesh_bundle

    with stage("mesh", debug):
        if not is_stream(output) and Path(output).is_dir():
            raise InputError(f"output is a folder, not a file: {output}")
        fmt = format or ("" if is_stream(output) else Path(output).suffix.lower().lstrip("."))
        if fmt not in (*EXPORTERS, "obj"):
            raise InputError(f"cannot tell the mesh format from {output or 'stdout'!r}: use "
                             f"-o FILE.ply, -o FILE.glb, -o FILE.obj or --format ply|glb|obj")
        if fmt == "obj" and is_stream(output):
            raise InputError("OBJ is several files (.obj, .mtl, .jpg): use -o FILE.obj")
        from popup_cli.fileio import check_binary_target
        check_binary_target(output, "mesh")
        bundle = read_bundle(input)
        if frame not in ("aligned", "input"):
            raise InputError(f"--frame must be aligned or input, got {frame!r}")
        if shell:
            from popup_cli.layout import check_layout, shell_mesh
            if "layout" not in bundle.meta:
                raise InputError("bundle has no layout (needed by mesh --shell): run popup "
                                 "layout first")
            check_layout(bundle.meta["layout"])
            m = shell_mesh(bundle.meta["layout"], bundle.get("rgb"))
        else:
            m = mesh_bundle(bundle, record=False, level=level,
                            keep_occlusions=keep_occlusions, color=color,
                            occlusion_ratio=occlusion_ratio, fill_cracks=not no_fill_cracks,
                            onto_shell=onto_shell)
        tex = None
        if texture is not None:
            if fmt not in ("glb", "obj"):
                raise InputError("--texture needs a GLB or OBJ output (PLY keeps vertex "
                                 "colours)")
            from popup_cli.maps import read_image_rgb
            from popup_cli.mesh import texture_jpeg, with_texture_coords
            photo = read_image_rgb(texture)
            if "align" in bundle.meta:
                from popup_cli.align import rotate_equirect
                photo = rotate_equirect(photo, bundle.meta["align"]["rotation"])
            if shell:  # large faces: each gets a rectified patch of the photo in an atlas
                from popup_cli.atlas import textured_shell
                m, atlas = textured_shell(bundle.meta["layout"], photo)
                tex = texture_jpeg(atlas, max_width=texture_width)
            else:
                m = with_texture_coords(m)
                tex = texture_jpeg(photo, max_width=texture_width)
        if frame == "input" and "align" in bundle.meta:
            from popup_cli.mesh import to_input_frame
            m = to_input_frame(m, bundle.meta["align"]["rotation"])
        if fmt == "obj":  # .obj, .mtl and .jpg beside it, all written or none
            from popup_cli.commands.export import write_folder_files
            from popup_cli.fileio import atomic_write
            from popup_cli.mesh import export_obj
            target = Path(output)
            write_folder_files(target.parent if str(target.parent) else Path("."),
                               export_obj(m, target.stem, tex), atomic_write)
        else:
            write_output(EXPORTERS[fmt](m) if tex is None else export_glb(m, tex), output,
                         "mesh")
        detail = "the room shell" if shell else \
            f"level {m.info['level']}, {m.info['n_faces_occlusion']} occlusion faces cut"
        say("mesh", f"{m.info['n_vertices']} vertices, {m.info['n_faces']} faces ({detail}) "
                    f"→ {output or 'stdout'}")
