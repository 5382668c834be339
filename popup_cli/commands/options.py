"""Options shared by every stage, defined once."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

Input = Annotated[str, typer.Argument(help="Input bundle (.npz); '-' or absent reads stdin.",
                                      show_default=False)]
Output = Annotated[Optional[str], typer.Option(
    "-o", "--output", help="Output file; '-' or absent writes stdout (never a terminal).",
    show_default=False)]
Seed = Annotated[int, typer.Option("--seed", help="Seed of every random choice.")]
Debug = Annotated[bool, typer.Option("--debug", help="Show tracebacks of errors.")]
MinArea = Annotated[float, typer.Option(
    "--min-area", help="Smallest segment or plane, as a fraction of the sphere (4π sr).")]
ModelPath = Annotated[Optional[str], typer.Option(
    "--model", help="ONNX model with a popup contract (default: the shipped one, or "
                    "$POPUP_MODEL).", show_default=False)]
WorkSize = Annotated[Optional[str], typer.Option(
    "--size", help="Working size HxW of the bundle (default: the model's training size, "
                   "at least 256x512).", show_default=False)]
RunSize = Annotated[Optional[str], typer.Option(
    "--run-size", help="Size HxW the network runs at (default: the model's training "
                       "size); its maps are resampled to --size.", show_default=False)]
Normals = Annotated[str, typer.Option(
    "--normals", help="network (the network's normals), depth (derived from its depth) or "
                      "auto: network when the model sees longitude, else depth.")]
Views = Annotated[int, typer.Option(
    "--views", help="Ways the network sees the panorama, averaged: 1 (as it is), 2 (and "
                    "mirrored) or 4 (and both turned half round).")]
Level = Annotated[Optional[int], typer.Option(
    "--level", help="Icosphere level (10·4^L + 2 vertices); default matches the working "
                    "resolution.", show_default=False)]
