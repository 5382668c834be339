"""popup run: whole folders of panoramas → meshes, previews and a summary."""

from __future__ import annotations

from typing import Annotated, List, Optional

import typer

from popup_cli.commands.options import (Debug, Level, MinArea, ModelPath, Normals, RunSize,
                                        Seed, Views, WorkSize)
from popup_cli.commands.runner import say, stage
from popup_cli.constants import MIN_AREA, VIEWS


CHECK_BELOW = 0.5  # plans whose walls' view the photo's edges confirm less than this are named
CHECK_MOST = 3  # ... at most this many, the least confirmed first


def least_confirmed(items):
    """The end-of-run line that names the plans to check first: the finished (or
    skipped) items whose layout's ``photo_edges`` is under CHECK_BELOW, the lowest
    CHECK_MOST of them, each by its plan's path (two photos of one name in two folders
    are told apart), or None when there are none.

    >>> least_confirmed([{"input": "a/hotel.png", "output": "out/a/hotel", "photo_edges": 0.19},
    ...                  {"input": "b.jpg", "output": "out/b", "photo_edges": 0.66},
    ...                  {"input": "c.jpg", "output": "out/c"}])
    "check these plans first, the photo's edges confirm least of their walls: out/a/hotel/plan.svg (19%)"
    """
    from pathlib import Path

    low = sorted((r["photo_edges"], str(Path(r["output"]) / "plan.svg")) for r in items
                 if isinstance(r.get("photo_edges"), float) and r["photo_edges"] < CHECK_BELOW)
    if not low:
        return None
    return "check these plans first, the photo's edges confirm least of their walls: " + \
        ", ".join(f"{name} ({share:.0%})" for share, name in low[:CHECK_MOST])


def _progress_reporter(total_box):
    """on_start/on_result callbacks and a closer: a bar on a terminal, else one line each."""
    import sys

    state = {"done": 0, "bar": None, "task": None}

    def line(rec):
        name = rec["input"]
        if rec["status"] == "failed":
            return f"failed: {name}: {rec['error']}"
        if rec["status"] == "skipped":
            return f"skipped (done before): {name}"
        return f"{name} → {rec['output']} ({rec['n_planes']} planes, {rec['seconds']:.1f} s)"

    def on_start(total):
        total_box.append(total)
        if sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)
            bar = Progress(TextColumn("popup run"), BarColumn(), MofNCompleteColumn(),
                           TextColumn("{task.fields[rate]}"), TimeElapsedColumn(),
                           TextColumn("ETA"), TimeRemainingColumn(),
                           console=Console(stderr=True), transient=False)
            bar.start()
            state.update(bar=bar, task=bar.add_task("run", total=total, rate=""))
        else:
            say("run", f"{total} panorama{'' if total == 1 else 's'}")

    def on_result(rec):
        state["done"] += 1
        bar = state["bar"]
        if bar is None:
            say("run", f"[{state['done']}/{total_box[0]}] {line(rec)}")
            return
        if rec["status"] == "failed":
            bar.console.print(f"popup run: {line(rec)}", markup=False, highlight=False)
        bar.advance(state["task"])
        speed = bar.tasks[0].speed
        bar.update(state["task"], rate=f"{speed * 60:.1f}/min" if speed else "")

    def close():
        if state["bar"] is not None:
            state["bar"].stop()

    return on_start, on_result, close


