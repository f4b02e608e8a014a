"""``FlightLog``: one time base plus named channels in SI units (SPEC section 4.1 names)."""

from __future__ import annotations

from dataclasses import InitVar, dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.modes import MissionMode

# pandas loads only for ``to_pandas``: flying, scoring and writing a log do not need it
if TYPE_CHECKING:
    import pandas as pd

ACC = ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2")
GYRO = ("gyro_x_radps", "gyro_y_radps", "gyro_z_radps")
QUAT = ("q_w", "q_x", "q_y", "q_z")
POS = ("pos_n_m", "pos_e_m", "pos_d_m")
VEL = ("vel_n_mps", "vel_e_mps", "vel_d_mps")
SERVO_CMD = tuple(f"servo_cmd_us_{i}" for i in range(1, 5))
SERVO_POS = tuple(f"servo_pos_us_{i}" for i in range(1, 5))
ROTOR_RPM = tuple(f"rotor_rpm_{i}" for i in range(1, 5))
BATTERY = ("battery_v",)
#: The payload-grade accelerometer (SPEC 3 [payload_accelerometer], 4.1), body FRD, optional.
PAYLOAD_ACC = ("payload_acc_x_mps2", "payload_acc_y_mps2", "payload_acc_z_mps2")
#: Every numeric channel SPEC section 4.1 names, in its column order.
STANDARD_CHANNELS = ACC + GYRO + QUAT + POS + VEL + SERVO_CMD + SERVO_POS + BATTERY + ROTOR_RPM + PAYLOAD_ACC
MODES = tuple(m.value for m in MissionMode)

#: Channels each consumer needs (SPEC section 4.1, "required for").
REQUIRED_FOR = {
    "report": ACC,
    "diagnose": ACC + GYRO + QUAT + POS + VEL + SERVO_CMD,
    "replay": GYRO + QUAT + POS + VEL + SERVO_CMD,
    "faults": SERVO_CMD,
    "geofence": POS,
}

#: A step longer than this many median sample intervals is a gap in the data (issue 12).
GAP_FACTOR = 1.5


@dataclass(frozen=True)
class SampleGaps:
    """Steps of a time base longer than ``GAP_FACTOR`` median intervals.

    ``index[k]`` is the sample before gap k, so the gap runs from ``t[index]`` to ``t[index + 1]``;
    ``missing_s`` is each gap's length less the one median interval a normal step takes.
    """

    index: np.ndarray
    start_s: np.ndarray
    end_s: np.ndarray
    step_s: float

    @property
    def missing_s(self) -> np.ndarray:
        return self.end_s - self.start_s - self.step_s

    @property
    def count(self) -> int:
        return int(self.index.size)

    def longest_s(self) -> float:
        return float(np.max(self.end_s - self.start_s)) if self.count else 0.0

    def to_list(self) -> list[dict]:
        return [{"start_s": float(a), "end_s": float(b)} for a, b in zip(self.start_s, self.end_s)]


def find_gaps(t_s: np.ndarray, factor: float = GAP_FACTOR) -> SampleGaps:
    """The one gap finder: steps of ``t_s`` longer than ``factor`` times the median step."""
    t = np.asarray(t_s, dtype=float)
    dt = np.diff(t)
    step = float(np.median(dt)) if dt.size else float("nan")
    idx = np.flatnonzero(dt > factor * step) if dt.size else np.array([], dtype=int)
    return SampleGaps(idx, t[idx], t[idx + 1], step)


#: A logged attitude quaternion is a unit quaternion up to float32 rounding and filter drift; a
#: norm outside [0.5, 2] (e.g. all zeros) is no rotation at all and would divide by zero downstream.
_QUAT_NORM_RANGE = (0.5, 2.0)


def _check_quaternion(source: str, chans: dict) -> None:
    """Refuse a row whose quaternion is not a rotation (rows with a missing component are gaps,
    handled by the readers of each purpose)."""
    if not all(q in chans for q in QUAT):
        return
    norm = np.sqrt(sum(chans[q] ** 2 for q in QUAT))
    lo, hi = _QUAT_NORM_RANGE
    bad = np.flatnonzero(np.isfinite(norm) & ((norm < lo) | (norm > hi)))
    if bad.size:
        raise ZgtoolError(f"{source}: field 'q_w', row {bad[0] + 1}: quaternion norm {norm[bad[0]]:.3g} is not "
                          f"a rotation (a unit quaternion is expected; {bad.size} such rows)")


