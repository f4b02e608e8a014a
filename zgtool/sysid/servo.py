"""Servo identification: gain, first-order time constant, backlash width (and optionally delay).

``ServoIdentifier().fit(data)`` fits the backlash-plus-lag model of ``servo_model`` to a record
of command and measured position:

1. Frequency domain (a starting point): Welch cross-spectra give the empirical transfer function
   and coherence; ``gain exp(-s d) / (tau s + 1)`` is fitted to the coherent bins
   (``servo_model.fit_frequency_response``), then refined on a coarse grid in the time domain.
2. Time domain (the answer): ``scipy.optimize.least_squares`` on the simulated position with
   gain, time constant, backlash width, position offset, a delay (free within +-1 sample, for
   the logging convention, or up to ``max_delay_s`` with ``fit_delay``), the initial position of
   every gap-free segment (the model restarts after a gap instead of inventing the command in
   it) and, for positions integrated from a rate sensor, a drift. A linear model alone is biased
   on small sweeps: the backlash removes ``deadband / 2`` of amplitude and adds phase lag that a
   linear fit books as a longer time constant. The fit starts from the frequency estimate and
   from several backlash widths.
3. Uncertainty: standard errors from the Jacobian with a heteroskedasticity-and-autocorrelation
   consistent (HAC) sandwich covariance, Bartlett kernel (Newey and West, Econometrica 55(3),
   1987), bandwidth by the AR(1) plug-in rule of Andrews (Econometrica 59(3), 1991, eqs. 6.2 and
   6.4); optionally a moving-block residual bootstrap (Kunsch, Ann. Statist. 17(3), 1989).
4. Fit quality: NRMSE ``||y - y_hat|| / ||y - mean(y)||``, variance accounted for, and residual
   whiteness by the Ljung-Box portmanteau statistic (Ljung and Box, Biometrika 65(2), 1978) and
   the share of autocorrelations outside +-1.96/sqrt(n) (Ljung, *System Identification*, 2nd
   ed., section 16.6).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd
from scipy import optimize, stats

from zgtool.errors import ZgtoolError, input_error
from zgtool.io.table import open_table
from zgtool.models.servo import (FrequencyEstimate, empirical_frequency_response,
                                      fit_frequency_response, simulate_servo, uniform_segments)

PHYSICAL = ("gain", "time_constant_s", "deadband_us", "offset_us", "delay_s", "drift_us_per_s")
NP = len(PHYSICAL)
UNITS = {"gain": "1", "time_constant_s": "s", "deadband_us": "us", "offset_us": "us", "delay_s": "s",
         "drift_us_per_s": "us/s"}
MAX_FREE_SEGMENTS = 20  # segments beyond these keep their measured first position (no parameter)
Z95 = 1.959963984540054  # two-sided 95 % normal quantile

MIN_SAMPLES = 50
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


#: Largest |command| or |position| accepted (us): one second, far beyond any PWM or encoder range.
MAX_PULSE_US = 1e6


@dataclass(frozen=True, eq=False)
class ServoData:
    """A servo record: times (s, strictly increasing, steps may be uneven), command and measured
    position (us; any constant offset between the two is estimated, not assumed away)."""

    t_s: np.ndarray
    command_us: np.ndarray
    position_us: np.ndarray
    source: str = "<memory>"
    fields: tuple = ("t_s", "command_us", "position_us")
    position_from_rate: bool = False  # integrated from a rate sensor: may drift (a fit parameter)

    def __post_init__(self):
        arrays = [np.array(a, dtype=float) for a in (self.t_s, self.command_us, self.position_us)]
        if any(a.ndim != 1 or a.shape != arrays[0].shape for a in arrays):
            raise ZgtoolError(f"{self.source}: time, command and position must be 1-D of one length")
        for name, a in zip(self.fields, arrays):
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise input_error(self.source, "missing or non-finite value", field=name, row=bad[0] + 1)
            a.flags.writeable = False
        t, u, y = arrays
        for name, a in zip(self.fields[1:], (u, y)):
            # a pulse width beyond a second is no servo signal, and squares of 1e303 overflow the fit
            bad = np.flatnonzero(np.abs(a) > MAX_PULSE_US)
            if bad.size:
                raise input_error(self.source, f"{a[bad[0]]:.3g} us is beyond +-{MAX_PULSE_US:g} us",
                                  field=name, row=bad[0] + 1)
        if t.size < MIN_SAMPLES:
            raise input_error(self.source, f"too short: {t.size} samples, need at least {MIN_SAMPLES}",
                              field=self.fields[0])
        bad = np.flatnonzero(~(np.diff(t) > 0))
        if bad.size:
            raise input_error(self.source, "time is not strictly increasing", field=self.fields[0],
                              row=bad[0] + 2)
        if np.ptp(u) == 0:
            raise input_error(self.source, f"no excitation: the command is constant at {u[0]:g}",
                              field=self.fields[1])
        if np.ptp(y) == 0:
            raise input_error(self.source, f"no response: the position is constant at {y[0]:g}",
                              field=self.fields[2])
        for name, a in zip(("t_s", "command_us", "position_us"), arrays):
            object.__setattr__(self, name, a)

    def to_pandas(self) -> pd.DataFrame:
        return pd.DataFrame({"t_s": self.t_s, "command_us": self.command_us, "position_us": self.position_us})


def load_servo_data(path, *, rotor: int | None = None, time_col: str | None = None,
                    command_col: str | None = None, position_col: str | None = None,
                    time_unit: str = "s", command_scale: float = 1.0, position_scale: float = 1.0,
                    position_is_rate: bool = False, start_s: float | None = None,
                    end_s: float | None = None) -> ServoData:
    """Read a servo record without modifying the file.

    Default: a sweep CSV (``t_s, command_us, position_us``, SPEC section 3) or a flight log
    (``servo_cmd_us_N``, ``servo_pos_us_N`` of ``rotor`` N, default 1; CSV or ULog via
    ``zgtool.io.read_log``). Naming any column switches to a generic delimited table (with or
    without a header row, ``zgtool.io.table``): columns by header name or by number counted
    from 1, time in ``time_unit``,
    command and position multiplied by their scales (to microseconds); ``position_is_rate``
    integrates a rate column (trapezoidal rule) into a position, up to a constant the fit's
    offset absorbs (and a ramp from the rate bias, which the fit then estimates as a drift).
    ``start_s``/``end_s`` keep only that time window (in the file's time, after the unit).
    """
    path = Path(path)
    if time_unit not in TIME_UNITS:
        raise ZgtoolError(f"unknown time unit '{time_unit}' (known: {', '.join(TIME_UNITS)})")
    if any(c is not None for c in (time_col, command_col, position_col)):
        t, u, y, fields = _read_columns(path, [time_col or "t_s", command_col or "command_us",
                                               position_col or "position_us"])
    else:
        t, u, y, fields = _read_servo_log(path, rotor)
    t = t * TIME_UNITS[time_unit]
    keep = (t >= (-np.inf if start_s is None else start_s)) & (t <= (np.inf if end_s is None else end_s))
    if not keep.all():
        t, u, y = t[keep], u[keep], y[keep]
    if position_is_rate and y.size > 1:
        y = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])
    return ServoData(t, u * command_scale, y * position_scale, str(path), tuple(fields), position_is_rate)


def _read_servo_log(path: Path, rotor: int | None):
    from zgtool.io import read_log

    log = read_log(path)
    if rotor is None and "command_us" in log and "position_us" in log:
        names = ("command_us", "position_us")
    else:
        n = 1 if rotor is None else int(rotor)
        if not 1 <= n <= 4:
            raise ZgtoolError(f"{path}: rotor {n} does not exist (rotors 1 to 4)")
        names = (f"servo_cmd_us_{n}", f"servo_pos_us_{n}")
    for name in names:
        if name not in log:
            raise input_error(path, "missing; a servo record needs 't_s, command_us, position_us' "
                              "(SPEC 3) or 'servo_cmd_us_N, servo_pos_us_N' (SPEC 4.1), or "
                              "--time-col/--command-col/--position-col", field=name)
    return log.t_s, log[names[0]], log[names[1]], ("t_s",) + names


def _read_columns(path: Path, specs):
    """Generic table (``zgtool.io.table``: separator sniffed, header row if the first row is not
    all numbers); columns by header name or by number counted from 1; no missing values."""
    table = open_table(path)
    index = [table.column(spec) for spec in specs]
    data = table.read(index)
    return data[index[0]], data[index[1]], data[index[2]], [table.label(i) for i in index]


@dataclass(frozen=True)
class ServoFit:
    """The identified servo (SPEC section 5 keys in ``to_dict``) and how well it fits."""

    time_constant_s: float
    deadband_us: float
    gain: float
    offset_us: float
    delay_s: float
    drift_us_per_s: float
    center_us: float
    stderr: Mapping[str, float]
    uncertainty_method: str
    fit_nrmse: float
    vaf_pct: float
    residual_rms_us: float
    ljung_box: Mapping[str, float]
    frequency: FrequencyEstimate | None
    linear_only: Mapping[str, float]
    data_summary: Mapping[str, object] = field(default_factory=dict)

    def interval(self, name: str) -> tuple[float, float]:
        """95 % normal interval; the time constant and backlash width are clipped at 0."""
        v, s = getattr(self, name), self.stderr.get(name, float("nan"))
        lo, hi = v - Z95 * s, v + Z95 * s
        return (max(lo, 0.0) if name in ("deadband_us", "time_constant_s") else lo, hi)

    def simulate(self, t_s, command_us, initial_position_us=None):
        """The identified model's position for a command (without the sensor drift)."""
        return simulate_servo(t_s, command_us, self.time_constant_s, self.deadband_us, self.gain,
                              self.delay_s, self.offset_us, initial_position_us, self.center_us)

    def to_dict(self) -> dict:
        names = [n for n in PHYSICAL if n in self.stderr]
        return {
            "time_constant_s": self.time_constant_s, "deadband_us": self.deadband_us,
            "gain": self.gain, "fit_nrmse": self.fit_nrmse, "offset_us": self.offset_us,
            "delay_s": self.delay_s, "drift_us_per_s": self.drift_us_per_s, "center_us": self.center_us,
            "uncertainty": {n: {"stderr": self.stderr[n], "ci95": list(self.interval(n))} for n in names},
            "uncertainty_method": self.uncertainty_method,
            "vaf_pct": self.vaf_pct, "residual_rms_us": self.residual_rms_us,
            "residual_whiteness": dict(self.ljung_box),
            "frequency_domain": None if self.frequency is None else self.frequency.to_dict(),
            "linear_only": dict(self.linear_only), "data": dict(self.data_summary),
        }

    def to_pandas(self) -> pd.DataFrame:
        rows = []
        for n in PHYSICAL:
            if n in self.stderr:
                lo, hi = self.interval(n)
                rows.append({"parameter": n, "value": getattr(self, n), "stderr": self.stderr[n],
                             "ci95_lo": lo, "ci95_hi": hi, "unit": UNITS[n]})
        return pd.DataFrame(rows)


class ServoIdentifier:
    """Fit ``position = center + offset + gain (lag(delay(backlash(command))) - center)``.

    ``center_us``: the command the offset is quoted at (default: mid-range of the command; the
    CLI passes the vehicle's neutral). ``fit_delay``: free the delay up to ``max_delay_s``.
    ``fit_drift``: fit a position ramp (default: when the position was integrated from a rate).
    ``gap_s``: a step longer than this splits the record (default: 5 median steps); each piece
    gets its own initial position. ``bootstrap``: number of moving-block bootstrap refits (0:
    HAC standard errors only); needs ``rng``.
    Learned: ``time_constant_s_``, ``deadband_us_``, ``gain_``, ``offset_us_``, ``delay_s_``,
    ``result_`` (ServoFit), ``simulated_`` (model position at the data times), ``spectrum_``
    (freq_hz, H, coherence) of the data and ``model_spectrum_`` of the simulated model.
    """

    def __init__(self, *, fit_delay: bool = False, gap_s: float | None = None, bootstrap: int = 0,
                 rng: np.random.Generator | None = None, max_delay_s: float = 0.5,
                 center_us: float | None = None, fit_drift: bool | None = None):
        if bootstrap and rng is None:
            raise ValueError("bootstrap needs an injected numpy Generator (rng)")
        self.fit_delay, self.gap_s, self.bootstrap, self.rng = fit_delay, gap_s, bootstrap, rng
        self.max_delay_s, self.center_us, self.fit_drift = max_delay_s, center_us, fit_drift

    def plot(self):
        """Bode plot with coherence, the time record, a zoom on the largest move and the residual,
        as a matplotlib Figure (after ``fit``)."""
        from zgtool.sysid.servo_plot import servo_figure

        return servo_figure(self)

    def fit(self, data: ServoData) -> "ServoIdentifier":
        t, u, y = data.t_s, data.command_us, data.position_us
        dt = float(np.median(np.diff(t)))
        gap = self.gap_s if self.gap_s is not None else 5.0 * dt
        segs = uniform_segments(t, gap)
        center = float(0.5 * (u.min() + u.max())) if self.center_us is None else float(self.center_us)
        # Without --delay the delay still moves within one sample: where in its sample interval
        # a logged command takes effect is a logging convention (ZOH from the sample, or already
        # acting on the position logged with it); half a sample of it biases tau and the width.
        bounds = (-dt, self.max_delay_s if self.fit_delay else dt)
        spec = empirical_frequency_response(t, u, y, gap)
        freq = None if spec is None else fit_frequency_response(spec, bounds if self.fit_delay else (0.0, 0.0))
        drift = data.position_from_rate if self.fit_drift is None else self.fit_drift
        prob = _Problem(t, u, y, segs, center, bounds, drift)
        gain0, tau0, delay0 = _prescan(prob, freq.time_constant_s if freq else None, bounds)
        sol = prob.solve(gain0, tau0, delay0, with_deadband=True)
        lin = prob.solve(gain0, tau0, delay0, with_deadband=False)
        cov, lags = _hac_covariance(sol.jac, sol.fun)
        se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        method = f"HAC sandwich (Newey-West, Bartlett kernel, {lags} lags, Andrews bandwidth)"
        if self.bootstrap:
            block = max(lags, 1)
            se = prob.block_bootstrap(sol, self.bootstrap, block, self.rng)
            method = f"moving-block residual bootstrap ({self.bootstrap} refits, blocks of {block} samples)"
        free_names = [n for n, m in zip(prob.names, sol.mask) if m]
        stderr = {n: float(v) for n, v in zip(free_names, se) if n in PHYSICAL}
        p = prob.unpack(sol.x)
        self.simulated_ = prob.simulate(sol.x)
        self.spectrum_ = spec
        self.model_spectrum_ = empirical_frequency_response(t, u, self.simulated_, gap)
        self.result_ = self._result(data, p, center, stderr, method, freq, prob, lin, segs, gap, bounds)
        self.time_constant_s_, self.deadband_us_ = p["time_constant_s"], p["deadband_us"]
        self.gain_, self.offset_us_, self.delay_s_ = p["gain"], p["offset_us"], p["delay_s"]
        self.data_ = data
        return self

    def _result(self, data, p, center, stderr, method, freq, prob, lin, segs, gap, bounds) -> "ServoFit":
        t, u, y = data.t_s, data.command_us, data.position_us
        resid = y - self.simulated_
        summary = {"source": data.source, "fields": list(data.fields), "n_samples": int(t.size),
                   "duration_s": float(t[-1] - t[0]), "median_rate_hz": float(1 / np.median(np.diff(t))),
                   "n_segments": len(segs), "gap_s": gap, "delay_bounds_s": list(bounds),
                   "command_range_us": [float(u.min()), float(u.max())]}
        return ServoFit(
            time_constant_s=p["time_constant_s"], deadband_us=p["deadband_us"], gain=p["gain"],
            offset_us=p["offset_us"], delay_s=p["delay_s"], drift_us_per_s=p["drift_us_per_s"],
            center_us=center, stderr=stderr,
            uncertainty_method=method, fit_nrmse=_nrmse(y, self.simulated_),
            vaf_pct=float(100.0 * (1.0 - np.var(resid) / np.var(y))),
            residual_rms_us=float(np.sqrt(np.mean(resid ** 2))),
            ljung_box=residual_whiteness(resid), frequency=freq,
            linear_only=_linear_summary(prob, lin, y), data_summary=summary)


class _Problem:
    """The time-domain least-squares problem: parameter packing, simulation, solving.

    Full parameter vector: gain, time constant, backlash width, offset, delay, drift (a ramp
    added to the position: the bias of an integrated rate sensor), then for each free segment
    the deviation of its initial position from its first measured sample (so that every
    parameter is of order one in its unit: the solver is better conditioned).
    """

    def __init__(self, t, u, y, segs, center, delay_bounds, fit_drift=False):
        self.t, self.u, self.y, self.segs, self.center = t, u, y, segs, center
        self.fit_drift = fit_drift
        order = sorted(range(len(segs)), key=lambda i: segs[i][0] - segs[i][1])
        self.free = sorted(order[:MAX_FREE_SEGMENTS])
        self.y_first = np.array([y[a] for a, _ in segs])
        self.names = list(PHYSICAL) + [f"initial_position_us_{i}" for i in self.free]
        self.amplitude = 0.5 * float(np.percentile(u, 99) - np.percentile(u, 1)) or 0.5 * float(np.ptp(u))
        dt = float(np.min(np.diff(t)))
        nf = len(self.free)
        self.lo = np.array([-np.inf, 1e-3 * dt, 0.0, -np.inf, delay_bounds[0], -np.inf] + [-np.inf] * nf)
        self.hi = np.array([np.inf, 100.0 * (t[-1] - t[0]), 1.8 * self.amplitude, np.inf,
                            delay_bounds[1], np.inf] + [np.inf] * nf)

    def unpack(self, x):
        return dict(zip(PHYSICAL, map(float, x[:NP])))

    def simulate(self, x):
        gain, tau, width, offset, delay, drift = map(float, x[:NP])
        x0 = self.y_first.copy()
        x0[self.free] += x[NP:]
        out = np.empty_like(self.y)
        for i, (a, b) in enumerate(self.segs):
            out[a:b] = simulate_servo(self.t[a:b], self.u[a:b], tau, width, gain, delay, offset,
                                      x0[i], self.center)
        if drift:
            out += drift * (self.t - self.t[0])
        return out

    def solve(self, gain, tau, delay, with_deadband=True, y=None, x_start=None):
        """Least squares from a few backlash widths (the cost is not convex in it); keep the best.

        Without backlash the width is held at 0 (not bounded to a sliver: a bound that tight
        truncates every trust-region step). Returns the best full vector, its residuals, our
        Jacobian (free columns) and the free-parameter mask.
        """
        y = self.y if y is None else y
        mask = np.ones(len(self.names), bool)
        mask[2], mask[5] = with_deadband, self.fit_drift
        offset = float(np.median(y) - self.center) - gain * float(np.median(self.u) - self.center)
        base = np.array([gain, tau, 0.0, offset, delay, 0.0] + [0.0] * len(self.free))
        widths = (0.02, 0.15, 0.5) if with_deadband else (0.0,)
        starts = [x_start] if x_start is not None else \
            [np.where(np.arange(base.size) == 2, w * self.amplitude, base) for w in widths]
        best = None
        for x0 in starts:
            x0 = np.clip(x0, self.lo, self.hi)

            def resid(z, x0=x0):
                x = x0.copy()
                x[mask] = z
                return self.simulate(x) - y

            res = optimize.least_squares(resid, x0[mask], bounds=(self.lo[mask], self.hi[mask]),
                                         x_scale="jac", method="trf", diff_step=1e-6,
                                         tr_solver="lsmr")
            if best is None or res.cost < best[1].cost:
                full = x0.copy()
                full[mask] = res.x
                best = (full, res)
        return _Solution(best[0], best[1].fun, self.jacobian(best[0], mask), mask, best[1].cost)

    def jacobian(self, x, mask):
        """Finite-difference Jacobian of the simulated position at ``x`` (free columns).

        Our own rather than the solver's: steps sized per parameter (a fraction of a sample for
        the time constant and delay, of a microsecond for widths and positions), central where
        both sides are feasible, one-sided into the box at a bound (a width at 0).
        """
        dt = float(np.median(np.diff(self.t)))
        scale = np.array([1.0, dt, 1.0, 1.0, dt, 1.0 / (self.t[-1] - self.t[0])] + [1.0] * len(self.free))
        cols = []
        for i in np.flatnonzero(mask):
            h = 1e-4 * max(abs(x[i]), scale[i])
            up, dn = x.copy(), x.copy()
            up[i] = min(x[i] + h, self.hi[i])
            dn[i] = max(x[i] - h, self.lo[i])
            cols.append((self.simulate(up) - self.simulate(dn)) / (up[i] - dn[i]))
        return np.column_stack(cols)

    def block_bootstrap(self, sol, n_boot, block, rng):
        """Standard deviation of refits to ``fit + resampled residual blocks`` (Kunsch 1989)."""
        fit = self.simulate(sol.x)
        resid = self.y - fit
        n = resid.size
        draws = []
        for _ in range(n_boot):
            starts = rng.integers(0, n - block + 1, size=-(-n // block))
            r_star = np.concatenate([resid[s:s + block] for s in starts])[:n]
            p = self.unpack(sol.x)
            draws.append(self.solve(p["gain"], p["time_constant_s"], p["delay_s"], True,
                                    y=fit + r_star, x_start=sol.x).x[sol.mask])
        return np.std(np.array(draws), axis=0, ddof=1)


@dataclass(frozen=True)
class _Solution:
    x: np.ndarray
    fun: np.ndarray
    jac: np.ndarray
    mask: np.ndarray
    cost: float


def _prescan(prob: "_Problem", tau_guess: float | None, delay_bounds) -> tuple[float, float, float]:
    """Coarse start: (gain, tau, delay) minimising the squared error on a grid of time constants
    (and delays, if free), with gain, offset (and drift) solved linearly at each grid point."""
    dt = float(np.median(np.diff(prob.t)))
    span = float(prob.t[-1] - prob.t[0])
    taus = np.geomspace(dt, 0.2 * span, 24) if tau_guess is None else tau_guess * np.geomspace(0.2, 5.0, 9)
    hi = min(delay_bounds[1], 0.25 * span)
    delays = np.unique(np.clip(np.concatenate([[0.0], np.geomspace(dt, hi, 10)]) if hi > dt else [0.0],
                               delay_bounds[0], delay_bounds[1]))
    ramp = prob.t - prob.t[0]
    best = (np.inf, 1.0, float(taus[0]), 0.0)
    for tau in taus:
        for delay in delays:
            x = np.array([1.0, tau, 0.0, 0.0, delay, 0.0] + [0.0] * len(prob.free))
            sim = prob.simulate(x) - prob.center
            cols = [np.ones_like(sim), sim] + ([ramp] if prob.fit_drift else [])
            coef, *_ = np.linalg.lstsq(np.column_stack(cols), prob.y, rcond=None)
            rss = float(np.sum((np.column_stack(cols) @ coef - prob.y) ** 2))
            if rss < best[0]:
                best = (rss, float(coef[1]), float(tau), float(delay))
    return best[1], best[2], best[3]


def _hac_covariance(jac, resid):
    """Sandwich ``(J'J)^-1 S (J'J)^-1`` with the Bartlett-kernel long-run covariance ``S`` of
    the scores ``g_k = J_k r_k`` (Newey and West 1987), bandwidth from Andrews (1991) eq. 6.4."""
    J = np.asarray(jac.toarray() if hasattr(jac, "toarray") else jac, dtype=float)
    n, p = J.shape
    g = J * resid[:, None]
    lags = min(_andrews_bandwidth(g), n // 4)
    nfft = 1 << int(np.ceil(np.log2(n + lags + 1)))
    G = np.fft.rfft(g, n=nfft, axis=0)
    S = np.zeros((p, p))
    w = 1.0 - np.arange(lags + 1) / (lags + 1.0)
    for a in range(p):
        # gamma[l, b] = sum_k g[k, a] g[k + l, b]
        gamma = np.fft.irfft(np.conj(G[:, a:a + 1]) * G, n=nfft, axis=0)[:lags + 1]
        tail = (w[1:, None] * gamma[1:]).sum(axis=0)
        S[a] += gamma[0] + tail  # Gamma_0 + sum_l w_l Gamma_l ...
        S[:, a] += tail          # ... + sum_l w_l Gamma_l'
    bread = np.linalg.pinv(J.T @ J)
    return bread @ S @ bread * n / max(n - p, 1), lags


def _andrews_bandwidth(g) -> int:
    """Andrews (1991) eq. 6.4: AR(1) fitted to each score column, Bartlett kernel,
    ``S_T = 1.1447 (alpha(1) T)^(1/3)`` with equal weights."""
    num = den = 0.0
    for col in g.T:
        x0, x1 = col[:-1], col[1:]
        if not np.any(x0):
            continue
        rho = float(np.clip(np.dot(x0, x1) / np.dot(x0, x0), -0.999, 0.999))
        s2 = float(np.mean((x1 - rho * x0) ** 2))
        num += 4 * rho ** 2 * s2 ** 2 / ((1 - rho) ** 6 * (1 + rho) ** 2)
        den += s2 ** 2 / (1 - rho) ** 4
    if den == 0:
        return 0
    return int(np.floor(1.1447 * (num / den * g.shape[0]) ** (1.0 / 3.0)))


def residual_whiteness(resid, lags: int = 20) -> dict:
    """Ljung-Box ``Q = n (n + 2) sum_k r_k^2 / (n - k)``, chi-square with ``lags`` degrees of
    freedom (Ljung and Box 1978), and the share of ``|r_k| > 1.96 / sqrt(n)``."""
    e = np.asarray(resid, dtype=float) - np.mean(resid)
    n = e.size
    lags = int(min(lags, max(1, n // 5)))
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    acov = np.fft.irfft(np.abs(np.fft.rfft(e, nfft)) ** 2, nfft)[:lags + 1]
    r = acov[1:] / (acov[0] or 1.0)
    q = float(n * (n + 2) * np.sum(r ** 2 / (n - np.arange(1, lags + 1))))
    return {"ljung_box_q": q, "lags": lags, "p_value": float(stats.chi2.sf(q, lags)),
            "acf_lag1": float(r[0]), "acf_outside_95_fraction": float(np.mean(np.abs(r) > Z95 / np.sqrt(n))),
            "white_at_1pct": bool(stats.chi2.sf(q, lags) > 0.01)}


def _nrmse(y, y_hat) -> float:
    return float(np.linalg.norm(y - y_hat) / np.linalg.norm(y - np.mean(y)))


def _linear_summary(prob: _Problem, sol, y) -> dict:
    p = prob.unpack(sol.x)
    return {"time_constant_s": p["time_constant_s"], "gain": p["gain"], "delay_s": p["delay_s"],
            "fit_nrmse": _nrmse(y, prob.simulate(sol.x))}


def identify_servo(data: ServoData, *, fit_delay: bool = False, gap_s: float | None = None,
                   bootstrap: int = 0, rng: np.random.Generator | None = None,
                   preferred_center_us: float | None = None) -> ServoIdentifier:
    """One call for the CLI: fit and return the fitted identifier (``.result_`` is the ServoFit).

    ``preferred_center_us`` (the vehicle's neutral) is where the offset is quoted when it lies
    inside the commanded range; otherwise the mid-range of the command is used.
    """
    if data.t_s.size < 10 * (6 + fit_delay):
        raise input_error(data.source, f"too short: {data.t_s.size} samples for the servo fit",
                          field=data.fields[0])
    u = data.command_us
    center = preferred_center_us if preferred_center_us is not None and \
        u.min() <= preferred_center_us <= u.max() else None
    return ServoIdentifier(fit_delay=fit_delay, gap_s=gap_s, bootstrap=bootstrap, rng=rng,
                           center_us=center).fit(data)
