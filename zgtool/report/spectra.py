"""Spectra of a microgravity window: one-third-octave band RMS against the ISS vibratory
requirement, and a spectrogram for the report.

Band RMS is the square root of the power spectral density integrated over the band (Parseval;
Bendat & Piersol, Random Data, 4th ed., eq. 5.68), the way NASA PIMS reports "1/3-octave band
RMS acceleration". The PSD is a Hann-windowed periodogram of the whole window (one segment:
the finest resolution the window allows; Welch 1967 with one segment).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from zgtool.constants import G0

#: ISS vibratory requirement on one-third-octave band RMS acceleration, 0.01-300 Hz
#: (SSP 41000, ISS System Specification, microgravity vibratory requirement; the curve NASA PIMS
#: draws on its band-RMS plots, e.g. Jules et al., NASA/TM-2006-213896): 1.6 ug up to 0.1 Hz,
#: f * 16 ug (f in Hz) from 0.1 to 100 Hz, 1600 ug from 100 to 300 Hz. It applies to 100-s
#: averages on orbit: shown here for information, never as a pass/fail of a seconds-long flight.
ISS_BAND_MIN_HZ = 0.01
ISS_BAND_MAX_HZ = 300.0
#: Width of a one-third-octave band relative to its centre: 10^(1/20) - 10^(-1/20) = 0.2308.
_REL_WIDTH = 10 ** (1 / 20) - 10 ** (-1 / 20)


def iss_vibratory_limit_g(f_hz) -> np.ndarray:
    """The ISS vibratory requirement (band RMS, g) at band centre frequency ``f_hz``."""
    f = np.asarray(f_hz, dtype=float)
    ug = np.where(f <= 0.1, 1.6, np.where(f <= 100.0, 16.0 * f, 1600.0))
    ug = np.where((f < ISS_BAND_MIN_HZ) | (f > ISS_BAND_MAX_HZ), np.nan, ug)
    return ug * 1e-6


def third_octave_bands(f_lo_hz: float, f_hi_hz: float) -> np.ndarray:
    """(k, 3) array of [lower edge, centre, upper edge] of base-10 one-third-octave bands whose
    centres lie in [f_lo_hz, f_hi_hz]. IEC 61260-1:2014 eq. (2)-(4): centre 10^(n/10) Hz,
    edges centre * 10^(+-1/20)."""
    n = np.arange(int(np.ceil(10 * np.log10(f_lo_hz) - 1e-9)), int(np.floor(10 * np.log10(f_hi_hz) + 1e-9)) + 1)
    fc = 10.0 ** (n / 10.0)
    return np.column_stack([fc * 10 ** (-1 / 20), fc, fc * 10 ** (1 / 20)])


@dataclass(frozen=True)
class BandSpectrum:
    """One-third-octave band RMS (g) per axis and their root-sum-square over the axes."""

    centre_hz: np.ndarray
    lower_hz: np.ndarray
    upper_hz: np.ndarray
    rms_g: dict              # axis -> array
    rss_g: np.ndarray
    iss_limit_g: np.ndarray
    resolution_hz: float
    noise_rss_g: np.ndarray | None = None   # what white sensor noise alone puts in each band

    def exceedances(self) -> list[float]:
        ok = np.isfinite(self.iss_limit_g)
        return [float(f) for f in self.centre_hz[ok & (self.rss_g > self.iss_limit_g)]]

    def to_dict(self) -> dict:
        return {"centre_hz": self.centre_hz.tolist(), "rss_g": self.rss_g.tolist(),
                **{f"{ax}_g": v.tolist() for ax, v in self.rms_g.items()},
                "iss_vibratory_limit_g": [None if not np.isfinite(v) else float(v) for v in self.iss_limit_g],
                "iss_exceeded_at_hz": self.exceedances(), "resolution_hz": self.resolution_hz,
                "noise_rss_g": None if self.noise_rss_g is None else self.noise_rss_g.tolist(),
                "note": "ISS vibratory requirement (SSP 41000) applies to 100-s averages on orbit; "
                        "informational only"}

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame({"centre_hz": self.centre_hz, "lower_hz": self.lower_hz, "upper_hz": self.upper_hz,
                             **{f"{ax}_rms_g": v for ax, v in self.rms_g.items()}, "rss_g": self.rss_g,
                             "iss_limit_g": self.iss_limit_g})


def band_rms(acc_mps2: np.ndarray, fs_hz: float, axes=("x", "y", "z"),
             noise_density_rss_g_rthz: float | None = None) -> BandSpectrum | None:
    """One-third-octave band RMS of the (N, 3) signal (mean removed), in g.

    Bands are kept when they hold at least two PSD bins (width >= 2 / T, so the lowest band is
    about 8.7 / T) and lie under the Nyquist frequency; None if no band qualifies. With the
    sensor's white-noise density (RSS over the axes), each band's noise share is
    density * sqrt(band width).
    """
    x = np.asarray(acc_mps2, dtype=float) / G0
    n = x.shape[0]
    if n < 16:
        return None
    f, p = signal.periodogram(x, fs=fs_hz, window="hann", detrend="constant", scaling="density", axis=0)
    df = float(f[1] - f[0])
    bands = third_octave_bands(max(ISS_BAND_MIN_HZ, 2 * df / _REL_WIDTH), min(ISS_BAND_MAX_HZ, fs_hz / 2) / 10 ** (1 / 20))
    if bands.size == 0:
        return None
    cum = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(p, axis=0) * df], axis=0)
    # Power in [lo, hi): bins whose centre frequencies lie in the band (edges fall between bins).
    lo_i = np.searchsorted(f, bands[:, 0], side="left")
    hi_i = np.searchsorted(f, bands[:, 2], side="left")
    power = cum[hi_i] - cum[lo_i]
    rms = np.sqrt(np.maximum(power, 0.0))
    return BandSpectrum(centre_hz=bands[:, 1], lower_hz=bands[:, 0], upper_hz=bands[:, 2],
                        rms_g={ax: rms[:, i] for i, ax in enumerate(axes)},
                        rss_g=np.sqrt(np.sum(rms ** 2, axis=1)), iss_limit_g=iss_vibratory_limit_g(bands[:, 1]),
                        resolution_hz=df,
                        noise_rss_g=None if noise_density_rss_g_rthz is None
                        else noise_density_rss_g_rthz * np.sqrt(bands[:, 2] - bands[:, 0]))


def spectrogram_g2_hz(t_s: np.ndarray, acc_mps2: np.ndarray, fs_hz: float, max_columns: int = 600):
    """Spectrogram of the specific force summed over the three axes (g^2/Hz): (f, t, S).

    Hann-windowed periodograms of segments of about 1 s (a power of two, at least 64 samples),
    half-overlapping, or spaced further apart so that a long log gets at most ``max_columns``
    of them (the rest of the log is then skipped between segments, not averaged).
    """
    x = np.asarray(acc_mps2, dtype=float) / G0
    n = x.shape[0]
    nper = int(min(n, max(64, 2 ** int(np.round(np.log2(fs_hz))))))
    step = max(nper // 2, int(np.ceil((n - nper) / max_columns)) if n > nper else 1, 1)
    starts = np.arange(0, n - nper + 1, step)
    frames = x[starts[:, None] + np.arange(nper)[None, :]]          # (T, nper, 3)
    f, p = signal.periodogram(frames, fs=fs_hz, window="hann", detrend="constant", scaling="density", axis=1)
    return f, t_s[starts + nper // 2], p.sum(axis=2).T              # (F, T)
