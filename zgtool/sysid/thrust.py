"""Static thrust curve: fit, model selection by cross-validation, invertible range and inverse.

``ThrustCurveEstimator().fit(command_us, thrust_n, torque_nm)`` chooses among the candidate
families of ``thrust_models`` by grouped K-fold cross-validation and leaves a ``ThrustCurveFit``
in ``.result_``; ``fit_stand_file(path)`` does the same from a stand CSV (``stand_io``). The fit
is what the simulator's rotor model, the tuner's linearization and the flight controller's static
inversion (seed, "System Identification of actuators": "the thrust curve was linearized through
static inversion") all use.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zgtool.atmosphere import density_ratio
from zgtool.errors import ZgtoolError
from zgtool.io.cache import cached_json, content_key
from zgtool.models.thrust_curve import FIT_KIND, FIT_VERSION, ThrustCurveFit, inverse_points_needed, invertible_range
from zgtool.sysid.thrust_select import FOLDS, SELECTION_VERSION, select_model
from zgtool.sysid.stand_io import StandData, read_stand
from zgtool.version import __version__

# ------------------------------------------------------------------------------------ statistics

def residual_stats(x: np.ndarray, r: np.ndarray) -> dict:
    """Residual summary; lag-1 autocorrelation (in command order) near 0 says no structure is left."""
    order = np.argsort(x, kind="stable")
    rs = r[order] - r.mean()
    denom = float(rs @ rs)
    lag1 = float(rs[1:] @ rs[:-1] / denom) if denom > 0 else 0.0
    worst = int(np.argmax(np.abs(r)))
    return {"rmse": float(np.sqrt(np.mean(r * r))), "mean": float(r.mean()), "std": float(r.std()),
            "max_abs": float(abs(r[worst])), "max_abs_at_command_us": float(x[worst]),
            "p95_abs": float(np.percentile(np.abs(r), 95)),
            "lag1_autocorrelation": lag1, "n": int(r.size)}


def pass_direction(command_us: np.ndarray) -> np.ndarray:
    """+1 for points reached by raising the command, -1 by lowering it (measurement order).

    The first point takes the direction of the first change; repeats keep the current direction.
    """
    d = np.sign(np.diff(command_us))
    first = d[np.flatnonzero(d)[0]] if np.any(d) else 1.0
    out = np.empty(command_us.size)
    out[0] = first
    for i in range(1, command_us.size):
        out[i] = d[i - 1] if d[i - 1] != 0 else out[i - 1]
    return out


def hysteresis(command_us: np.ndarray, values: np.ndarray) -> dict | None:
    """Up minus down pass at equal commands: mean and max |difference| (None if not an up/down sweep)."""
    direction = pass_direction(command_us)
    if np.count_nonzero(np.diff(direction)) > 6:
        return None          # many reversals: not a sweep, up/down passes are not defined
    levels = np.round(command_us, 6)
    diffs, at = [], []
    for c in np.unique(levels):
        up = values[(levels == c) & (direction > 0)]
        down = values[(levels == c) & (direction < 0)]
        if up.size and down.size:
            diffs.append(up.mean() - down.mean())
            at.append(float(c))
    if not diffs:
        return None
    diffs = np.asarray(diffs)
    i = int(np.argmax(np.abs(diffs)))
    return {"levels": len(diffs), "mean_up_minus_down": float(diffs.mean()),
            "mean_abs": float(np.mean(np.abs(diffs))), "max_abs": float(abs(diffs[i])),
            "max_at_command_us": at[i]}


# ------------------------------------------------------------------------------------ estimator

def _as_points(name: str, v, n: int | None, source: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).ravel()
    if n is not None and a.size != n:
        raise ZgtoolError(f"{source}: {name} has {a.size} points, command_us has {n}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ZgtoolError(f"{source}: field '{name}', row {bad[0] + 1}: not a finite number")
    return a


class ThrustCurveEstimator:
    """``fit(command_us, thrust_n, torque_nm=None)`` -> self; the ThrustCurveFit is ``result_``.

    Torque is fitted as a magnitude: a stand whose torque is mostly negative (its sign is the
    rotation direction) is negated first. ``folds`` is K of the grouped K-fold CV.
    """

    def __init__(self, folds: int = FOLDS, source: str = "<arrays>"):
        self.folds = int(folds)
        self.source = source

    def fit(self, command_us, thrust_n, torque_nm=None) -> "ThrustCurveEstimator":
        x = _as_points("command_us", command_us, None, self.source)
        y = _as_points("thrust_n", thrust_n, x.size, self.source)
        sel = select_model(x, y, "thrust", self.folds, self.source)
        model = sel.model
        resid = model(x) - y
        rmse = float(np.sqrt(np.mean(resid ** 2)))
        crange = (float(x.min()), float(x.max()))
        lo, hi = invertible_range(model, crange, rmse, self.source)
        details = {"n_points": int(x.size), "cv_folds": self.folds, "cv_scores": sel.table(),
                   "thrust_residuals": residual_stats(x, resid),
                   "thrust_hysteresis": hysteresis(x, y)}
        torque_fit = torque_rmse = None
        if torque_nm is not None:
            q = _as_points("torque_nm", torque_nm, x.size, self.source)
            q = -q if np.median(q) < 0 else q
            tsel = select_model(x, q, "torque", self.folds, self.source)
            torque_fit = tsel.model
            tres = torque_fit(x) - q
            torque_rmse = float(np.sqrt(np.mean(tres ** 2)))
            details.update(torque_cv_scores=tsel.table(), torque_residuals=residual_stats(x, tres),
                           torque_hysteresis=hysteresis(x, q))
            self.torque_selection_ = tsel
        self.selection_ = sel
        self.result_ = ThrustCurveFit(
            model=model.name, invertible_range_us=(lo, hi),
            thrust_range_n=(float(model(lo)), float(model(hi))), rmse_n=rmse, thrust_fit=model,
            command_range_us=crange, torque_fit=torque_fit, torque_rmse_nm=torque_rmse,
            details=details, source=self.source)
        return self


def fit_stand(stand: StandData, folds: int = FOLDS) -> ThrustCurveFit:
    est = ThrustCurveEstimator(folds=folds, source=stand.source)
    return est.fit(stand.command_us, stand.thrust_n, stand.torque_nm).result_


def fit_stand_file(path, **read_options) -> ThrustCurveFit:
    """Fit a stand CSV (SPEC section 3 columns by default; ``read_options`` as ``stand_io.read_stand``)."""
    return fit_stand(read_stand(path, **read_options))


def fit_stand_file_cached(path) -> ThrustCurveFit:
    """``fit_stand_file`` of a SPEC 3 stand CSV, computed once per file content (zgtool.io.cache):
    the fit is deterministic, so the cached JSON is the fit (it round-trips exactly)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ZgtoolError(f"{path}: cannot read the stand file ({exc.strerror})") from None
    key = content_key(FIT_KIND, str(FIT_VERSION), str(FOLDS), str(SELECTION_VERSION), __version__, data)
    d = cached_json("thrust_fits", key, lambda: fit_stand_file(path).to_dict())
    try:
        fit = ThrustCurveFit.from_dict(d, str(path))
    except ZgtoolError:          # a damaged cache entry: refit, never fail on the cache
        fit = fit_stand_file(path)
    return dataclasses.replace(fit, source=str(path))


