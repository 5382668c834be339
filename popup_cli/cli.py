"""The ``popup`` command: assembles the subcommands (each in popup_cli.commands)."""

from __future__ import annotations

from typing import Annotated

import typer

from popup_cli import __version__
from popup_cli.commands.derive import derive
from popup_cli.commands.eval import eval_
from popup_cli.commands.export import export
from popup_cli.commands.fit import fit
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
        = False):
    """Piecewise-planar 3D models from one indoor 360° panorama."""


app.command("predict")(predict)
app.command("import")(import_)
app.command("export")(export)
app.command("segment")(segment)
app.command("fit")(fit)
app.command("mesh")(mesh)
app.command("derive")(derive)
app.command("synth")(synth)
app.command("eval")(eval_)
app.command("train")(train)
app.command("export-onnx")(export_onnx)
app.command("preview")(preview)
app.command("run")(run)


def main():
    app()
