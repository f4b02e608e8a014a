"""The ``zgtool`` command: a thin Typer app; each command lives in its own module."""

from __future__ import annotations

import gc
import importlib
import os
import signal
import sys
import warnings
from collections.abc import MutableMapping
from typing import Annotated, Optional

import typer
from typer.core import TyperGroup

from zgtool.version import __version__

#: The commands, in the order of the workflow (and of `--help`), each with the module under
#: zgtool.cli whose ``register(app)`` adds it. A module is imported only when its command runs
#: (or `--help` lists them all): `zgtool vehicle` does not pay for diagnose's imports.
COMMANDS = {"vehicle": "vehicle", "size": "size", "tune": "tune", "simulate": "simulate", "report": "report",
            "diagnose": "diagnose", "sysid": "sysid", "log": "log"}
#: The Typer settings of the app, shared by the one-command apps each module registers into.
_SETTINGS = {"pretty_exceptions_enable": False, "add_completion": False,
             "rich_markup_mode": None}   # rich_markup_mode None: let click re-wrap docstring paragraphs


class _LazyCommands(MutableMapping):
    """The group's name -> click command table, a command built on first look-up from its module.
    Its keys are known before any module is imported, so ``--help``, the listing order and the
    did-you-mean suggestion of a mistyped command are those of the eager table."""

    def __init__(self, modules: dict[str, str]):
        self._modules, self._built = dict(modules), {}

    def __getitem__(self, name: str):
        if name not in self._built:
            module = importlib.import_module(f"zgtool.cli.{self._modules[name]}")   # KeyError: no such command
            one = typer.Typer(**_SETTINGS)
            module.register(one)
            self._built[name] = typer.main.get_group(one).commands[name]
        return self._built[name]

    def __setitem__(self, name: str, command) -> None:
        self._modules.setdefault(name, "")
        self._built[name] = command

    def __delitem__(self, name: str) -> None:
        del self._modules[name]
        self._built.pop(name, None)

    def __iter__(self):
        return iter(self._modules)

    def __len__(self) -> int:
        return len(self._modules)


class LazyGroup(TyperGroup):
    """The ``zgtool`` group: its commands come from ``COMMANDS``, each imported when invoked."""

    def __init__(self, **attrs):
        super().__init__(**attrs)
        lazy = _LazyCommands(COMMANDS)
        for name, command in self.commands.items():
            lazy[name] = command
        self.commands = lazy

    def list_commands(self, ctx) -> list[str]:
        return list(self.commands)


app = typer.Typer(
    name="zgtool",
    help="Flight-test analysis and system identification for microgravity quadrotors "
         "(SI units inside; PWM in microseconds, frequencies in Hz, levels in g where named).",
    no_args_is_help=True,
    cls=LazyGroup,
    **_SETTINGS,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"zgtool {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[Optional[bool], typer.Option(
        "--version", callback=_version, is_eager=True, help="Print the version and exit.")] = None) -> None:
    """zgtool: size, identify, tune, simulate, score and diagnose a microgravity quadrotor."""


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
    # numpy's transparent-huge-page advice off for this process, unless the user set it
    # (NUMPY_MADVISE_HUGEPAGE, read when numpy is imported, which no command has done yet; numpy
    # reference, "Global state"). Where the kernel's THP defrag is "madvise", a common default, an
    # array allocated after the CSV parser frees its buffers stalls in direct compaction:
    # measured, joining a 14 MB column 0.21 s instead of 0.016 s, `zgtool report` on a 1 h, 1 kHz
    # CSV 12.6-13.1 s instead of 9.0-9.3 s. zgtool reads its big arrays once or twice, where huge
    # pages buy little.
    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
    # The cycle collector's youngest generation holds 10 000 objects instead of 700: a command's
    # imports (numba, scipy, matplotlib) make ~250 000 objects that live to the end, and with the
    # default thresholds every full collection scans them all again. Measured on a warm `zgtool
    # simulate`: 0.18 s in the collector instead of 0.36-0.49 s. Cyclic garbage is still freed.
    gc.set_threshold(10_000, 10, 10)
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
    # The interpreter's shutdown would run the cycle collector over every object the imports
    # made (numba, scipy and matplotlib leave ~250 000): 0.3-0.6 s of a warm `zgtool simulate`,
    # measured. Frozen, they are left to the operating system; every output is closed (and
    # renamed into place) before this line, and atexit handlers and weakref finalizers still run.
    gc.freeze()
    sys.exit(code)
