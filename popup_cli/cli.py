"""The ``popup`` command: assembles the subcommands (each in popup_cli.commands)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli import __version__
from popup_cli.commands.align import align
from popup_cli.commands.derive import derive
from popup_cli.commands.eval import eval_
from popup_cli.commands.export import export
from popup_cli.commands.fit import fit
from popup_cli.commands.layout import layout
from popup_cli.commands.import_ import import_
from popup_cli.commands.mesh import mesh
from popup_cli.commands.predict import predict
from popup_cli.commands.preview import preview
from popup_cli.commands.run import run
from popup_cli.commands.segment import segment
from popup_cli.commands.synth import synth
from popup_cli.commands.train import export_onnx, train

app = typer.Typer(
    name="popup",
    help="Piecewise-planar 3D models from one indoor 360° panorama.\n\n"
         "Stages read and write scene bundles (.npz) through files or pipes:\n\n"
         "popup import ... | popup segment | popup fit | popup mesh -o room.glb",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


def _version(value: bool):
    if value:
        print(f"popup {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True, help="Show the version and exit.")]
        = False,
        max_pixels: Annotated[Optional[int], typer.Option(
            "--max-pixels", min=4, metavar="N",
            help="Largest panorama (H·W pixels) any stage accepts, checked from file headers "
                 "before decoding [default: 8192x16384 = 134217728, or $POPUP_MAX_PIXELS]")]
        = None):
    """Piecewise-planar 3D models from one indoor 360° panorama."""
    if max_pixels:
        from popup_cli.limits import set_max_pixels
        set_max_pixels(max_pixels)


app.command("predict")(predict)
app.command("align")(align)
app.command("import")(import_)
app.command("export")(export)
app.command("segment")(segment)
app.command("fit")(fit)
app.command("layout")(layout)
app.command("mesh")(mesh)
app.command("derive")(derive)
app.command("synth")(synth)
app.command("eval")(eval_)
app.command("train")(train)
app.command("export-onnx")(export_onnx)
app.command("preview")(preview)
app.command("run")(run)


def main():
    """The console script: Typer's own usage errors become one line too (DESIGN.md §5)."""
    import sys

    try:  # Typer ≥ 0.16 carries its own copy of Click (and its Abort in typer.exceptions)
        from typer._click import exceptions as cex
        from typer.exceptions import Abort
    except ImportError:  # pragma: no cover - older Typer on the public Click
        from click import exceptions as cex
        Abort = cex.Abort

    try:
        rv = app(standalone_mode=False)
    except cex.NoArgsIsHelpError as exc:  # `popup` or `popup STAGE` alone
        print(exc.ctx.get_help() if exc.ctx else str(exc), file=sys.stderr)
        sys.exit(2)
    except cex.UsageError as exc:
        ctx = exc.ctx
        name = ctx.info_name if ctx is not None and ctx.parent is not None else None
        prefix = f"popup {name}" if name else "popup"
        hint = f" (see {prefix} --help)"
        print(f"{prefix}: error: {exc.format_message()}{hint}", file=sys.stderr, flush=True)
        sys.exit(2)
    except Abort:
        print("popup: interrupted", file=sys.stderr, flush=True)
        sys.exit(130)
    except cex.ClickException as exc:
        print(f"popup: error: {exc.format_message()}", file=sys.stderr, flush=True)
        sys.exit(exc.exit_code)
    sys.exit(rv if isinstance(rv, int) else 0)
