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
