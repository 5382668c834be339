"""popup train and popup export-onnx (the ``train`` extra: PyTorch)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import Debug, Seed
from popup_cli.commands.runner import check_option, say, stage


def train(
    data: Annotated[str, typer.Option("--data", help="Folder of bundles (popup synth, or "
                                                     "popup import/derive of a dataset).")],
    out: Annotated[str, typer.Option("--out", help="Run folder: checkpoints, history.json.")],
    size: Annotated[str, typer.Option("--size", help="Training size HxW.")] = "128x256",
    width: Annotated[float, typer.Option("--width", help="Channel multiplier.")] = 0.25,
    channels: Annotated[str, typer.Option(
        "--channels", help="latlon (RGB + lat + lon, the paper's), none, lat or lon.")]
    = "latlon",
    epochs: Annotated[int, typer.Option("--epochs", min=1)] = 12,
    batch: Annotated[int, typer.Option("--batch", min=1)] = 8,
    lr: Annotated[float, typer.Option("--lr", help="Adam learning rate.")] = 2e-4,
    lr_step: Annotated[int, typer.Option("--lr-step", help="Halve the rate every N epochs.")]
    = 3,
    val_count: Annotated[int, typer.Option(
        "--val-count", help="Bundles held out (the last names) and scored every epoch.")]
    = 200,
    loss: Annotated[str, typer.Option(
        "--loss", help="plane-aware (the paper's) or baseline (OmniDepth: L2 + smoothness).")]
    = "plane-aware",
    no_berhu: Annotated[bool, typer.Option("--no-berhu", help="Ablation: L2 instead of BerHu.")]
    = False,
    no_curvature_weight: Annotated[bool, typer.Option(
        "--no-curvature-weight", help="Ablation: no plane-aware weight P(x).")] = False,
    no_plane_loss: Annotated[bool, typer.Option(
        "--no-plane-loss", help="Ablation: no plane-distance term L_D.")] = False,
    normals_frame: Annotated[str, typer.Option(
        "--normals-frame", help="local: the network predicts normals in each pixel's own "
                                "frame (yaw-equivariant, DESIGN §4); camera: in the camera "
                                "frame (the paper's).")] = "local",
    max_steps: Annotated[int, typer.Option(
        "--max-steps", help="Stop after this many steps (0: none).")] = 0,
    resume: Annotated[bool, typer.Option("--resume", help="Continue from OUT/last.pt.")]
    = False,
    init: Annotated[Optional[str], typer.Option(
        "--init", help="Start from this checkpoint's weights (fine-tuning: a new schedule "
                       "and history; the network must match --width and --channels).",
        show_default=False)] = None,
    layout: Annotated[bool, typer.Option(
        "--layout", help="Also learn the room shell per column: where the walls meet the "
                         "floor and the ceiling, behind furniture too (a further output, "
                         "`layout`, DESIGN §4; targets from popup synth's floor plans). "
                         "With --init, a checkpoint without it gets a new layout head.")]
    = False,
    layout_rooms: Annotated[str, typer.Option(
        "--layout-rooms", help="Layout targets only from scenes popup synth made with "
                               "these --rooms kinds (comma-separated, e.g. home); empty: "
                               "every scene with a floor plan.")] = "",
    seed: Seed = 0,
    debug: Debug = False,
):
    """Train the plane-aware network (paper §3) on bundles; checkpoints go to
    OUT/last.pt (every few minutes and per epoch) and OUT/epoch_NNN.pt.

    Example: popup train --data data/ --out runs/small --epochs 12
    """
    with stage("train", debug):
        from popup_cli.maps import parse_size
        from popup_cli.train.loop import TrainConfig, train as run

        if loss not in ("plane-aware", "baseline"):
            from popup_cli.errors import InputError
            raise InputError(f"--loss must be plane-aware or baseline, got {loss!r}")
        check_option("--width", width, low=0, high=8, low_open=True)
        if normals_frame not in ("local", "camera"):
            from popup_cli.errors import InputError
            raise InputError(f"--normals-frame must be local or camera, got {normals_frame!r}")
        check_option("--lr", lr, low=0, high=1, low_open=True)
        check_option("--lr-step", lr_step, low=1)
        check_option("--val-count", val_count, low=0)
        check_option("--max-steps", max_steps, low=0)
        cfg = TrainConfig(data=data, out=out, size=parse_size(size), width=width,
                          channels=channels, epochs=epochs, batch=batch, lr=lr,
                          lr_step=lr_step, val_count=val_count, seed=seed, max_steps=max_steps,
                          init=init or "", layout=layout, layout_rooms=layout_rooms,
                          loss={"kind": loss.replace("-", "_"), "berhu": not no_berhu,
                                "curvature_weight": not no_curvature_weight,
                                "plane_loss": not no_plane_loss,
                                "normals_frame": normals_frame})
        path = run(cfg, resume=resume, log=lambda m: say("train", m))
        say("train", f"checkpoint: {path}")


def export_onnx(
    checkpoint: Annotated[str, typer.Argument(help="A popup train checkpoint (.pt).")],
    output: Annotated[str, typer.Option("-o", "--output", help="The .onnx file to write.")],
    name: Annotated[Optional[str], typer.Option(
        "--name", help="Model name stored in the metadata (default: the file's stem).",
        show_default=False)] = None,
    debug: Debug = False,
):
    """Export a checkpoint to ONNX with dynamic H and W and popup's contract in
    metadata_props (DESIGN §4), and check ONNX Runtime against PyTorch.

    Example: popup export-onnx runs/small/last.pt -o models/popup-small.onnx
    """
    with stage("export-onnx", debug):
        from pathlib import Path

        from popup_cli.train.export import export

        info = export(checkpoint, output, name=name or Path(output).stem)
        say("export-onnx", f"{output}: {info['size_mb']:.1f} MB, ONNX Runtime vs PyTorch max "
                           f"|Δ| {info['parity']:.2e}")
