"""The ``zgtool`` command: a thin Typer app; each command lives in its own module."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from zgtool.version import __version__

app = typer.Typer(
    name="zgtool",
    help="Flight-test analysis and system identification for microgravity quadrotors "
         "(SI units inside; PWM in microseconds, frequencies in Hz, levels in g where named).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,   # let click re-wrap docstring paragraphs
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"zgtool {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[Optional[bool], typer.Option(
        "--version", callback=_version, is_eager=True, help="Print the version and exit.")] = None) -> None:
    """zgtool: size, identify, tune, simulate, score and diagnose a microgravity quadrotor."""


# Each command module registers itself, in the order of the workflow (and of `--help`).
from zgtool.cli import diagnose, log, report, simulate, size, sysid, tune, vehicle  # noqa: E402

for _module in (vehicle, size, sysid, tune, simulate, report, diagnose, log):
    _module.register(app)


def run() -> None:
    app()
