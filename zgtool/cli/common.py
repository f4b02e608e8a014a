"""What every command shares: the --vehicle and --json options, and error handling.

Only the CLI turns exceptions into exit codes: ZgtoolError (refused input) becomes one line on
stderr and exit 1; usage errors are typer's (exit 2).
"""

from __future__ import annotations

import functools
import sys
import typing
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from zgtool.errors import ParameterError, ZgtoolError

console = Console()
err_console = Console(stderr=True)

VehicleOpt = Annotated[Optional[Path], typer.Option(
    "--vehicle", help="Vehicle TOML (the schema of the built-in reference vehicle: see `zgtool vehicle`); default: the built-in reference vehicle.",
    dir_okay=False)]
JsonOpt = Annotated[Optional[Path], typer.Option(
    "--json", help="Write the machine-readable result (JSON; - for standard output) to this file.", dir_okay=False)]


def fail(message: str) -> None:
    """Print one line ``zgtool: error: ...`` on stderr and exit 1."""
    line = " ".join(str(message).split())
    print(f"zgtool: error: {line}", file=sys.stderr)
    raise typer.Exit(1)


def option_flags(func) -> dict[str, str]:
    """Parameter name -> its long flag, for each typer option of a command function."""
    flags = {}
    for name, hint in typing.get_type_hints(func, include_extras=True).items():
        for info in getattr(hint, "__metadata__", ()):
            decls = [d for d in (getattr(info, "default", None), *(getattr(info, "param_decls", None) or ()))
                     if isinstance(d, str) and d.startswith("--")]
            if decls:
                flags[name] = decls[0]
    return flags


def handle_errors(func=None, *, flags: dict[str, str] | None = None):
    """Decorator for command functions: refused input exits 1 with one line, no traceback.

    A library ParameterError names parameters; they are shown as the command's flags: the
    option whose parameter has the same name, or ``flags`` (library name -> flag) where the
    names differ. Use as ``@handle_errors`` or ``@handle_errors(flags={...})``.
    """
    if func is None:
        return functools.partial(handle_errors, flags=flags)
    known = {**option_flags(func), **(flags or {})}

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except ParameterError as exc:
            fail(exc.render(lambda name: known.get(name, name)))
        except ZgtoolError as exc:
            fail(str(exc))
        except FileNotFoundError as exc:
            fail(f"{exc.filename}: no such file")
        except IsADirectoryError as exc:
            fail(f"{exc.filename}: is a directory, expected a file")
        except PermissionError as exc:
            fail(f"{exc.filename}: permission denied")

    return wrapper


def load_vehicle_opt(path: Path | None):
    from zgtool.vehicle import load_vehicle

    return load_vehicle(path)


def write_json_opt(path: Path | None, result: dict) -> None:
    if path is not None:
        from zgtool.io.atomic import write_json

        write_json(path, result)
