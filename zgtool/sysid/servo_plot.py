"""Figure of a servo fit: Bode plot with coherence, and the time-domain overlay with residual.

The measured frequency response is the Welch H1 estimate of the data; it is compared with the
same estimate of the identified model simulated on the same command (backlash included: a
describing-function view of the nonlinear model) and with the model's linear part alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from zgtool.figures import new_figure
from zgtool.models.servo import frequency_response

COHERENCE_MIN = 0.6  # bins below this are drawn faint: the estimate there is mostly noise


def servo_figure(est) -> Figure:
    """Figure of a fitted ``ServoIdentifier``: Bode plot with coherence (left), the time record,
    a zoom on the servo's largest move and the residual (right)."""
    fit, data = est.result_, est.data_
    fig = new_figure(11, 9.5)
    grid = fig.add_gridspec(3, 2, height_ratios=[2, 2, 1.3])
    ax_mag, ax_ph, ax_coh = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[2, 0])
    ax_t, ax_z, ax_r = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1]), fig.add_subplot(grid[2, 1])
    _bode(ax_mag, ax_ph, ax_coh, est, fit)
    _time(ax_t, ax_z, ax_r, data, est.simulated_, fit)
    fig.suptitle(f"{Path(data.source).name}: tau = {fit.time_constant_s * 1e3:.1f} ms, "
                 f"deadband = {fit.deadband_us:.2f} us, gain = {fit.gain:.4f}, "
                 f"delay = {fit.delay_s * 1e3:.2f} ms, NRMSE = {fit.fit_nrmse:.4f}",
                 parse_math=False)   # a file name may hold '$'; the title is plain text
    return fig


def _bode(ax_mag, ax_ph, ax_coh, est, fit) -> None:
    ax_mag.set_ylabel("magnitude (dB)")
    ax_ph.set_ylabel("phase (deg)")
    ax_coh.set_ylabel("coherence (unitless)")
    for ax in (ax_mag, ax_ph, ax_coh):
        ax.set_xlabel("frequency (Hz)")
    if est.spectrum_ is None:
        ax_mag.text(0.5, 0.5, "record too short for a spectral estimate", ha="center",
                    transform=ax_mag.transAxes)
        return
    f, h, coh, _ = est.spectrum_
    good = (f > 0) & (coh >= COHERENCE_MIN)
    if not good.any():
        good = f > 0
    # show the coherent band and an octave either side: beyond it the estimate is noise
    lo_hz, hi_hz = f[good][0] / 2, f[good][-1] * 2
    pos = (f > 0) & (f >= lo_hz) & (f <= hi_hz)
    for mask, alpha, label in ((pos, 0.25, None), (good, 1.0, "measured (H1, coherent bins)")):
        ax_mag.semilogx(f[mask], 20 * np.log10(np.abs(h[mask])), ".", color="C0", alpha=alpha, label=label)
        ax_ph.semilogx(f[mask], np.degrees(np.unwrap(np.angle(h[mask]))), ".", color="C0", alpha=alpha)
    if est.model_spectrum_ is not None:
        fm, hm, _, _ = est.model_spectrum_
        ax_mag.semilogx(fm[good], 20 * np.log10(np.abs(hm[good])), "-", color="C1",
                        label="identified model, same estimate (with backlash)")
        ax_ph.semilogx(fm[good], np.degrees(np.unwrap(np.angle(hm[good]))), "-", color="C1")
    fl = np.geomspace(f[pos][0], f[pos][-1], 300)
    hl = frequency_response(fl, fit.time_constant_s, fit.gain, fit.delay_s)
    ax_mag.semilogx(fl, 20 * np.log10(np.abs(hl)), "--", color="C2", label="linear part gain/(tau s+1)")
    ax_ph.semilogx(fl, np.degrees(np.unwrap(np.angle(hl))), "--", color="C2")
    ax_coh.semilogx(f[pos], coh[pos], color="C0")
    ax_coh.axhline(COHERENCE_MIN, color="0.5", lw=0.8, ls=":")
    ax_coh.set_ylim(0, 1.05)
    ph = np.degrees(np.unwrap(np.angle(h[good])))
    ax_ph.set_ylim(min(ph.min(), -10) - 20, max(ph.max(), 10) + 20)
    ax_mag.legend(fontsize=8, loc="lower left")
    for ax in (ax_mag, ax_ph, ax_coh):
        ax.grid(True, which="both", alpha=0.3)


def zoom_window(t_s: np.ndarray, position_us: np.ndarray, tau_s: float, width_s: float) -> tuple[float, float]:
    """A ``width_s`` stretch around the servo's largest move within one time constant ``tau_s``:
    in a step test the response to its largest step, in a sweep where lag and attenuation are
    both plain to see; the move starts a quarter into the stretch."""
    lag = max(1, int(np.searchsorted(t_s, t_s[0] + tau_s)))
    if position_us.size <= lag:
        return float(t_s[0]), float(t_s[-1])
    k = int(np.argmax(np.abs(position_us[lag:] - position_us[:-lag])))
    start = min(max(t_s[0], t_s[k] - 0.25 * width_s), max(t_s[0], t_s[-1] - width_s))
    return float(start), float(min(start + width_s, t_s[-1]))


def _time(ax_t, ax_z, ax_r, data, sim, fit) -> None:
    t = data.t_s - data.t_s[0]
    for ax in (ax_t, ax_z):
        ax.plot(t, data.command_us, color="0.6", lw=0.8, label="command")
        ax.plot(t, data.position_us, color="C0", lw=0.8, label="measured position")
        ax.plot(t, sim, color="C1", lw=0.8, label="identified model")
        ax.set_ylabel("command, position (us)")
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
    # above the axes: in the whole record the traces fill every corner
    ax_t.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, frameon=False)
    # zoom: 20 time constants (at least 40 samples) around the servo's largest move, where the
    # lag, the backlash's flat tops and the whole-us command steps show sample by sample
    width = max(20 * fit.time_constant_s, 40 * float(np.median(np.diff(t))))
    start, end = zoom_window(t, data.position_us, fit.time_constant_s, width)
    ax_z.set_xlim(start, end)
    inside = (t >= start) & (t <= end)
    if inside.any():
        vals = np.concatenate([data.command_us[inside], data.position_us[inside], sim[inside]])
        pad = 0.05 * (np.ptp(vals) or 1.0)
        ax_z.set_ylim(vals.min() - pad, vals.max() + pad)
    ax_z.set_title(f"zoom: {start:.2f} to {end:.2f} s, the servo's largest move in one time constant",
                   fontsize=9)
    resid = data.position_us - sim
    ax_r.plot(t, resid, color="C3", lw=0.6)
    ax_r.set_ylabel("residual (us)")
    ax_r.set_title(f"measured - model position, RMS {fit.residual_rms_us:.3g} us", fontsize=9)
    ax_r.set_xlabel("time (s)")
    ax_r.grid(True, alpha=0.3)
