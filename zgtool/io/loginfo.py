"""What a flight log holds, as a result object (``zgtool log info``), and log conversion.

``log_info(path)`` reads a CSV (SPEC 4.1) or ULog (SPEC 4.2) log and reports its duration and
sample rates, its sample gaps (``flightlog.find_gaps``), which SPEC channels are present,
incomplete (NaN somewhere) or lacking, what each purpose of SPEC 4.1 (report, replay, diagnose,
faults, geofence) still lacks, the modes with the time spent in each, and for a ULog the topics
read. ``convert_log(src, dst)`` converts between the two formats by extension.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import GAP_FACTOR, REQUIRED_FOR, SERVO_CMD, STANDARD_CHANNELS, FlightLog

# pandas loads only for ``to_pandas``
if TYPE_CHECKING:
    import pandas as pd

#: ULogs store values as float32: a command the CSV holds as 1899.99996 us reads 1900.0 there.
#: The range check tolerates that rounding (float32 has a relative spacing of 2**-23 = 1.2e-7).
RANGE_RELATIVE_TOLERANCE = 1.0e-6

LOG_SUFFIXES = (".csv", ".ulg")


@dataclass(frozen=True)
class ChannelInfo:
    name: str
    source: str                 # ULog topic, or "csv"
    rate_hz: float | None       # native rate: the topic's, or of the channel's valid samples
    valid_fraction: float       # share of time-base samples that are not NaN
    first_s: float | None       # t_s of the first and last valid sample
    last_s: float | None

    def to_dict(self) -> dict:
        return {"source": self.source, "rate_hz": _num(self.rate_hz), "valid_fraction": self.valid_fraction,
                "first_s": self.first_s, "last_s": self.last_s}


@dataclass(frozen=True)
class PurposeInfo:
    purpose: str
    lacking: tuple[str, ...]      # required channels absent
    incomplete: tuple[str, ...]   # required channels present but NaN on some samples

    @property
    def ready(self) -> bool:
        return not self.lacking


@dataclass(frozen=True)
class LogSummary:
    source: str
    format: str
    samples: int
    duration_s: float
    rate_hz: float
    t_start_s: float
    t_end_s: float
    channels: tuple[ChannelInfo, ...]
    lacking: tuple[str, ...]
    purposes: tuple[PurposeInfo, ...]
    modes: tuple[tuple[str, float], ...]      # (mode, seconds spent in it), in order of appearance
    mode_source: str | None
    topics_used: dict = field(default_factory=dict)
    nav_states: dict = field(default_factory=dict)
    servo_check: dict | None = None           # servo commands against the vehicle's command range
    notes: tuple[str, ...] = ()
    gaps: dict = field(default_factory=dict)  # sample gaps of the time base (flightlog.find_gaps)

    @property
    def present(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.channels)

    def to_dict(self) -> dict:
        return {
            "source": self.source, "format": self.format, "samples": self.samples,
            "duration_s": self.duration_s, "rate_hz": _num(self.rate_hz),
            "t_start_s": self.t_start_s, "t_end_s": self.t_end_s,
            "channels": {c.name: c.to_dict() for c in self.channels},
            "channels_present": [c for c in self.present if c in STANDARD_CHANNELS],
            "channels_extra": [c for c in self.present if c not in STANDARD_CHANNELS],
            "channels_lacking": list(self.lacking),
            "purposes": {p.purpose: {"ready": p.ready, "lacking": list(p.lacking),
                                     "incomplete": list(p.incomplete)} for p in self.purposes},
            "modes": {m: s for m, s in self.modes}, "mode_source": self.mode_source,
            "topics_used": dict(self.topics_used), "nav_states": {str(k): v for k, v in self.nav_states.items()},
            "servo_check": self.servo_check, "notes": list(self.notes), "gaps": dict(self.gaps),
        }

    def to_pandas(self) -> pd.DataFrame:
        """One row per channel present."""
        import pandas as pd

        return pd.DataFrame([{"channel": c.name, **c.to_dict()} for c in self.channels])


def _num(x):
    """JSON has no NaN: a rate that cannot be measured (one sample) is null."""
    return None if x is None or not np.isfinite(x) else float(x)


def log_info(path, vehicle=None) -> LogSummary:
    """Read the log at ``path`` (.csv or .ulg) and summarise it (see ``summarize_log``)."""
    from zgtool.io import read_log

    return summarize_log(read_log(_check_log_path(Path(path), must_exist=True)), vehicle)


def summarize_log(log: FlightLog, vehicle=None) -> LogSummary:
    """Summary of ``log``; with a ``vehicle``, servo commands are checked against its command range."""
    meta = log.meta
    fmt = str(meta.get("format", "memory"))
    rates = meta.get("topic_rates_hz", {})
    topic_of = meta.get("channel_topics", {})
    channels = tuple(_channel_info(log, name, topic_of.get(name, fmt), rates.get(topic_of.get(name)))
                     for name in log.names)
    purposes = tuple(PurposeInfo(p, tuple(log.missing(names)),
                                 tuple(n for n in names if n in log and np.isnan(log[n]).any()))
                     for p, names in REQUIRED_FOR.items())
    notes = [f"{name} dropped: {why}" for name, why in meta.get("channels_dropped", {}).items()]
    notes += list(meta.get("reader_notes", ()))     # what the reader skipped or repaired, with counts
    if meta.get("file_corruption"):
        notes.append("pyulog reports file corruption; data after the damage may be missing")
    if meta.get("acc_samples_dropped_nonincreasing"):
        notes.append(f"{meta['acc_samples_dropped_nonincreasing']} accelerometer samples with a "
                     f"non-increasing timestamp dropped")
    return LogSummary(
        source=log.source, format=fmt, samples=len(log), duration_s=log.duration_s,
        rate_hz=log.rate_hz, t_start_s=float(log.t_s[0]), t_end_s=float(log.t_s[-1]),
        channels=channels, lacking=tuple(c for c in STANDARD_CHANNELS if c not in log),
        purposes=purposes, modes=_mode_durations(log),
        mode_source=meta.get("mode_source", "csv column 'mode'" if log.mode is not None else None),
        topics_used=dict(meta.get("topics_used", {})), nav_states=dict(meta.get("nav_states", {})),
        servo_check=_servo_check(log, vehicle), notes=tuple(notes), gaps=_gap_summary(log))


def _gap_summary(log: FlightLog) -> dict:
    """Count, longest and total missing time of the time base's gaps, and the gaps themselves."""
    g = log.gaps()
    return {"count": g.count, "longest_s": g.longest_s(), "missing_s": float(np.sum(g.missing_s)),
            "median_step_s": g.step_s if np.isfinite(g.step_s) else None, "gap_factor": GAP_FACTOR,
            "gaps": g.to_list()}


