"""Flight-log I/O: the FlightLog type, CSV and ULog readers and writers, atomic output."""

from pathlib import Path

from zgtool.errors import ZgtoolError


def read_log(path, required=(), columns=None):
    """Read any flight log zgtool knows, by extension: ``.csv`` (SPEC 4.1) or ``.ulg`` (SPEC 4.2).

    ``columns`` (optional): the channels the caller uses (with ``t_s``, ``mode`` and ``required``);
    a CSV then parses only those columns, a ULog only the topics that carry them.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        from zgtool.io.csvlog import read_csv_log   # pandas loads only when a CSV is read

        return read_csv_log(path, required, columns=columns)
    if suffix == ".ulg":
        from zgtool.io.ulog import read_ulog

        log = read_ulog(path, None if columns is None else (*columns, *required))
        if required:
            log.require("reading", required)
        return log
    raise ZgtoolError(f"{path}: unknown log format '{suffix}' (expected .csv or .ulg)")


def write_log(log, path) -> None:
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        from zgtool.io.csvlog import write_csv_log

        return write_csv_log(log, path)
    if suffix == ".ulg":
        from zgtool.io.ulog import write_ulog

        return write_ulog(log, path)
    raise ZgtoolError(f"{path}: unknown log format '{suffix}' (expected .csv or .ulg)")


__all__ = ["FlightLog", "read_log", "write_log"]


def __getattr__(name: str):
    # FlightLog (and so pandas) loads on first use: `zgtool.io.atomic` and `zgtool.io.cache` are
    # imported by light commands that never touch a log.
    if name == "FlightLog":
        from zgtool.io.flightlog import FlightLog

        return FlightLog
    raise AttributeError(f"module 'zgtool.io' has no attribute {name!r}")
