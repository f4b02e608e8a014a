"""One noise model per channel, used by the fit, the information score and the gap alike.

Per channel and sample, sigma^2 = measurement noise^2 + model floor^2:

- measurement noise: the white-noise density of the channel's raw (full-rate) signal, read from
  its high-frequency band -- the median of the Welch periodogram above the band where effects and
  the vehicle's own motion live (the model's output has no content there, so this is the
  residual's band as well; the median ignores the rotors' 1/rev lines), times the noise-equivalent
  bandwidth of what the comparison does to it (the zero-phase low-pass, and for the kinematic
  channel the central difference of the velocity): sigma^2 = S0 * integral |L(f)|^2 |H(f)|^4 df
  (Bendat & Piersol, Random Data, 4th ed., eq. 6.37: output spectrum |H|^2 times input spectrum;
  filtfilt applies |H|^2 twice). Welch, IEEE Trans. Audio Electroacoust. 15(2), 1967.
- model floor: what the model does not know even when nothing is missing: the stand fit's local
  uncertainty in thrust (``thrust_uncertainty_n``), larger at the command limits where the fit has
  model-form error, and a stated tolerance per channel kind (``MODEL_TOLERANCE``).

The effective number of independent samples follows from the same noise model: white noise
through a filter of noise bandwidth B gives 2 B independent samples per second (Bendat & Piersol
eq. 8.52, the BT product), so the decimated samples count ``min(1, 2 B / rate)`` each.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

#: The measurement band starts this many low-pass cut-offs up: above the servo's bandwidth
#: (~2 Hz) and the mission's manoeuvres, where a correct model leaves noise only.
HF_BAND_START_CUTOFFS = 5.0
#: ... and stops below Nyquist by this fraction (anti-alias roll-off of real loggers).
HF_BAND_STOP_NYQUIST = 0.8
#: Stated tolerance of the model per channel kind (added in quadrature to the measurement noise):
#: acc: lateral specific force from drag and rotor in-plane forces the model lacks (m/s^2);
#: sens: accelerometer against the velocity's derivative -- sensor lever arm, navigation-filter
#: lag (m/s^2); servo: the servo model's form (us); rpm: the governor's set-point (fraction).
MODEL_TOLERANCE = {"acc": 0.01, "sens": 0.01, "servo": 0.3, "rpm": 1e-3}


def white_density(x: np.ndarray, fs_hz: float, band_lo_hz: float) -> np.ndarray:
    """One-sided white-noise density (units^2/Hz) per column of ``x`` from its high band."""
    x = np.atleast_2d(np.asarray(x, dtype=float).T).T
    nper = int(min(x.shape[0], max(64, 2 ** int(math.log2(max(fs_hz, 1.0))))))
    f, pxx = signal.welch(x, fs=fs_hz, nperseg=nper, axis=0, detrend="linear")
    band = (f >= band_lo_hz) & (f <= HF_BAND_STOP_NYQUIST * fs_hz / 2.0)
    if band.sum() < 3:
        band = f >= f[-1] / 2.0
    return np.median(pxx[band], axis=0)


def noise_bandwidth_hz(sos: np.ndarray, fs_hz: float, derivative: bool = False) -> float:
    """integral |L(f)|^2 |H(f)|^4 df over [0, fs/2]: the variance of the low-passed (forward and
    back) signal per unit of one-sided input density; ``derivative``: L is the central difference
    (np.gradient), |L| = sin(2 pi f dt)/dt."""
    w, h = signal.sosfreqz(sos, worN=8192, fs=fs_hz)
    gain = np.abs(h) ** 4
    if derivative:
        gain = gain * (np.sin(2 * np.pi * w / fs_hz) * fs_hz) ** 2
    return float(np.trapezoid(gain, w))


def independent_fraction(sos: np.ndarray, fs_hz: float, rate_hz: float) -> float:
    """Independent samples per decimated sample: 2 B / rate, at most 1."""
    return min(1.0, 2.0 * noise_bandwidth_hz(sos, fs_hz) / rate_hz)


def filtered_variance(x: np.ndarray, fs_hz: float, sos: np.ndarray) -> np.ndarray:
    """Variance per column of ``x`` after the zero-phase low-pass, from its own spectrum:
    integral S(f) |H(f)|^4 df (Welch, mean removed). For a channel with no signal left in it
    (the accelerometer minus the kinematic specific force: the force model cancels), this is the
    measurement noise whatever its colour (a navigation filter's velocity is not white)."""
    x = np.atleast_2d(np.asarray(x, dtype=float).T).T
    nper = int(min(x.shape[0], 2 ** int(math.log2(max(4.0 * fs_hz, 16.0)))))
    f, pxx = signal.welch(x, fs=fs_hz, nperseg=nper, axis=0, detrend="constant")
    _, h = signal.sosfreqz(sos, worN=f, fs=fs_hz)
    return np.trapezoid(pxx * (np.abs(h) ** 4)[:, None], f, axis=0)


def stand_residuals(curve, stand_csv) -> tuple[np.ndarray, np.ndarray] | None:
    """(command us, thrust residual N) of the stand points against the fitted curve, or None."""
    if stand_csv is None:
        return None
    from zgtool.sysid.stand_io import read_stand

    stand = read_stand(stand_csv)
    return stand.command_us, stand.thrust_n - curve.thrust_n(stand.command_us)


def thrust_uncertainty_n(command_us: np.ndarray, points, rmse_n: float, width_us: float = 40.0) -> np.ndarray:
    """Local uncertainty (N, 1 sigma) of the fitted thrust curve at ``command_us``: the
    kernel-weighted mean residual of the stand points there (model-form error, e.g. at the stall
    knee) in quadrature with the standard error of a local mean (Nadaraya-Watson; Wasserman,
    All of Nonparametric Statistics, sec. 5.4). Without stand points: rmse / sqrt(points) flat."""
    u = np.asarray(command_us, dtype=float)
    if points is None:
        return np.full(u.shape, rmse_n / math.sqrt(20.0))
    cmd, res = points
    w = np.exp(-0.5 * ((u[..., None] - cmd) / width_us) ** 2)
    n_local = w.sum(axis=-1)
    mean = (w * res).sum(axis=-1) / np.maximum(n_local, 1e-12)
    var = (w * (res - mean[..., None]) ** 2).sum(axis=-1) / np.maximum(n_local, 1e-12)
    return np.sqrt(mean ** 2 + var / np.maximum(n_local, 1.0))