# ------------------------------------------------------------------- identification (the command)

#: The inverse CSV must reproduce thrust to this share of the thrust range by linear interpolation.
INVERSE_TOLERANCE = 2e-3


def inverse_csv_text(fit: ThrustCurveFit) -> str:
    """CSV ``thrust_n,command_us``, strictly increasing in both, 10x inside INVERSE_TOLERANCE."""
    thrust, cmd = fit.inverse_table(inverse_points_needed(fit, INVERSE_TOLERANCE / 10.0))
    rows = [f"{t:.9g},{c:.9g}" for t, c in zip(thrust, cmd)]
    back = np.array([[float(v) for v in r.split(",")] for r in rows])
    if not (np.all(np.diff(back[:, 0]) > 0) and np.all(np.diff(back[:, 1]) > 0)):
        raise ZgtoolError(f"{fit.source}: inverse table is not strictly increasing at 9 digits")
    return "thrust_n,command_us\n" + "\n".join(rows) + "\n"


def linearity(fit: ThrustCurveFit, command_us: np.ndarray, thrust_n: np.ndarray,
              inverse: tuple[np.ndarray, np.ndarray]) -> dict:
    """Linearity achieved on the stand data through the inverse table.

    For every stand point inside the invertible range, the thrust a controller would have
    commanded to send that servo command is read from the inverse table (linear interpolation,
    as the flight code does); the measured thrust against it should be the identity line, off
    only by the fit residual and the table's interpolation error.
    """
    t_tab, c_tab = inverse
    lo, hi = fit.invertible_range_us
    inside = (command_us >= lo) & (command_us <= hi)
    commanded = np.interp(command_us[inside], c_tab, t_tab)
    err = thrust_n[inside] - commanded
    span = fit.thrust_range_n[1] - fit.thrust_range_n[0]
    slope, offset = np.polyfit(commanded, thrust_n[inside], 1) if inside.sum() > 2 else (np.nan, np.nan)
    return {"n": int(inside.sum()), "rms_error_n": float(np.sqrt(np.mean(err ** 2))),
            "max_abs_error_n": float(np.max(np.abs(err))), "max_abs_error_of_range": float(np.max(np.abs(err)) / span),
            "line_slope": float(slope), "line_offset_n": float(offset),
            "commanded_n": commanded, "measured_n": thrust_n[inside]}


