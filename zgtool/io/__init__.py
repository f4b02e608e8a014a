"""Flight-log I/O: the FlightLog type, CSV and ULog readers and writers, atomic output."""

from pathlib import Path

from zgtool.errors import ZgtoolError


def read_log(path, required=()):
    """Read any flight log zgtool knows, by extension: ``.csv`` (SPEC 4.1) or ``.ulg`` (SPEC 4.2)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        from zgtool.io.csvlog import read_csv_log   # pandas loads only when a CSV is read

        return read_csv_log(path, required)
    if suffix == ".ulg":
        from zgtool.io.ulog import read_ulog

        log = read_ulog(path)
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
