"""Figures of `zgtool tune`: Bode plots of each open loop with its margins marked, the linear
model's step responses of roll angle and roll rate, and the 0-g loop's bandwidth trade."""

from __future__ import annotations

import math
from pathlib import Path

import control
import numpy as np
from matplotlib.figure import Figure

from zgtool.figures import new_figure, save_figure


def bode_figure(name: str, L, rep) -> Figure:
    """Bode plot of the open loop ``L`` with its crossover, gain and phase margins marked."""
    w = np.logspace(-1, math.log10(math.pi * 250), 800)
    fr = control.frequency_response(L, w)
    mag_db = 20 * np.log10(np.abs(fr.complex).ravel())
    phase = np.degrees(np.unwrap(np.angle(fr.complex).ravel()))
    f_hz = w / (2 * math.pi)
    fig = new_figure(7, 6)
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.semilogx(f_hz, mag_db)
    a1.axhline(0, color="k", lw=0.6)
    a1.axvline(rep.crossover_hz, color="C1", ls="--", label=f"crossover {rep.crossover_hz:.2f} Hz")
    wpc = control.stability_margins(L)[3]
    if math.isfinite(rep.gain_margin_db) and np.isfinite(wpc) and wpc > 0:
        f_pc = wpc / (2 * math.pi)
        a1.vlines(f_pc, -rep.gain_margin_db, 0.0, color="C2", lw=3, label=f"gain margin at {f_pc:.1f} Hz")
    a1.set_ylabel("|L| (dB)")
    a1.set_title(f"{name}: PM {rep.phase_margin_deg:.1f} deg, GM {rep.gain_margin_db:.1f} dB, "
                 f"disk margin {rep.disk_margin:.2f}")
    a1.legend(loc="lower left")
    a2.semilogx(f_hz, phase)
    ref = -180.0 + 360.0 * round((np.interp(rep.crossover_hz, f_hz, phase) + 180.0 - rep.phase_margin_deg) / 360.0)
    a2.axhline(ref, color="k", lw=0.6)
    a2.vlines(rep.crossover_hz, ref, ref + rep.phase_margin_deg, color="C1", lw=3, label="phase margin")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a2.legend(loc="lower left")
    for ax in (a1, a2):
        ax.grid(True, which="both", alpha=0.3)
    return fig


def step_figure(result, nonlinear=None) -> Figure:
    """Unit steps of the closed roll rate loop and the closed roll angle loop (linear model), and
    ``nonlinear`` = (t, roll / step) from the nonlinear plant (zgtool.tuning.validate) if given."""
    fig = new_figure(7, 6)
    axes = fig.subplots(2, 1)
    for ax, key, label in ((axes[0], "roll.rate", "roll rate / setpoint (unitless)"),
                            (axes[1], "roll.angle", "roll / setpoint (unitless)")):
        rep = result.loops[key]
        t = np.linspace(0, 4 * max(rep.settling_time_s, 0.1), 1500)
        resp = control.step_response(result.linear[key][1], t)
        ax.plot(resp.time, np.asarray(resp.outputs).ravel(), label="linear model")
        if key == "roll.angle" and nonlinear is not None:
            tn, yn = nonlinear
            keep = tn <= t[-1]
            ax.plot(tn[keep], yn[keep], "--", label="nonlinear plant, 0.02 rad step")
            ax.legend(loc="lower right", fontsize=8)
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_ylabel(label)
        ax.set_title(f"{key}: rise {rep.rise_time_s:.3f} s, overshoot {rep.overshoot_pct:.1f} %, "
                     f"settling {rep.settling_time_s:.2f} s")
        ax.grid(True, alpha=0.3)
    for ax in axes:
        ax.set_xlabel("time (s)")
    return fig


def zero_g_trade_figure(design) -> Figure:
    """The 0-g trade (zgtool.tuning.zero_g): the predicted level at the window's edge against the
    accelerometer filter, best over the integral-gain ladder, one line per (servo lead, observer),
    and the chosen design's parts."""
    fig = new_figure(7, 6)
    a1, a2 = fig.subplots(2, 1)
    keys = sorted({(c.lead_hz, c.observer_hz) for c in design.candidates})
    leads = sorted({k[0] for k in keys})
    observers = sorted({k[1] for k in keys})
    styles = ("s:", "^--", "v-.", "o-", "D-")
    for lead, obs in keys:
        best = {}
        for c in design.candidates:
            if (c.lead_hz, c.observer_hz) == (lead, obs) and c.level_g < best.get(c.filter_hz, math.inf):
                best[c.filter_hz] = c.level_g
        f = sorted(best)
        label = f"lead {lead:g} Hz, " + ("no observer" if obs == 0 else f"observer {obs:g} Hz")
        a1.loglog(f, [best[x] for x in f], styles[observers.index(obs) % len(styles)], ms=3,
                  color=f"C{leads.index(lead)}", label=label)
    ch = design.chosen
    a1.loglog([ch.filter_hz], [ch.level_g], "k*", ms=12, label="chosen")
    a1.set_xlabel("accelerometer filter (Hz)")
    a1.set_ylabel("predicted rms level (g)")
    a1.set_title(f"0-g loop trade, {design.sensor} ({design.sensor_density_mps2_rthz * 1e6 / 9.80665:.0f} ug/rtHz), "
                 f"at {design.window_edge_speed_mps:.1f} m/s")
    a1.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7)
    parts = (("sensor", ch.sensor_g), ("PWM", ch.quantization_g), ("nav. velocity", ch.feedforward_g),
             ("gusts", ch.gust_g))
    a2.bar([p[0] for p in parts], [p[1] for p in parts])
    a2.set_ylabel("chosen design's parts (g rms)")
    a2.set_title(f"chosen: lead {ch.lead_hz:g} Hz, filter {ch.filter_hz:g} Hz, observer {ch.observer_hz:g} Hz, "
                 f"ki {ch.gains.ki:.3g} 1/s")
    for ax in (a1, a2):
        ax.grid(True, which="both", alpha=0.3)
    return fig


def tune_figures(result, nonlinear=None) -> dict[str, Figure]:
    """Every figure of a tuning by file name: the Bode plot of each loop and the roll step
    (with ``nonlinear`` = (t, roll / step) from the nonlinear plant drawn over it if given)."""
    figures = {f"bode_{k.replace('.', '_')}.png": bode_figure(k, result.linear[k][0], rep)
               for k, rep in result.loops.items()}
    figures["step_roll.png"] = step_figure(result, nonlinear)
    if result.zero_g is not None:
        figures["zero_g_trade.png"] = zero_g_trade_figure(result.zero_g)
    return figures


def write_figures(result, out_dir: Path, vehicle=None) -> list[Path]:
    """Write :func:`tune_figures` into ``out_dir``; with ``vehicle`` the step figure also shows the
    nonlinear plant's response (seed Fig. "response": linear against nonlinear)."""
    nonlinear = None
    if vehicle is not None:
        from zgtool.tuning.validate import simulate_roll_step

        step = 0.02
        t, roll = simulate_roll_step(vehicle, result.gains, step_rad=step)
        nonlinear = (t, roll / step)
    return [save_figure(fig, Path(out_dir) / name) for name, fig in tune_figures(result, nonlinear).items()]
