"""The static thrust curve one rotor holds: a fitted model of thrust (and torque) against servo
command, its strictly rising (invertible) range and its inverse. Identification
(``zgtool.sysid.thrust``) makes one; the vehicle holds one; the simulator and the flight
computer's inversion evaluate it."""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.models import thrust_models as tm


FIT_KIND = "zgtool.thrust_curve_fit"
FIT_VERSION = 1
#: The monotone range is searched on this many grid points over the stand's command range.
RANGE_GRID = 4001
#: A usable curve rises monotonically over at least this share of the stand's command range ...
MIN_RANGE_FRACTION = 0.2
#: ... by at least this many residual RMSEs (a rise that noise alone does not make).
MIN_RISE_RMSE = 4.0


@dataclass(frozen=True, eq=False)
class ThrustCurveFit:
    """Fitted static curve of one rotor at the stand's air density and rotor speed.

    Commands outside the stand's command range are clipped to it (no extrapolation); thrusts
    outside the invertible range are clipped to it by the inverse.
    """

    model: str
    invertible_range_us: tuple[float, float]
    thrust_range_n: tuple[float, float]
    rmse_n: float
    thrust_fit: object = field(repr=False)
    command_range_us: tuple[float, float] = (0.0, 0.0)
    torque_fit: object | None = field(default=None, repr=False)
    torque_rmse_nm: float | None = None
    details: dict = field(default_factory=dict, repr=False)   # CV scores, residuals, hysteresis
    source: str = "<arrays>"

    def __post_init__(self):
        lo, hi = self.invertible_range_us
        grid = np.linspace(lo, hi, 4097)
        thrust = self.thrust_fit(grid)
        if not (hi > lo and np.all(np.diff(thrust) > 0)):
            raise ZgtoolError(f"{self.source}: thrust fit is not strictly increasing over its "
                              f"invertible range [{lo}, {hi}] us")
        object.__setattr__(self, "_grid", grid)
        object.__setattr__(self, "_grid_thrust", thrust)
        object.__setattr__(self, "_grid_thrust_list", thrust.tolist())   # for the float fast path
        object.__setattr__(self, "_memo", {})

    def memo(self, key, make):
        """``make()``, computed once per ``key`` for this fit (which never changes): the dense
        tables that every dispersed build of one vehicle shares (a Monte Carlo builds two
        models and an inverter per run from the same curve)."""
        if key not in self._memo:
            self._memo[key] = make()
        return self._memo[key]

    # -------------------------------------------------------------------------------- evaluation
    def _clip(self, command_us):
        lo, hi = self.command_range_us
        if isinstance(command_us, float | int):
            return float(min(max(command_us, lo), hi))
        return np.clip(command_us, lo, hi)

    def thrust_n(self, command_us):
        """Thrust (N) at the stand density for a command (us), float or array."""
        return self.thrust_fit(self._clip(command_us))

    def dthrust_dcommand(self, command_us):
        """Slope of the thrust curve, N per us (0 outside the stand range, where it is clipped)."""
        c = np.asarray(command_us, dtype=float)
        inside = (c >= self.command_range_us[0]) & (c <= self.command_range_us[1])
        slope = np.where(inside, self.thrust_fit.deriv(self._clip(c)), 0.0)
        return float(slope) if np.ndim(command_us) == 0 else slope

    def _need_torque(self):
        if self.torque_fit is None:
            raise ZgtoolError(f"{self.source}: the stand has no torque column, so the fit has no torque curve")
        return self.torque_fit

    def torque_nm(self, command_us):
        """Reaction-torque magnitude (N m) at the stand density."""
        return self._need_torque()(self._clip(command_us))

    def dtorque_dcommand(self, command_us):
        c = np.asarray(command_us, dtype=float)
        inside = (c >= self.command_range_us[0]) & (c <= self.command_range_us[1])
        slope = np.where(inside, self._need_torque().deriv(self._clip(c)), 0.0)
        return float(slope) if np.ndim(command_us) == 0 else slope

    def command_us(self, thrust_n):
        """Inverse over the invertible range: the command giving ``thrust_n`` (clipped to the range).

        Linear interpolation in a 4097-point table, then two Newton steps kept inside the table
        cell that brackets the root (safe where the slope is small; Newton's quadratic convergence
        takes the interpolation error of ~1e-6 us to rounding level).
        """
        if isinstance(thrust_n, float | int):
            return self._command_scalar(float(thrust_n))
        t = np.clip(np.asarray(thrust_n, dtype=float), *self.thrust_range_n)
        tt, gg = self._grid_thrust, self._grid
        i = np.clip(np.searchsorted(tt, t), 1, tt.size - 1)
        lo, hi = gg[i - 1], gg[i]
        x = np.interp(t, tt, gg)
        for _ in range(2):
            slope = self.thrust_fit.deriv(x)
            step = np.where(slope > 0, (self.thrust_fit(x) - t) / np.where(slope > 0, slope, 1.0), 0.0)
            x = np.clip(x - step, lo, hi)
        return float(x) if np.ndim(thrust_n) == 0 else x

    def _command_scalar(self, t: float) -> float:
        """``command_us`` for one float: the same table and Newton steps in plain floats."""
        t = min(max(t, self.thrust_range_n[0]), self.thrust_range_n[1])
        tt, gg = self._grid_thrust_list, self._grid
        i = min(max(bisect.bisect_left(tt, t), 1), len(tt) - 1)
        lo, hi = float(gg[i - 1]), float(gg[i])
        x = lo + (hi - lo) * (t - tt[i - 1]) / (tt[i] - tt[i - 1])
        for _ in range(2):
            slope = self.thrust_fit.deriv(x)
            if slope > 0:
                x = min(max(x - (self.thrust_fit(x) - t) / slope, lo), hi)
        return float(x)

    def table(self, n: int = 2001):
        """``(cmd_us, thrust_n, torque_nm)`` on a uniform grid over the invertible range."""
        return self.memo(("table", int(n)), lambda: _read_only(self._table(int(n))))

    def _table(self, n: int):
        cmd = np.linspace(*self.invertible_range_us, n)
        return cmd, np.asarray(self.thrust_fit(cmd)), np.asarray(self._need_torque()(cmd))

    def inverse_table(self, n: int | None = None):
        """``(thrust_n, command_us)``, strictly increasing, dense enough that linear interpolation
        in it is within 0.02% of the thrust range (ten times inside the 0.2% the controller needs)."""
        n = n or inverse_points_needed(self, 2e-4)
        thrust = np.linspace(*self.thrust_range_n, n)
        return thrust, np.asarray(self.command_us(thrust))

    # ---------------------------------------------------------------------------------- files
    def to_dict(self) -> dict:
        out = {"kind": FIT_KIND, "version": FIT_VERSION, "source": self.source, "model": self.model,
               "rmse_n": self.rmse_n, "invertible_range_us": list(self.invertible_range_us),
               "thrust_range_n": list(self.thrust_range_n), "command_range_us": list(self.command_range_us),
               "thrust_fit": self.thrust_fit.to_dict(),
               "torque_model": None if self.torque_fit is None else self.torque_fit.name,
               "torque_rmse_nm": self.torque_rmse_nm,
               "torque_fit": None if self.torque_fit is None else self.torque_fit.to_dict()}
        out.update(self.details)
        return out

    def to_json(self, path) -> None:
        from zgtool.io.atomic import write_json

        write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, d: dict, where: str = "<dict>") -> "ThrustCurveFit":
        if not isinstance(d, dict) or d.get("kind") != FIT_KIND:
            raise ZgtoolError(f"{where}: field 'kind': not a zgtool thrust curve fit (expected '{FIT_KIND}')")
        try:
            torque = d.get("torque_fit")
            details = {k: v for k, v in d.items() if k not in _CORE_KEYS}
            return cls(model=str(d["model"]), invertible_range_us=_pair(d["invertible_range_us"]),
                       thrust_range_n=_pair(d["thrust_range_n"]), rmse_n=float(d["rmse_n"]),
                       thrust_fit=tm.model_from_dict(d["thrust_fit"], f"{where}: field 'thrust_fit'"),
                       command_range_us=_pair(d["command_range_us"]),
                       torque_fit=None if torque is None else tm.model_from_dict(torque, f"{where}: field 'torque_fit'"),
                       torque_rmse_nm=None if d.get("torque_rmse_nm") is None else float(d["torque_rmse_nm"]),
                       details=details, source=str(d.get("source", where)))
        except KeyError as exc:
            raise ZgtoolError(f"{where}: field '{exc.args[0]}': missing") from None
        except (TypeError, ValueError) as exc:
            raise ZgtoolError(f"{where}: malformed thrust curve fit ({exc})") from None

    @classmethod
    def from_json(cls, path) -> "ThrustCurveFit":
        """Read a fit file through zgtool's one JSON reader (encoding, nesting and syntax checked)."""
        from zgtool.io.structured import read_json

        return cls.from_dict(read_json(path, "fit file"), str(path))


