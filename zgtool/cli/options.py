"""Numeric options checked where they are parsed: finite, in range, the bound in the message.

Each helper returns a typer/click ``callback`` for ``typer.Option(..., callback=...)``; a bad value
is a usage error (exit 2) naming the option and its bound, before any work starts. The bounds are
what the models can compute with (a zero step, a 1e308 threshold or ``nan`` cutoff has no meaning
and overflows inside); counts are bounded by an estimate of the run time (:func:`count`).
"""

from __future__ import annotations

import math
from typing import Callable

import typer

#: A count whose estimated run time exceeds this is refused (seconds): "would run for hours".
MAX_RUN_S = 3600.0


def _range_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    return f"{left}{'-inf' if lo is None else format(lo, 'g')}, {'inf' if hi is None else format(hi, 'g')}{right}"


def bounded(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
            hi_open: bool = False, zero_ok: bool = False) -> Callable:
    """A finite number in [lo, hi] (``lo_open``/``hi_open``: the bound itself excluded);
    ``zero_ok``: 0 is accepted as the option's 'off' value even outside the range."""
    def check(value):
        if value is None or (zero_ok and value == 0):
            return value
        where = _range_text(lo, hi, lo_open, hi_open)
        if not math.isfinite(value):
            raise typer.BadParameter(f"must be a finite number in {where}, got {value}")
        below = lo is not None and (value <= lo if lo_open else value < lo)
        above = hi is not None and (value >= hi if hi_open else value > hi)
        if below or above:
            raise typer.BadParameter(f"must be in {where}{' (or 0: off)' if zero_ok else ''}, got {value:g}")
        return value
    return check


def count(hi: int, seconds_each: float, what: str, *, lo: int = 0) -> Callable:
    """An integer count in [lo, hi], and refused when ``n * seconds_each`` (a measured cost of
    one unit on one core, see the callers) exceeds MAX_RUN_S, with that estimate."""
    def check(value):
        if value is None:
            return value
        if value < lo:
            raise typer.BadParameter(f"must be an integer >= {lo}, got {value}")
        if value > hi:
            raise typer.BadParameter(f"must be an integer in [{lo}, {hi}], got {value}")
        if seconds_each > 0:
            refuse_long(None, value, seconds_each, what)
        return value
    return check


def _duration(seconds: float) -> str:
    for unit, size in (("years", 3.156e7), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def seed(value):
    """numpy's Generator seeds are integers >= 0 (numpy.random.SeedSequence)."""
    if value is not None and value < 0:
        raise typer.BadParameter(f"must be an integer >= 0, got {value}")
    return value


def refuse_long(option: str | None, n: int, seconds_each: float, what: str) -> None:
    """For a count whose cost depends on other options (checked in the command body)."""
    if n * seconds_each > MAX_RUN_S:
        raise typer.BadParameter(f"{n} {what} would take about {_duration(n * seconds_each)} "
                                 f"({seconds_each:.3g} s each); the limit is {int(MAX_RUN_S / seconds_each)} "
                                 f"({_duration(MAX_RUN_S)})", param_hint=option)


def sweep_spec(hi_points: int, seconds_each: float) -> Callable:
    """``NAME=LO:HI:N``: N bounded here (a 1e8-point sweep allocates gigabytes before it starts);
    the rest is parsed, and every point validated as a vehicle, by zgtool.sizing.sweep."""
    check_n = count(hi_points, seconds_each, "sweep points")

    def check(value):
        if value is None:
            return value
        tail = value.rsplit(":", 1)[-1].strip()
        if tail.isdigit():
            check_n(int(tail))
        return value
    return check


def vector3(limit: float, unit: str) -> Callable:
    """Three finite numbers ``A,B,C`` (e.g. a NED wind), each within +-limit, as a float tuple."""
    def check(value):
        if value is None:
            return value
        parts = str(value).split(",")
        try:
            out = tuple(float(p) for p in parts)
        except ValueError:
            raise typer.BadParameter(f"expected three numbers N,E,D in {unit}, got {value!r}") from None
        if len(out) != 3 or not all(math.isfinite(v) and abs(v) <= limit for v in out):
            raise typer.BadParameter(f"expected three finite numbers N,E,D in [-{limit:g}, {limit:g}] {unit}, "
                                     f"got {value!r}")
        return out
    return check