def _channel_info(log: FlightLog, name: str, source: str, topic_rate: float | None) -> ChannelInfo:
    ok = np.isfinite(log[name])
    t = log.t_s[ok]
    rate = topic_rate
    if rate is None and t.size > 1:
        rate = float(1.0 / np.median(np.diff(t)))
    return ChannelInfo(name, source, rate, float(ok.mean()),
                       float(t[0]) if t.size else None, float(t[-1]) if t.size else None)


def _mode_durations(log: FlightLog) -> tuple[tuple[str, float], ...]:
    """Seconds per mode: each sample's mode holds until the next sample (sum = duration)."""
    if log.mode is None or len(log) < 2:
        return ()
    dt = np.diff(log.t_s)
    modes = log.mode[:-1].astype(str)
    return tuple((m, float(dt[modes == m].sum())) for m in log.modes_present())


def _servo_check(log: FlightLog, vehicle) -> dict | None:
    present = [c for c in SERVO_CMD if c in log]
    if vehicle is None or not present:
        return None
    lo, hi = vehicle.servo.command_range_us
    cmds = log.stack(present)
    finite = np.isfinite(cmds)
    slack_lo, slack_hi = RANGE_RELATIVE_TOLERANCE * abs(lo), RANGE_RELATIVE_TOLERANCE * abs(hi)
    outside = finite & ((cmds < lo - slack_lo) | (cmds > hi + slack_hi))
    return {"command_range_us": [float(lo), float(hi)],
            "fraction_outside": float(outside.sum() / max(finite.sum(), 1)),
            "min_us": float(np.nanmin(cmds)) if finite.any() else None,
            "max_us": float(np.nanmax(cmds)) if finite.any() else None}


@dataclass(frozen=True)
class ConvertResult:
    input: str
    output: str
    samples: int
    duration_s: float
    channels: tuple[str, ...]
    has_mode: bool

    def to_dict(self) -> dict:
        return {"input": self.input, "output": self.output, "samples": self.samples,
                "duration_s": self.duration_s, "channels": list(self.channels), "mode": self.has_mode}


def convert_log(src, dst) -> ConvertResult:
    """Read ``src`` and write it to ``dst``, formats by extension (.csv / .ulg, either way).

    Refuses to overwrite the input. ULog values are float32, so a CSV -> ULog -> CSV trip keeps
    values to float32 precision and times to 0.5 us.
    """
    from zgtool.io import read_log, write_log

    src, dst = Path(src), Path(dst)
    _check_log_path(src, must_exist=True)
    _check_log_path(dst, must_exist=False)
    if src.resolve() == dst.resolve() or (dst.exists() and os.path.samefile(src, dst)):
        raise ZgtoolError(f"{dst}: output would overwrite the input file")
    log = read_log(src)
    write_log(log, dst)
    return ConvertResult(str(src), str(dst), len(log), log.duration_s, log.names, log.mode is not None)


def _check_log_path(path: Path, must_exist: bool) -> Path:
    if path.suffix.lower() not in LOG_SUFFIXES:
        raise ZgtoolError(f"{path}: unknown log format '{path.suffix}' (expected .csv or .ulg)")
    if must_exist and not path.exists():
        raise ZgtoolError(f"{path}: no such file")
    if path.is_dir():
        raise ZgtoolError(f"{path}: is a directory, expected a log file")
    return path
