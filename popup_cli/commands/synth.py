"""popup synth: indoor scenes with exact ground truth."""

from __future__ import annotations

from typing import Annotated

import typer

from popup_cli.commands.options import Debug, Seed
from popup_cli.commands.runner import say, stage


def synth(
    out_dir: Annotated[str, typer.Argument(help="Folder to write scene_NNNNNN.npz/.png into.")],
    count: Annotated[int, typer.Option("--count", "-n", help="Number of scenes.", min=1)] = 16,
    seed: Seed = 0,
    size: Annotated[str, typer.Option("--size", help="Working size HxW (W = 2H).")] = "256x512",
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Worker processes.", min=1)] = 1,
    start: Annotated[int, typer.Option("--start", help="Index of the first scene.", min=0)] = 0,
    rooms: Annotated[str, typer.Option(
        "--rooms", help="Room sizes: home (real homes' rooms, 17 m² median) or large "
                        "(popup synth's earlier default, 39 m² median; popup-small v2's data).")]
    = "home",
    furnish: Annotated[str, typer.Option(
        "--furnish", help="sparse (2-8 pieces of furniture, popup synth's scenes so far) or "
                          "full (6-14, pictures and a TV on the walls, a rug, fewer random "
                          "colours: real rooms are full).")] = "sparse",
    debug: Debug = False,
):
    """Render synthetic indoor panoramas: rooms (rectangles, L/T/U, polygons,
    sloped or stepped ceilings, doorways) with furniture, curved objects,
    textures, lights and shadows. Each bundle holds rgb, depth, normals,
    boundary (derived from the exact depth), labels and planes, plus a preview
    PNG. Scene i of a seed is always the same; existing scenes are skipped.

    Example: popup synth data/ --count 200 --seed 1 --size 128x256 --jobs 2
    """
    import time

    from popup_cli.maps import parse_size
    from popup_cli.synth import synth_many

    with stage("synth", debug):
        h, w = parse_size(size)
        from pathlib import Path

        from popup_cli.errors import InputError
        from popup_cli.synth.layout import check_furnish, check_rooms
        check_rooms(rooms, "--rooms")  # before any worker starts
        check_furnish(furnish, "--furnish")
        if Path(out_dir).exists() and not Path(out_dir).is_dir():
            raise InputError(f"output must be a folder, got a file: {out_dir}")
        done = [0]
        t0 = time.perf_counter()

        def progress():
            done[0] += 1
            if done[0] == count or done[0] % max(1, count // 20) == 0:
                rate = done[0] / max(time.perf_counter() - t0, 1e-9)
                say("synth", f"{done[0]}/{count} scenes ({rate:.1f}/s)")

        made = synth_many(out_dir, count, seed=seed, size=(h, w), jobs=jobs, start=start,
                          progress=progress, rooms=rooms, furnish=furnish)
        say("synth", f"wrote {made} new scenes to {out_dir} ({count - made} already there)")