_CORE_KEYS = {"kind", "version", "source", "model", "rmse_n", "invertible_range_us", "thrust_range_n",
              "command_range_us", "thrust_fit", "torque_model", "torque_rmse_nm", "torque_fit"}


def _pair(v) -> tuple[float, float]:
    a, b = v
    return float(a), float(b)


def inverse_points_needed(fit: ThrustCurveFit, tolerance: float) -> int:
    """Points of a uniform-in-thrust inverse table so that linear interpolation errs by less than
    ``tolerance`` times the thrust range. Linear interpolation errs by at most h^2/8 max|f''|
    (e.g. Burden and Faires, Numerical Analysis, Thm 3.3 with n = 1); here the error is measured
    in thrust, |T(c_interp) - T_target|, and checked directly on midpoints, doubling until it holds."""
    t_lo, t_hi = fit.thrust_range_n
    span = t_hi - t_lo
    n = 257
    while n < 2 ** 20:
        thrust = np.linspace(t_lo, t_hi, n)
        cmd = fit.command_us(thrust)
        # Quarter, half and three-quarter points of every cell: the error peaks inside the cell.
        probe = (thrust[:-1, None] + np.diff(thrust)[:, None] * np.array([0.25, 0.5, 0.75])).ravel()
        err = np.abs(fit.thrust_n(np.interp(probe, thrust, cmd)) - probe)
        if err.max() <= tolerance * span:
            return n
        n = 2 * n - 1
    return n


