"""Read a static thrust-stand file into stand points (command, thrust, torque, rpm), SI units.

Any table ``zgtool.io.table`` reads (comma, semicolon, tab or whitespace separated, with a
header row); columns by name or by number counted from 1. Two layouts are read:

* points: one row per measurement, SPEC section 3 columns ``command_us, thrust_n, torque_nm,
  rpm`` (``torque_nm`` and ``rpm`` optional); repeated commands and up/down passes allowed. Every
  cell must be a number: a missing column, a non-numeric cell or an empty/NaN cell is refused,
  naming the file, the column and the 1-based data row.
* steps: a time series that holds each command for a while, such as an RCbenchmark (Tyto) log
  (``Time (s), ESC signal (us), ... Thrust (gf), Torque (N m)``). Steps are found where the
  command changes; the first ``settle_s`` seconds after each change are dropped (the ESC, rotor
  and load cell are still settling) and the remaining samples are averaged; a step with fewer
  than ``MIN_STEP_SAMPLES`` settled samples is dropped. Those logs interleave sensors sampled at
  different rates, so an empty command or thrust cell only means that sensor did not report in
  that row: such rows are skipped (text that is not a number is still refused).

The layout is "steps" when the file has a time column and commands are held for at least
``MIN_RUN_ROWS`` consecutive rows (median run length); otherwise every row is a point (RCbenchmark
"steps test" exports that already hold one averaged row per command are points).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zgtool.constants import G0
from zgtool.errors import ZgtoolError, input_error
from zgtool.io.table import open_table

#: Force units to newtons: gram-force and kilogram-force use standard gravity (ISO 80000-4).
THRUST_UNITS = {"N": 1.0, "gf": G0 / 1000.0, "kgf": G0}
#: Torque units to N m; 1 ozf = 0.028349523125 kg * g0, 1 in = 0.0254 m (NIST SP 811 appendix B).
TORQUE_UNITS = {"Nm": 1.0, "Nmm": 1e-3, "kgfcm": G0 * 0.01, "ozfin": 0.028349523125 * G0 * 0.0254}
TIME_COLUMNS = ("t_s", "Time (s)")
MIN_RUN_ROWS = 5
MIN_STEP_SAMPLES = 3


@dataclass(frozen=True, eq=False)
class StandData:
    """Stand points in measurement order (SI); ``layout`` is "points" or "steps"."""

    source: str
    command_us: np.ndarray
    thrust_n: np.ndarray
    torque_nm: np.ndarray | None
    rpm: np.ndarray | None
    layout: str
    n_rows: int
    steps_dropped: int = 0
    settle_s: float | None = None

    def to_dict(self) -> dict:
        out = {"source": self.source, "layout": self.layout, "n_rows": self.n_rows,
               "n_points": int(self.command_us.size), "has_torque": self.torque_nm is not None}
        if self.layout == "steps":
            out.update(settle_s=self.settle_s, steps_dropped=self.steps_dropped)
        if self.rpm is not None:
            out.update(rpm_mean=float(np.mean(self.rpm)), rpm_std=float(np.std(self.rpm)))
        return out

    def to_pandas(self):
        import pandas as pd

        cols = {"command_us": self.command_us, "thrust_n": self.thrust_n}
        if self.torque_nm is not None:
            cols["torque_nm"] = self.torque_nm
        if self.rpm is not None:
            cols["rpm"] = self.rpm
        return pd.DataFrame(cols)


def _pick(table, given: str | None, default: str, required: bool) -> int | None:
    """Column index: the one the caller named (name or number from 1), else the default name."""
    if given is not None:
        return table.column(given)
    index = table.find(default) if default else None
    if index is None and required:
        table.column(default, hint=" (name it with the column option)")
    return index


def _median_run(command: np.ndarray) -> float:
    ok = command[~np.isnan(command)]
    if ok.size < 2:
        return 1.0
    edges = np.flatnonzero(np.diff(ok) != 0)
    return float(np.median(np.diff(np.r_[0, edges + 1, ok.size])))


def read_stand(path, *, command_col: str | None = None, thrust_col: str | None = None,
               torque_col: str | None = None, rpm_col: str | None = None, time_col: str | None = None,
               thrust_unit: str = "N", torque_unit: str = "Nm", settle_s: float = 1.0,
               separator: str | None = None) -> StandData:
    """Read a stand file (layouts in the module docstring); units converted to N and N m.

    Columns are named, or numbered from 1; ``separator`` (",", ";", tab or ``r"\\s+"``) is
    sniffed when not given (``zgtool.io.table``).
    """
    path = Path(path)
    if thrust_unit not in THRUST_UNITS:
        raise ZgtoolError(f"thrust unit '{thrust_unit}' unknown; use one of {', '.join(THRUST_UNITS)}")
    if torque_unit not in TORQUE_UNITS:
        raise ZgtoolError(f"torque unit '{torque_unit}' unknown; use one of {', '.join(TORQUE_UNITS)}")
    if settle_s < 0:
        raise ZgtoolError(f"settle time must be >= 0 s, got {settle_s}")
    table = open_table(path, separator=separator, header=True)
    picked = {"command": _pick(table, command_col, "command_us", True),
              "thrust": _pick(table, thrust_col, "thrust_n", True),
              "torque": _pick(table, torque_col, "torque_nm", False),
              "rpm": _pick(table, rpm_col, "rpm", False),
              "time": table.column(time_col) if time_col else next(
                  (i for i in map(table.find, TIME_COLUMNS) if i is not None), None)}
    picked = {key: i for key, i in picked.items() if i is not None}
    # Empty cells are legal here (sensors interleaved in time series); the layout decides below.
    data = table.read(picked.values(), allow_missing=picked.values())
    names = {key: table.label(i) for key, i in picked.items()}
    command = data[picked["command"]]
    steps = "time" in picked and _median_run(command) >= MIN_RUN_ROWS
    if not steps:
        _refuse_empty(path, command, names["command"])
    series = {"command": command, "thrust": data[picked["thrust"]] * THRUST_UNITS[thrust_unit]}
    if not steps:
        _refuse_empty(path, series["thrust"], names["thrust"])
    if "torque" in picked:
        series["torque"] = data[picked["torque"]] * TORQUE_UNITS[torque_unit]
    if "rpm" in picked:
        series["rpm"] = data[picked["rpm"]]
    if not steps:
        return _points(path, series, names.get("torque"), names.get("rpm"), data.n_rows)
    return _average_steps(path, data[picked["time"]], series, settle_s, data.n_rows, names["command"])


def _refuse_empty(path, values: np.ndarray, col: str) -> None:
    if values.size and np.isnan(values).all():
        raise input_error(path, "column holds no values", field=col)
    bad = np.flatnonzero(np.isnan(values))
    if bad.size:
        raise input_error(path, "missing value (empty or NaN)", field=col, row=int(bad[0]) + 1)


def _optional(path, series: dict, key: str, col: str | None, mask=None):
    """An optional column is used only when it is complete (points) or present (steps)."""
    if key not in series:
        return None
    values = series[key] if mask is None else series[key][mask]
    if mask is None:
        _refuse_empty(path, values, col)
    return values


def _points(path, series: dict, c_tor, c_rpm, n_rows: int) -> StandData:
    torque = _optional(path, series, "torque", c_tor)
    rpm = _optional(path, series, "rpm", c_rpm)
    return StandData(str(path), series["command"], series["thrust"], torque, rpm, "points", n_rows)


def _average_steps(path, t_s, series: dict, settle_s: float, n_rows: int, c_cmd: str) -> StandData:
    command = series["command"]
    have_cmd = ~np.isnan(command)
    if not have_cmd.any():
        raise input_error(path, "column holds no values", field=c_cmd)
    idx = np.flatnonzero(have_cmd)
    # A step starts where the command changes; its start time is that of its first commanded row.
    starts = idx[np.r_[True, np.diff(command[idx]) != 0]]
    ends = np.r_[starts[1:], idx[-1] + 1]
    out = {k: [] for k in ("command", "thrust", "torque", "rpm")}
    dropped = 0
    for a, b in zip(starts, ends):
        rows = np.arange(a, b)
        rows = rows[have_cmd[rows] & ~np.isnan(t_s[rows])]
        rows = rows[t_s[rows] >= t_s[a] + settle_s] if not np.isnan(t_s[a]) else rows[:0]
        # Each sensor is averaged over its own samples: thrust and torque come in different rows.
        thrust = series["thrust"][rows]
        thrust = thrust[~np.isnan(thrust)]
        if thrust.size < MIN_STEP_SAMPLES:
            dropped += 1
            continue
        out["command"].append(command[a])
        out["thrust"].append(np.mean(thrust))
        for key in ("torque", "rpm"):
            if key in series:
                vals = series[key][rows]
                vals = vals[~np.isnan(vals)]
                out[key].append(np.mean(vals) if vals.size else np.nan)
    if not out["command"]:
        raise ZgtoolError(f"{path}: no settled step: every command step has fewer than "
                          f"{MIN_STEP_SAMPLES} thrust samples after the {settle_s} s settling time")
    arrays = {k: np.asarray(v, dtype=float) for k, v in out.items()}
    torque = arrays["torque"] if "torque" in series and not np.isnan(arrays["torque"]).any() else None
    rpm = arrays["rpm"] if "rpm" in series and not np.isnan(arrays["rpm"]).any() else None
    return StandData(str(path), arrays["command"], arrays["thrust"], torque, rpm, "steps", n_rows,
                     steps_dropped=dropped, settle_s=settle_s)
