"""Figure of a servo fit: Bode plot with coherence, and the time-domain overlay with residual.

The measured frequency response is the Welch H1 estimate of the data; it is compared with the
same estimate of the identified model simulated on the same command (backlash included: a
describing-function view of the nonlinear model) and with the model's linear part alone.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from zgtool.errors import ZgtoolError  # noqa: E402
from zgtool.io.atomic import write_with  # noqa: E402
from zgtool.models.servo import frequency_response  # noqa: E402

COHERENCE_MIN = 0.6  # bins below this are drawn faint: the estimate there is mostly noise


def check_figure_path(path: str | Path) -> None:
    """Refuse, before any work, a figure name whose suffix matplotlib cannot write."""
    suffix = Path(path).suffix.lower().lstrip(".")
    known = plt.figure().canvas.get_supported_filetypes()
    plt.close("all")
    if suffix not in known:
        raise ZgtoolError(f"{path}: unknown figure format '.{suffix}' (known: {', '.join(sorted(known))})")


def plot_servo_fit(path: str | Path, est) -> None:
    """Write the figure of a fitted ``ServoIdentifier`` to ``path`` (PNG, SVG, PDF by suffix)."""
    check_figure_path(path)
    fit, data = est.result_, est.data_
    fig = plt.figure(figsize=(11, 9), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, height_ratios=[2, 2, 1.3])
    ax_mag, ax_ph, ax_coh = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[2, 0])
    ax_t, ax_z, ax_r = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1]), fig.add_subplot(grid[2, 1])
    _bode(ax_mag, ax_ph, ax_coh, est, fit)
    _time(ax_t, ax_z, ax_r, data, est.simulated_, fit)
    fig.suptitle(f"{Path(data.source).name}: tau = {fit.time_constant_s * 1e3:.1f} ms, "
                 f"deadband = {fit.deadband_us:.2f} us, gain = {fit.gain:.4f}, "
                 f"delay = {fit.delay_s * 1e3:.2f} ms, NRMSE = {fit.fit_nrmse:.4f}",
                 parse_math=False)   # a file name may hold '$'; the title is plain text
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format=Path(path).suffix.lower().lstrip(".")))
    plt.close(fig)


def _bode(ax_mag, ax_ph, ax_coh, est, fit) -> None:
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
    ax_mag.set_ylabel("magnitude (dB)")
    ax_ph.set_ylabel("phase (deg)")
    ax_coh.set_ylabel("coherence")
    ax_coh.set_xlabel("frequency (Hz)")
    ax_coh.set_ylim(0, 1.05)
    ph = np.degrees(np.unwrap(np.angle(h[good])))
    ax_ph.set_ylim(min(ph.min(), -10) - 20, max(ph.max(), 10) + 20)
    ax_mag.legend(fontsize=8)
    for ax in (ax_mag, ax_ph, ax_coh):
        ax.grid(True, which="both", alpha=0.3)


def _time(ax_t, ax_z, ax_r, data, sim, fit) -> None:
    t = data.t_s - data.t_s[0]
    for ax in (ax_t, ax_z):
        ax.plot(t, data.command_us, color="0.6", lw=0.8, label="command")
        ax.plot(t, data.position_us, color="C0", lw=0.8, label="measured position")
        ax.plot(t, sim, color="C1", lw=0.8, label="identified model")
        ax.set_ylabel("us")
        ax.grid(True, alpha=0.3)
    ax_t.legend(fontsize=8, loc="upper left")
    # zoom: a window of 20 time constants (at least 40 samples) a quarter into the record,
    # where the backlash's flat tops and the lag are visible sample by sample
    width = max(20 * fit.time_constant_s, 40 * float(np.median(np.diff(t))))
    start = 0.25 * t[-1]
    ax_z.set_xlim(start, min(start + width, t[-1]))
    inside = (t >= start) & (t <= start + width)
    if inside.any():
        vals = np.concatenate([data.command_us[inside], data.position_us[inside], sim[inside]])
        pad = 0.05 * (np.ptp(vals) or 1.0)
        ax_z.set_ylim(vals.min() - pad, vals.max() + pad)
    ax_z.set_title("zoom", fontsize=9)
    resid = data.position_us - sim
    ax_r.plot(t, resid, color="C3", lw=0.6)
    ax_r.set_ylabel(f"residual (us), rms {fit.residual_rms_us:.3g}")
    ax_r.set_xlabel("time (s)")
    ax_r.grid(True, alpha=0.3)