@dataclass(frozen=True, eq=False)
class FlightLog:
    """A flight: ``t_s`` (strictly increasing, s) and float channels of the same length.

    ``mode`` is an optional array of phase names (SPEC section 4.1). ``meta`` carries what the
    reader learnt (source format, topics used, ...). Arrays are read-only: copies of the ones
    given, unless ``copy=False`` (readers handing over arrays nobody else holds: the arrays
    themselves are then made read-only, and a 1 h, 1 kHz log is not copied twice).
    """

    t_s: np.ndarray
    channels: Mapping[str, np.ndarray]
    mode: np.ndarray | None = None
    source: str = "<memory>"
    meta: Mapping[str, object] = field(default_factory=dict)
    copy: InitVar[bool] = True

    def __post_init__(self, copy: bool):
        own = True if copy else None        # numpy: None copies only to convert
        t = np.array(self.t_s, dtype=float, copy=own)
        if t.ndim != 1 or t.size == 0:
            raise ZgtoolError(f"{self.source}: field 't_s': needs a non-empty 1-D time base")
        bad = np.flatnonzero(~(np.diff(t) > 0))
        if bad.size:
            raise ZgtoolError(f"{self.source}: field 't_s', row {bad[0] + 2}: time is not strictly increasing")
        t.flags.writeable = False
        chans = {}
        for name, values in self.channels.items():
            arr = np.array(values, dtype=float, copy=own)
            if arr.shape != t.shape:
                raise ZgtoolError(f"{self.source}: field '{name}': {arr.size} samples for {t.size} times")
            arr.flags.writeable = False
            chans[name] = arr
        _check_quaternion(self.source, chans)
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "channels", MappingProxyType(chans))
        if self.mode is not None:
            mode = np.asarray(self.mode, dtype=object)
            if mode.shape != t.shape:
                raise ZgtoolError(f"{self.source}: field 'mode': {mode.size} samples for {t.size} times")
            object.__setattr__(self, "mode", mode)
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.channels[name]
        except KeyError:
            raise ZgtoolError(f"{self.source}: no channel '{name}'") from None

    def __contains__(self, name: str) -> bool:
        return name in self.channels

    def __len__(self) -> int:
        return self.t_s.size

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.channels)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def rate_hz(self) -> float:
        """Median sample rate of the time base."""
        return float(1.0 / np.median(np.diff(self.t_s))) if len(self) > 1 else float("nan")

    def gaps(self) -> SampleGaps:
        """Sample gaps of the time base (:func:`find_gaps`)."""
        return find_gaps(self.t_s)

    def stack(self, names: Iterable[str]) -> np.ndarray:
        """Columns ``names`` as an (N, k) array."""
        return np.column_stack([self[n] for n in names])

    def missing(self, names: Iterable[str]) -> list[str]:
        return [n for n in names if n not in self.channels]

    def require(self, purpose: str, names: Iterable[str] | None = None) -> None:
        """Refuse the log (ZgtoolError naming the missing channels) if ``purpose`` cannot run."""
        names = REQUIRED_FOR[purpose] if names is None else tuple(names)
        lacking = self.missing(names)
        if lacking:
            raise ZgtoolError(f"{self.source}: field '{lacking[0]}': missing, needed for {purpose} "
                              f"(lacking: {', '.join(lacking)})")

    def modes_present(self) -> list[str]:
        if self.mode is None:
            return []
        seen = dict.fromkeys(str(m) for m in self.mode)
        return list(seen)

    def slice_time(self, t0: float, t1: float) -> "FlightLog":
        keep = (self.t_s >= t0) & (self.t_s <= t1)
        return FlightLog(self.t_s[keep], {k: v[keep] for k, v in self.channels.items()},
                         None if self.mode is None else self.mode[keep], self.source, self.meta, copy=False)

    def column_order(self) -> list[str]:
        """The channels in SPEC section 4.1 order: standard channels, then extras (t_s and mode
        are not channels)."""
        ordered = [n for n in STANDARD_CHANNELS if n in self.channels]
        return ordered + [n for n in self.channels if n not in ordered]

    def to_pandas(self) -> pd.DataFrame:
        """Columns in SPEC section 4.1 order (t_s first, standard channels, extras, mode)."""
        import pandas as pd

        df = pd.DataFrame({"t_s": self.t_s, **{n: self.channels[n] for n in self.column_order()}})
        if self.mode is not None:
            df["mode"] = self.mode.astype(str)
        return df
