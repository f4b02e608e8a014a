"""The servo model: a backlash (play) operator, an optional pure delay and a first-order lag.

The model is written once, as two scalar steps: ``play_step`` (one sample of the backlash) and
``lag_step`` with ``lag_gain`` (one zero-order-hold step of the lag). The batch form
``simulate_servo`` (servo fit, diagnose) runs them in compiled loops; the streaming forms call
the same steps one sample at a time: the fault detector's onboard model
(``zgtool.safety.fault_detector.ServoModel``) and the simulator's servo chain
(``zgtool.sim.actuators.ServoChain``, whose lag is the plant's actuator state, integrated with
the rigid body in ``zgtool.dynamics.plant``). In the time domain, for a command ``u(t)`` in PWM
microseconds:

1. Backlash of total width ``w = deadband_us``, the "play" operator of hysteresis theory
   (Brokate and Sprekels, *Hysteresis and Phase Transitions*, Springer 1996, chapter 2, the
   play operator of radius r; the same model as the backlash of Tao and Kokotovic, "Adaptive
   control of systems with backlash", Automatica 29(2):323-335, 1993, section 2, with unit
   slope): with half-width ``r = w / 2``,

       b(t) = max(u(t) - r, min(u(t) + r, b(t-)))

   the output stays put until the input has travelled across the band, then follows it at a
   distance ``r``. A sine of amplitude A comes out with amplitude A - r and a phase lag, which
   is why small sweeps see a lower gain and a longer apparent time constant.
2. Pure delay ``d``: ``v(t) = b(t - d)``; before the record starts the command is taken at rest
   at its first value. (``d < 0``, an advance, is allowed for sampling-alignment offsets.)
3. First-order lag ``H(s) = 1 / (tau s + 1)`` (seed, section "System Identification of
   actuators"). The input is held constant between samples (zero-order hold), for which the
   exact discretisation over a step of length ``h`` is

       x(t + h) = x(t) + (1 - exp(-h / tau)) (v - x(t))

   (Franklin, Powell and Workman, *Digital Control of Dynamic Systems*, 3rd ed., chapter 6,
   the zero-order-hold equivalent of ``a / (s + a)``: ``(1 - e^{-aT}) / (z - e^{-aT})``).
   Steps may be uneven; with a delay the held input of a step can change inside it, and the
   step is split at that instant, so the result stays exact for any (real) delay and depends
   continuously on it.
4. Output map: ``position = center + offset + gain (x - center)``, so that ``offset`` is the
   position-minus-command offset at the ``center`` command (the neutral, typically).

``frequency_response`` gives the linear part's frequency response; ``empirical_frequency_response``
estimates one from data with Welch cross-spectra (the H1 estimator and the coherence), and
``fit_frequency_response`` fits the linear part to that estimate.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

try:  # numba is optional: without it the same model runs as numpy prefix scans (~10x slower)
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is absent
    HAVE_NUMBA = False

    def njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda f: f


def play_step(u_us: float, b_us: float, half_width_us: float) -> float:
    """One sample of the play operator (module doc, 1): ``b`` moved just enough to lie within
    ``half_width_us`` of the input ``u``. The readable reference of the compiled loops below."""
    lo = u_us - half_width_us
    if b_us < lo:
        return lo
    hi = u_us + half_width_us
    if b_us > hi:
        return hi
    return b_us


def lag_gain(dt_s: float, time_constant_s: float) -> float:
    """``1 - exp(-dt / tau)``, the fraction of the gap to its held input the lag closes in ``dt``
    (module doc, 3); 1 (follow at once) for ``tau = 0``."""
    if time_constant_s > 0.0:
        return 1.0 - math.exp(-dt_s / time_constant_s)
    return 1.0


def lag_step(x: float, target: float, gain: float) -> float:
    """One zero-order-hold step of the lag with gain ``lag_gain(dt, tau)``; exact for gain 1."""
    if gain >= 1.0:
        return target
    return x + gain * (target - x)


_play_step_k = njit(cache=True)(play_step)
_lag_gain_k = njit(cache=True)(lag_gain)
_lag_step_k = njit(cache=True)(lag_step)


def backlash(u, width, b0):
    """Play operator of total width ``width`` (>= 0) with initial output ``b0`` (see module doc)."""
    u = np.ascontiguousarray(u, dtype=float)
    return _backlash_loop(u, float(width), float(b0)) if HAVE_NUMBA else _backlash_scan(u, width, b0)


@njit(cache=True)
def _backlash_loop(u, width, b0):
    """``play_step`` over a record."""
    r = 0.5 * width
    out = np.empty(u.size)
    b = b0
    for k in range(u.size):
        b = _play_step_k(u[k], b, r)
        out[k] = b
    return out


@njit(cache=True)
def _lag_loop(t, v, tau, delay, x0, v0):
    """``lag_step`` of the zero-order-held input ``v`` delayed by ``delay`` (module doc, 2-3).

    ``v0`` is the input before ``t[0] + delay``. Each sample interval is integrated exactly,
    split where the delayed input changes (at ``t[j] + delay``).
    """
    n = t.size
    out = np.empty(n)
    x = x0
    out[0] = x
    j = -1  # index of the input piece in force: the last j with t[j] + delay <= now
    for k in range(1, n):
        now = t[k - 1]
        while now < t[k]:
            while j + 1 < n and t[j + 1] + delay <= now:
                j += 1
            val = v0 if j < 0 else v[j]
            end = t[k]
            if j + 1 < n and t[j + 1] + delay < end:
                end = t[j + 1] + delay
            x = _lag_step_k(x, val, _lag_gain_k(end - now, tau))
            now = end
        out[k] = x
    return out


def _backlash_scan(u, width, b0):
    """The play operator without a sample loop: each step is a clip ``y -> min(max(y, lo), hi)``
    and clips compose into clips, ``g o f = clip(., min(max(lo_f, lo_g), hi_g),
    min(max(hi_f, lo_g), hi_g))``, an associative operation, so all prefixes come from a
    Hillis-Steele scan in log2(n) vector steps (Blelloch, "Prefix sums and their applications",
    CMU-CS-90-190, 1990)."""
    r = 0.5 * float(width)
    lo, hi = u - r, u + r
    step = 1
    while step < u.size:
        new_lo = np.minimum(np.maximum(lo[:-step], lo[step:]), hi[step:])
        new_hi = np.minimum(np.maximum(hi[:-step], lo[step:]), hi[step:])
        lo[step:], hi[step:] = new_lo, new_hi
        step *= 2
    return np.minimum(np.maximum(float(b0), lo), hi)


def _lag_scan(t, v, tau, delay, x0, v0):
    """``_lag_loop`` without a sample loop: the record is cut at every sample time and every
    delayed input change ``t[j] + delay``; over each piece the exact step ``x -> c x + (1 - c) v``
    is an affine map, and affine maps compose associatively, so a prefix scan gives them all."""
    knots = np.union1d(t, (t + delay)[(t + delay > t[0]) & (t + delay < t[-1])])
    j = np.searchsorted(t + delay, knots[:-1], side="right") - 1
    val = np.where(j >= 0, v[np.maximum(j, 0)], v0)
    c = np.exp(-np.diff(knots) / tau) if tau > 0 else np.zeros(knots.size - 1)
    a, b = c.copy(), (1.0 - c) * val
    step = 1
    while step < a.size:
        new_b = a[step:] * b[:-step] + b[step:]
        a[step:] = a[step:] * a[:-step]
        b[step:] = new_b
        step *= 2
    x = np.concatenate([[x0], a * x0 + b])
    return x[np.searchsorted(knots, t)]


def simulate_servo(t_s, command_us, time_constant_s, deadband_us, gain=1.0, delay_s=0.0,
                   offset_us=0.0, initial_position_us=None, center_us=0.0):
    """Servo position (us) for the command ``command_us`` sampled at the times ``t_s`` (s).

    Backlash of total width ``deadband_us``, then a pure delay ``delay_s``, then the lag
    ``1 / (time_constant_s s + 1)`` with the command held between samples, then
    ``position = center_us + offset_us + gain (x - center_us)`` (see the module docstring).
    ``initial_position_us`` (default: at rest, the steady state of the first command) sets the
    lag state; the backlash starts as close to it as its band around the first command allows.
    Times must be strictly increasing; steps may be uneven. A negative ``delay_s`` is an
    advance: the command acts before its time stamp. The fit uses it (within one sample) for the
    logging convention of which sample a command first shows in; a servo has no advance.
    """
    t = np.ascontiguousarray(t_s, dtype=float)
    u = np.ascontiguousarray(command_us, dtype=float)
    if t.shape != u.shape or t.ndim != 1 or t.size == 0:
        raise ValueError("t_s and command_us must be 1-D arrays of the same non-zero length")
    if time_constant_s < 0 or deadband_us < 0:
        raise ValueError("time constant and deadband must be >= 0")
    if gain == 0:
        raise ValueError("gain must be non-zero")
    if initial_position_us is None:
        x0 = float(u[0])
    else:
        x0 = center_us + (float(initial_position_us) - center_us - offset_us) / gain
    b0 = play_step(float(u[0]), x0, 0.5 * deadband_us)
    b = backlash(u, float(deadband_us), b0)
    lag = _lag_loop if HAVE_NUMBA else _lag_scan
    x = lag(t, b, float(time_constant_s), float(delay_s), x0, b0)
    return center_us + offset_us + gain * (x - center_us)


def frequency_response(freq_hz, time_constant_s, gain=1.0, delay_s=0.0):
    """``gain exp(-s d) / (tau s + 1)`` at ``s = j 2 pi f``: the model without its backlash."""
    s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
    return gain * np.exp(-s * delay_s) / (time_constant_s * s + 1.0)


def uniform_segments(t_s, gap_s):
    """Index ranges ``[(i0, i1), ...]`` of the record split where a step exceeds ``gap_s``."""
    cuts = np.flatnonzero(np.diff(t_s) > gap_s) + 1
    edges = np.concatenate([[0], cuts, [t_s.size]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def empirical_frequency_response(t_s, u, y, gap_s, nperseg=None):
    """Welch estimate of the transfer function from ``u`` to ``y`` and their coherence.

    H1 estimator ``H = P_uy / P_uu`` and coherence ``|P_uy|^2 / (P_uu P_yy)`` (Bendat and Piersol,
    *Random Data*, 4th ed., chapter 6, single-input/single-output relations), with Hann
    windows, 50 % overlap and mean detrending. An uneven record is put on a uniform grid at
    its median step, command held (zero-order) and position interpolated linearly, segment by
    segment between gaps: no data are invented across a gap. Segments shorter than one window are left out. Returns
    ``(freq_hz, H, coherence, n_windows)`` or ``None`` when no segment is long enough.
    """
    from scipy import signal  # lazy: the simulator imports this module and needs no scipy

    dt = float(np.median(np.diff(t_s)))
    if nperseg is None:
        longest = max(b - a for a, b in uniform_segments(t_s, gap_s))
        span = (t_s[longest - 1] - t_s[0]) if longest > 1 else 0.0
        nperseg = int(2 ** max(5, math.floor(math.log2(max(span / dt, 2.0) / 8.0)))) if span else 32
    acc = None
    windows = 0
    for a, b in uniform_segments(t_s, gap_s):
        if t_s[b - 1] - t_s[a] < nperseg * dt:
            continue
        grid = np.arange(t_s[a], t_s[b - 1], dt)
        idx = np.searchsorted(t_s[a:b], grid, side="right") - 1
        ug = u[a:b][idx]
        yg = np.interp(grid, t_s[a:b], y[a:b])
        kw = dict(fs=1.0 / dt, nperseg=nperseg, detrend="constant")
        f, puu = signal.welch(ug, **kw)
        _, pyy = signal.welch(yg, **kw)
        _, puy = signal.csd(ug, yg, **kw)
        k = 1 + max(0, (grid.size - nperseg) // (nperseg // 2))  # windows in this segment
        part = np.stack([puu * k, pyy * k, puy * k])
        acc = part if acc is None else acc + part
        windows += k
    if acc is None:
        return None
    puu, pyy, puy = acc[0].real, acc[1].real, acc[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = puy / puu
        coh = np.abs(puy) ** 2 / (puu * pyy)
    return f, h, np.nan_to_num(coh), windows


@dataclass(frozen=True)
class FrequencyEstimate:
    """The linear fit to the empirical frequency response (the time fit's starting point)."""

    gain: float
    time_constant_s: float
    delay_s: float
    band_hz: tuple[float, float]
    n_bins: int

    def to_dict(self) -> dict:
        return {**asdict(self), "band_hz": list(self.band_hz)}


def fit_frequency_response(spec, delay_bounds=(0.0, 0.0)) -> FrequencyEstimate | None:
    """Fit ``gain e^{-s d} / (tau s + 1)`` to ``empirical_frequency_response`` output.

    Weighted complex least squares on the bins of coherence above 0.6, each weighted by the
    inverse of its relative random error ``sqrt((1 - g2) / g2)`` (Bendat and Piersol, *Random
    Data*, 4th ed., section 9.2); the delay is fixed at 0 when its bounds are equal. ``None``
    when fewer than 3 bins are coherent.
    """
    from scipy import optimize  # lazy, as above

    f, h, coh, _ = spec
    band = (f > 0) & (coh > 0.6) & np.isfinite(h)
    if band.sum() < 3:
        return None
    fb, hb = f[band], h[band]
    w = np.sqrt(np.clip(coh[band], 0, 0.999) / (1 - np.clip(coh[band], 0, 0.999))) / np.abs(hb)

    def resid(x):
        e = (frequency_response(fb, x[1], x[0], x[2]) - hb) * w
        return np.concatenate([e.real, e.imag])

    g0 = float(np.real(hb[0]))
    taus = np.geomspace(0.1 / (2 * np.pi * fb[-1]), 10.0 / (2 * np.pi * fb[0]), 25)
    tau0 = min(taus, key=lambda tau: np.sum(resid([g0, tau, 0.0]) ** 2))
    d_lo, d_hi = delay_bounds
    if d_hi <= d_lo:  # no delay parameter: fit gain and tau only
        res = optimize.least_squares(lambda x: resid([x[0], x[1], 0.0]), [g0, tau0],
                                     bounds=([-np.inf, 0.0], [np.inf, np.inf]), x_scale="jac")
        x = [*res.x, 0.0]
    else:
        x = optimize.least_squares(resid, [g0, tau0, float(np.clip(0.0, d_lo, d_hi))], x_scale="jac",
                                   bounds=([-np.inf, 0.0, d_lo], [np.inf, np.inf, d_hi])).x
    return FrequencyEstimate(float(x[0]), float(x[1]), float(x[2]), (float(fb[0]), float(fb[-1])),
                             int(band.sum()))