# ------------------------------------------------------------------------------ invertible range

def invertible_range(model, command_range_us, rmse_n: float, source: str = "<arrays>"):
    """The longest-rising stretch of the fit where its slope is > 0, as (lo_us, hi_us).

    Refuses (ZgtoolError) a curve that is nowhere monotone: no stretch covers MIN_RANGE_FRACTION
    of the command range while rising by MIN_RISE_RMSE residual RMSEs.
    """
    lo, hi = command_range_us
    grid = np.linspace(lo, hi, RANGE_GRID)
    rising = model.deriv(grid) > 0
    edges = np.flatnonzero(np.diff(np.r_[0, rising.astype(int), 0]))
    runs = list(zip(edges[::2], edges[1::2] - 1))       # inclusive index ranges where slope > 0
    thrust = model(grid)
    best = max(runs, key=lambda r: thrust[r[1]] - thrust[r[0]], default=None)
    if best is not None:
        a, b = best
        span_us, rise_n = grid[b] - grid[a], thrust[b] - thrust[a]
        if span_us >= MIN_RANGE_FRACTION * (hi - lo) and rise_n >= MIN_RISE_RMSE * rmse_n:
            return float(grid[a]), float(grid[b])
    else:
        span_us = rise_n = 0.0
    raise ZgtoolError(
        f"{source}: thrust is nowhere monotone in command: the longest rising stretch of the fitted "
        f"curve ({getattr(model, 'name', model)}) spans {span_us:.0f} us of {hi - lo:.0f} us and rises "
        f"{rise_n:.3g} N against a residual RMS of {rmse_n:.3g} N (needs {MIN_RANGE_FRACTION:.0%} of the "
        f"range and {MIN_RISE_RMSE:g} RMS); is the thrust sign or the command column wrong?")


def _read_only(arrays: tuple) -> tuple:
    """The arrays, marked read-only (they are shared by every caller of a memoized table)."""
    for a in arrays:
        a.flags.writeable = False
    return arrays
