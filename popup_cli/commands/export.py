"""popup export: a bundle's maps as files other tools open."""

from __future__ import annotations

from typing import Annotated

import typer

from popup_cli.commands.options import Debug, Input
from popup_cli.commands.runner import say, stage


def export(
    input: Input = "-",
    out_dir: Annotated[str, typer.Option(
        "-o", "--output", help="Folder to write the files into (created if missing).")] = ".",
    debug: Debug = False,
):
    """Write a bundle's maps as standard files: depth.exr and depth.png (uint16
    mm), normals.exr and normals.png ((n+1)/2), boundary.exr/.png, labels.png
    (uint16), rgb.png, plane_depth.exr/.png and planes.json.

    Example: popup export fitted.npz -o maps/
    """
    from pathlib import Path

    from popup_cli.bundle import read_bundle
    from popup_cli.errors import InputError
    from popup_cli.exchange import export_files
    from popup_cli.fileio import atomic_write

    with stage("export", debug):
        bundle = read_bundle(input)
        files = export_files(bundle)
        folder = Path(out_dir)
        if folder.exists() and not folder.is_dir():
            raise InputError(f"output must be a folder, got a file: {folder}")
        for name in files:
            if (folder / name).is_dir():
                raise InputError(f"{folder / name} is a folder; export would replace it")
        write_folder_files(folder, files, atomic_write)
        say("export", f"{len(files)} files → {folder}/: {', '.join(files)}")


def write_folder_files(folder, files, atomic_write):
    """Write every file or none: all are made in a hidden folder beside ``folder``
    and then renamed into it (one rename each, after all were written)."""
    import os
    import shutil
    from pathlib import Path

    folder = Path(folder)
    parent = folder.parent if str(folder.parent) else Path(".")
    if not parent.is_dir():
        from popup_cli.errors import InputError
        raise InputError(f"output folder's parent does not exist: {parent}")
    from popup_cli.fileio import make_temp_folder
    tmp = make_temp_folder(parent, f".{folder.name}.", ".tmp")
    try:
        for name, data in files.items():
            atomic_write(tmp / name, data)
        folder.mkdir(exist_ok=True)
        for name in files:
            os.replace(tmp / name, folder / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