def run(
    inputs: Annotated[List[str], typer.Argument(
        help="Panoramas (JPEG/PNG): files, folders (searched recursively) or globs.",
        show_default=False)],
    out_dir: Annotated[str, typer.Option(
        "-o", "--out", help="Output folder: OUT/<relative path>/<stem>/ per panorama, "
                            "and OUT/summary.json.", show_default=False)],
    jobs: Annotated[Optional[int], typer.Option(
        "--jobs", "-j", help="Worker processes (default: the cores).", min=1,
        show_default=False)] = None,
    threads: Annotated[Optional[int], typer.Option(
        "--threads", help="ONNX Runtime threads per worker (default: cores / jobs).", min=1,
        show_default=False)] = None,
    model: ModelPath = None,
    size: WorkSize = None,
    run_size: RunSize = None,
    normals: Normals = "auto",
    views: Views = VIEWS,
    level: Level = None,
    camera_height: Annotated[Optional[float], typer.Option(
        "--camera-height", help="Rescale each scene so the floor is this many metres below "
                                "the camera.", show_default=False)] = None,
    min_area: MinArea = MIN_AREA,
    seed: Seed = 0,
    ply: Annotated[bool, typer.Option("--ply", help="Also write room.ply.")] = False,
    no_texture: Annotated[bool, typer.Option(
        "--no-texture", help="room.glb with vertex colours instead of the photo as its "
                             "texture (smaller files).")] = False,
    no_align: Annotated[bool, typer.Option(
        "--no-align", help="Do not level the panoramas first (popup align).")] = False,
    onto_shell: Annotated[Optional[float], typer.Option(
        "--onto-shell", help="room.glb's pixels within this relative distance of the "
                             "room layout's shell (e.g. 0.1) sit exactly on its floor, "
                             "ceiling and walls (popup mesh --onto-shell).",
        show_default=False)] = None,
    no_preview: Annotated[bool, typer.Option(
        "--no-preview", help="Skip preview.png (saves ~0.5 s per panorama).")] = False,
    no_photo: Annotated[bool, typer.Option(
        "--no-photo", help="Leave the photograph out of preview.png (grey instead).")] = False,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="Redo panoramas whose output folder is complete.")] = False,
    engine: Annotated[str, typer.Option(
        "--engine", help="local (worker processes here) or dask (a Dask cluster).")] = "local",
    scheduler: Annotated[Optional[str], typer.Option(
        "--scheduler", help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 "
                            "(with --engine dask).", show_default=False)] = None,
    debug: Debug = False,
):
    """Run predict | segment | fit | mesh on every panorama, one output folder
    each (bundle.npz, room.glb, planes.json, preview.png, result.json), on all
    cores. Finished panoramas are skipped when run again; a bad file is
    reported and the others go on; exit code 1 if any failed.

    Example: popup run photos/ -o out/ --camera-height 1.6
    """
    import signal
    from pathlib import Path

    def on_term(signum, frame):
        raise KeyboardInterrupt

    with stage("run", debug):
        from popup_cli.batch import RunOptions, run_batch
        from popup_cli.maps import parse_size
        from popup_cli.predict import check_views

        check_views(views, "--views")
        if onto_shell is not None:
            from popup_cli.layout import check_shell_tolerance
            check_shell_tolerance(onto_shell, "--onto-shell")
        opts = RunOptions(model=model, size=parse_size(size) if size else None,
                          run_size=parse_size(run_size) if run_size else None,
                          normals=normals, views=views,
                          threads=threads, level=level, camera_height=camera_height,
                          min_area=min_area, ply=ply, preview=not no_preview,
                          photo=not no_photo, seed=seed, overwrite=overwrite,
                          align=not no_align, texture=not no_texture, onto_shell=onto_shell)
        if model is not None:
            from popup_cli.predict import load_model
            load_model(model, 1)  # a bad model is bad usage: say so once, before any work
        total = []
        on_start, on_result, close = _progress_reporter(total)
        old = signal.signal(signal.SIGTERM, on_term)
        try:
            summary = run_batch(inputs, out_dir, opts, jobs=jobs, engine=engine,
                                scheduler=scheduler, on_start=on_start, on_result=on_result)
        finally:
            close()
            signal.signal(signal.SIGTERM, old)
        rate = summary["ok"] / summary["seconds"] * 60 if summary["seconds"] > 0 else 0.0
        say("run", f"{summary['ok']} done, {summary['skipped']} skipped (done before), "
                   f"{summary['failed']} failed in {summary['seconds']:.1f} s "
                   f"({rate:.1f} panoramas/min) → {Path(out_dir) / 'summary.json'}")
        check = least_confirmed(summary["items"])
        if check:
            say("run", check)
        for rec in summary["items"]:
            if rec["status"] == "failed":
                say("run", f"failed: {rec['input']}: {rec['error']}")
        if summary["failed"]:
            raise typer.Exit(1)
