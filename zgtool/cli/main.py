"""The ``zgtool`` command: a thin Typer app; each command lives in its own module."""

from __future__ import annotations

import signal
import sys
import warnings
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


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so every ``finally`` (temporary files and folders of
    zgtool.io.atomic) runs before the process exits with 128 + 15."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated()


def _one_line_os_error(exc: OSError) -> int:
    """An operating-system refusal the commands did not foresee (name too long, disk full, a
    parent that is a file): one line naming the path, exit 1."""
    where = exc.filename if exc.filename is not None else "output"
    print(f"zgtool: error: {where}: {exc.strerror or exc}", file=sys.stderr)
    return 1


def run() -> None:
    """Run the app and choose what reaches stderr.

    Warnings (numpy/scipy RuntimeWarnings of an intermediate step) are held until the outcome is
    known: a refusal (exit 1) prints only its one line, because the warning is about a result
    that was refused anyway; any other outcome shows them after the command's own output. The
    commands' own checks are what refuse bad input; holding warnings only keeps the refusal one
    line where a library warns on its way to a refused result. Ctrl-C exits 130, SIGTERM 143,
    both after the temporary outputs are removed."""
    signal.signal(signal.SIGTERM, _on_sigterm)
    with warnings.catch_warnings(record=True) as held:
        try:
            app()
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except KeyboardInterrupt:
            code = 130
        except Terminated:
            code = 128 + signal.SIGTERM
        except OSError as exc:
            code = _one_line_os_error(exc)
    if code != 1:
        for w in held:
            sys.stderr.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line))
    sys.exit(code)