@dataclass(frozen=True, eq=False)
class ThrustIdentification:
    """What ``zgtool sysid thrust`` computes: the stand, its fit, the inverse table and checks."""

    stand: StandData
    fit: ThrustCurveFit
    inverse_csv: str
    linearity: dict
    vehicle_figures: dict | None = None

    @property
    def inverse(self) -> tuple[np.ndarray, np.ndarray]:
        a = np.loadtxt(self.inverse_csv.splitlines()[1:], delimiter=",", ndmin=2)
        return a[:, 0], a[:, 1]

    def to_dict(self) -> dict:
        out = self.fit.to_dict()
        lin = {k: v for k, v in self.linearity.items() if not isinstance(v, np.ndarray)}
        out.update(stand=self.stand.to_dict(), linearity=lin,
                   inverse_points=self.inverse_csv.count("\n") - 1, inverse_tolerance_of_range=INVERSE_TOLERANCE)
        if self.vehicle_figures is not None:
            out["vehicle"] = self.vehicle_figures
        return out

    def plot(self):
        """The four-panel fit figure (thrust and torque fits, residuals, inverse) as a Figure."""
        from zgtool.sysid.thrust_plot import thrust_figure

        return thrust_figure(self)

    def to_pandas(self):
        """The stand points with the fit and residual per point."""
        df = self.stand.to_pandas()
        df["thrust_fit_n"] = self.fit.thrust_n(self.stand.command_us)
        df["residual_n"] = df["thrust_n"] - df["thrust_fit_n"]
        df["pass"] = np.where(pass_direction(self.stand.command_us) > 0, "up", "down")
        return df


def vehicle_figures(fit: ThrustCurveFit, vehicle) -> dict:
    """Hover command per rotor for ``vehicle`` with this curve, at launch-altitude density.

    Thrust scales with air density at constant speed and pitch (T = C_T rho A (Omega R)^2,
    Leishman, Principles of Helicopter Aerodynamics, 2nd ed., ch. 2), so the stand thrust
    needed is the hover thrust divided by the density ratio.
    """
    ratio = density_ratio(vehicle.thrust_curve.stand_air_density_kg_m3, vehicle.mission.launch_altitude_m)
    hover = vehicle.weight_n / 4.0
    t_lo, t_hi = fit.thrust_range_n
    return {"source": vehicle.source, "hover_thrust_per_rotor_n": hover, "density_ratio": ratio,
            "hover_command_us": float(fit.command_us(hover / ratio)),
            "hover_inside_range": bool(t_lo <= hover / ratio <= t_hi),
            "static_thrust_to_weight": 4.0 * t_hi * ratio / vehicle.weight_n}


def identify_thrust(path, *, folds: int = FOLDS, vehicle=None, **read_options) -> ThrustIdentification:
    """Read a stand file, fit and invert the curve, build the inverse CSV and the linearity check."""
    stand = read_stand(path, **read_options)
    fit = fit_stand(stand, folds=folds)
    text = inverse_csv_text(fit)
    result = ThrustIdentification(stand, fit, text, {})
    lin = linearity(fit, stand.command_us, stand.thrust_n, result.inverse)
    figures = vehicle_figures(fit, vehicle) if vehicle is not None else None
    return ThrustIdentification(stand, fit, text, lin, figures)
