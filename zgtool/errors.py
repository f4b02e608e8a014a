"""Refusals: the exception types the CLI turns into a one-line message and exit code 1.

ZgtoolError for refused input; its subclass ParameterError names library parameters (never
CLI flags), which the CLI shows as its own flags.
"""

import math


class ZgtoolError(Exception):
    """Refused input or an impossible request; the message is shown to the user as it is.

    Messages name the file, the field (column, key) and the row where that applies.
    """


def input_error(path, message: str, *, field: str | None = None, row: int | None = None) -> ZgtoolError:
    """Build a ZgtoolError of the form ``FILE: field 'X', row N: message``."""
    parts = [str(path)]
    where = []
    if field is not None:
        where.append(f"field '{field}'")
    if row is not None:
        where.append(f"row {row}")
    head = ": ".join(parts + ([", ".join(where)] if where else []))
    return ZgtoolError(f"{head}: {message}")


class ParameterError(ZgtoolError):
    """A library argument refused: names the parameter(s), never a command-line flag.

    ``params`` is one name, or a mapping name -> value shown beside it (None: name only). The
    message reads ``name: message`` or ``name value / other value: message``; the CLI renders
    the same with its flags in place of the names (``render``). ``confirm`` names the parameter
    that accepts the request anyway (a request refused only for its cost).
    """

    def __init__(self, params, message: str, *, confirm: str | None = None):
        self.params: dict[str, object] = {params: None} if isinstance(params, str) else dict(params)
        self.message = message
        self.confirm = confirm
        super().__init__(self.render())

    def render(self, name_of=lambda name: name) -> str:
        """The message with each parameter shown as ``name_of(name)`` (the CLI passes its flags)."""
        head = " / ".join(name_of(n) if v is None else f"{name_of(n)} {_shown(v)}" for n, v in self.params.items())
        tail = f"; to run it anyway, give {name_of(self.confirm)}" if self.confirm else ""
        return f"{head}: {self.message}{tail}"


def _finite(value) -> bool:
    return isinstance(value, int) or math.isfinite(value)


def _number(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _shown(value) -> str:
    return f"'{value}'" if isinstance(value, str) else _number(value)


def require_in_range(param: str, value, lo: float, hi: float, unit: str = "", *,
                     lo_open: bool = False, hi_open: bool = False) -> None:
    """Refuse a value that is not finite or lies outside [lo, hi] (``lo_open``/``hi_open``: the
    bound itself is refused too), naming the parameter and the bounds."""
    above = value > lo if lo_open else value >= lo
    below = value < hi if hi_open else value <= hi
    if not (above and below and _finite(value)):
        left, right = "(" if lo_open else "[", ")" if hi_open else "]"
        u = f" {unit}" if unit else ""
        what = "must be in" if _finite(value) else "must be a finite number in"
        raise ParameterError(param, f"{what} {left}{_number(lo)}, {_number(hi)}{right}{u}, got {_number(value)}")
