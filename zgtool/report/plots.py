"""Figures of the microgravity report as matplotlib Figures (no pyplot, no backend chosen; no
computation beyond decimating long traces for drawing). ``zgtool.figures.figure_png`` turns them
into the PNGs the HTML report embeds. A flight's figures have fixed margins (``zgtool.figures``
says why); the comparison figures, whose legends hold file names, constrained layout."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from zgtool.constants import G0
from zgtool.figures import LEGEND_RIGHT_IN, Margins, figure_grid, legend_outside, new_figure, log_ticks, set_title
from zgtool.report.assess import FlightAssessment
from zgtool.report.spectra import spectrogram_g2_hz

_MAX_POINTS = 4000
_COLORS = ("tab:blue", "tab:orange", "tab:green")
#: One panel of 8 x 3.6 in: y tick labels and label left, x tick labels and label below, a title
#: above, the legend (``legend_outside``) right.
_PANEL = Margins(right_in=LEGEND_RIGHT_IN)
#: The per-axis traces, 8 x 5.6 in: a short legend (x, y, z) right; between the panels the upper
#: one's x tick labels and label and the lower one's title.
_TWO_PANELS = Margins(right_in=0.7, row_gap_in=0.85)
#: The spectrogram: its colour bar is carved out of the axes, the margin holds its labels.
_COLOUR_PANEL = Margins(right_in=0.75)


def _axes(width_in: float, height_in: float, rows: int = 1, margins: Margins | None = None):
    if margins is None:                     # text not known in advance: constrained layout
        fig = new_figure(width_in, height_in)
        return fig, fig.subplots(rows, 1)
    return figure_grid(width_in, height_in, margins, rows)


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = _MAX_POINTS):
    """(t_bin, lo, hi): min and max of ``y`` per bin so a long trace draws every extreme."""
    n = t.size
    if n <= max_points:
        return t, y, y
    k = int(np.ceil(n / max_points))
    m = (n // k) * k
    yb = y[:m].reshape(-1, k)
    return t[:m:k], yb.min(axis=1), yb.max(axis=1)


def _floor_positive(y: np.ndarray, floor: float) -> np.ndarray:
    return np.maximum(y, floor)


def level_figure(a: FlightAssessment) -> Figure:
    """Level against time on a log axis: threshold, noise floor, windows shaded."""
    s = a.score
    t, lev = s.signals.t_s, s.signals.level_g
    bottom = max(min(s.threshold_g, s.noise_floor_g or s.threshold_g) / 30.0, 1e-7)
    tb, lo, hi = envelope(t, lev)
    fig, ax = _axes(8, 3.6, margins=_PANEL)
    ax.fill_between(tb, _floor_positive(lo, bottom), _floor_positive(hi, bottom), color="tab:blue", lw=0.6,
                    alpha=0.8, label="level |f|/g0")
    for w0, w1 in s.windows:
        if w1 - w0 >= 0.01 * max(s.longest_window_s, 1e-9):
            ax.axvspan(w0, w1, color="tab:green", alpha=0.12, lw=0)
    if s.longest_window is not None:
        ax.axvspan(*s.longest_window, color="tab:green", alpha=0.25, lw=0,
                   label=f"longest window\n{s.longest_window_s:.3f} s")
    ax.axhline(s.threshold_g, color="tab:red", lw=1.2, label=f"threshold\n{s.threshold_g:.3g} g")
    if s.noise_floor_g > 0:
        ax.axhline(s.noise_floor_g, color="0.4", ls="--", lw=1, label=f"noise floor\n{s.noise_floor_g:.2g} g")
    ax.set_yscale("log")
    log_ticks(ax)
    ax.set_ylim(bottom, max(2.0, float(lev.max()) * 1.5))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("level (g)")
    filt = f"{s.lowpass_hz:g} Hz low-pass" if s.lowpass_hz else "no low-pass"
    set_title(ax, f"Microgravity level ({filt})")
    legend_outside(ax)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def axes_figure(a: FlightAssessment) -> Figure:
    """Per-axis specific force: the whole flight, and the longest window magnified (mg)."""
    s = a.score
    t, f = s.signals.t_s, s.signals.filtered_mps2 / G0
    fig, (ax0, ax1) = _axes(8, 5.6, rows=2, margins=_TWO_PANELS)
    for i, name in enumerate("xyz"):
        tb, lo, hi = envelope(t, f[:, i])
        ax0.fill_between(tb, lo, hi, color=_COLORS[i], lw=0.6, label=name)
    ax0.set_ylabel("specific force (g)")
    ax0.set_xlabel("time (s)")
    set_title(ax0, "Per-axis specific force" + (f" ({s.lowpass_hz:g} Hz low-pass)" if s.lowpass_hz else ""))
    legend_outside(ax0)
    ax0.grid(True, alpha=0.3)
    if s.longest_window is not None:
        w0, w1 = s.longest_window
        m = (t >= w0) & (t <= w1)
        for i, name in enumerate("xyz"):
            tb, lo, hi = envelope(t[m], 1000 * f[m, i])
            ax1.fill_between(tb, lo, hi, color=_COLORS[i], lw=0.6, label=name)
        ax1.axhline(1000 * s.threshold_g, color="tab:red", lw=1)
        ax1.axhline(-1000 * s.threshold_g, color="tab:red", lw=1)
        set_title(ax1, f"Inside the longest window ({w0:.3f} to {w1:.3f} s)")
    else:
        ax1.text(0.5, 0.5, "no window under the threshold", ha="center", va="center", transform=ax1.transAxes)
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("specific force (mg)")
    ax1.grid(True, alpha=0.3)
    return fig


def spectrogram_figure(a: FlightAssessment) -> Figure:
    """Spectrogram of the unfiltered specific force (sum over axes), g^2/Hz on a log colour scale."""
    s = a.score
    f, tt, sxx = spectrogram_g2_hz(s.signals.t_s, s.signals.raw_mps2, s.sample_rate_hz)
    fig, ax = _axes(8, 3.6, margins=_COLOUR_PANEL)
    positive = sxx[sxx > 0]
    vmin = float(np.percentile(positive, 5)) if positive.size else 1e-12
    img = ax.pcolormesh(tt, f, np.log10(np.maximum(sxx, vmin)), shading="auto", cmap="viridis")
    # the bar takes 4 % of the axes' width (2 % gap), its tick labels and label the right margin
    fig.colorbar(img, ax=ax, label="log10 PSD (g²/Hz)", fraction=0.04, pad=0.02)
    if s.longest_window is not None:
        for x in s.longest_window:
            ax.axvline(x, color="w", lw=1, ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("frequency (Hz)")
    set_title(ax, "Spectrogram (unfiltered, x+y+z)")
    return fig


def bands_figure(a: FlightAssessment) -> Figure:
    """One-third-octave band RMS in the longest window against the ISS vibratory requirement."""
    fig, ax = _axes(8, 3.6, margins=_PANEL)
    b = a.bands
    if b is None:
        ax.text(0.5, 0.5, "no window long enough for a band analysis", ha="center", va="center",
                transform=ax.transAxes)
    else:
        for i, name in enumerate("xyz"):
            ax.step(b.centre_hz, b.rms_g[name], where="mid", color=_COLORS[i], lw=1, label=name)
        ax.step(b.centre_hz, b.rss_g, where="mid", color="k", lw=1.8, label="RSS")
        ok = np.isfinite(b.iss_limit_g)
        ax.plot(b.centre_hz[ok], b.iss_limit_g[ok], color="tab:red", ls="--", lw=1.5,
                label="ISS vibratory\nrequirement\n(SSP 41000,\ninformational)")
        if b.noise_rss_g is not None and np.any(b.noise_rss_g > 0):
            ax.step(b.centre_hz, b.noise_rss_g, where="mid", color="0.4", ls=":", lw=1.2,
                    label="sensor noise\nshare (RSS)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        log_ticks(ax, "both")
        legend_outside(ax)
    ax.set_xlabel("one-third-octave band centre (Hz)")
    ax.set_ylabel("band RMS (g)")
    set_title(ax, "One-third-octave band RMS, longest window (unfiltered)")
    ax.grid(True, which="both", alpha=0.3)
    return fig


def curve_figure(flights, labels=None) -> Figure:
    """Longest window against threshold, one line per flight, with the requirements marked
    (``labels``: the flights' names in the legend; none, one flight's page)."""
    fig, ax = _axes(8, 3.6, margins=None if labels else _PANEL)
    for k, a in enumerate(flights):
        s = a.score
        label = labels[k] if labels else "longest window"
        ax.plot(s.curve_thresholds_g, s.curve_longest_s, marker="o", ms=3, lw=1.2, label=label)
    s0 = flights[0].score
    for r in sorted({q["required_s"] for q in s0.requirements}):
        ax.axhline(r, color="tab:red", ls="--", lw=1)
        ax.text(s0.curve_thresholds_g[-1], r, f" {r:g} s", va="bottom", fontsize=8, color="tab:red")
    ax.axvline(s0.threshold_g, color="0.3", lw=1, ls=":")
    if s0.noise_floor_g > 0:
        ax.axvspan(min(s0.curve_thresholds_g), s0.noise_floor_g, color="0.5", alpha=0.15, lw=0,
                   label="below noise floor")
    ax.set_xscale("log")
    log_ticks(ax, "x")
    ax.invert_xaxis()
    ax.set_xlabel("threshold (g)")
    ax.set_ylabel("longest window (s)")
    set_title(ax, "Longest window against threshold")
    legend_outside(ax)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def aligned_levels_figure(flights, labels) -> Figure:
    """Several flights' levels, time measured from each one's longest-window start."""
    fig, ax = _axes(8, 3.6)
    for a, label in zip(flights, labels):
        s = a.score
        t0 = s.longest_window[0] if s.longest_window else s.signals.t_s[0]
        tb, lo, hi = envelope(s.signals.t_s - t0, s.signals.level_g)
        ax.plot(tb, np.maximum(hi, 1e-7), lw=0.8, label=label)
    ax.axhline(flights[0].score.threshold_g, color="tab:red", lw=1.2)
    ax.set_yscale("log")
    log_ticks(ax)
    ax.set_xlabel("time from longest-window start (s)")
    ax.set_ylabel("level (g)")
    set_title(ax, "Levels of the compared flights, aligned")
    legend_outside(ax)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def flight_figures(a: FlightAssessment) -> list[tuple[str, Figure]]:
    """(caption, Figure) for every figure of one flight's report."""
    return [("Level against time", level_figure(a)), ("Per-axis traces", axes_figure(a)),
            ("Spectrogram", spectrogram_figure(a)), ("One-third-octave bands", bands_figure(a)),
            ("Duration against threshold", curve_figure([a]))]
