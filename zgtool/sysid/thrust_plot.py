"""Figure of a thrust identification: data and fit, residuals, the inverse, the linearity achieved."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from zgtool.figures import new_figure
from zgtool.sysid.thrust import ThrustIdentification, pass_direction


def _data_panel(ax, ident: ThrustIdentification) -> None:
    stand, fit = ident.stand, ident.fit
    up = pass_direction(stand.command_us) > 0
    grid = np.linspace(*fit.command_range_us, 801)
    ax.plot(stand.command_us[up], stand.thrust_n[up], "^", ms=4, color="C0", label="thrust, up pass")
    ax.plot(stand.command_us[~up], stand.thrust_n[~up], "v", ms=4, color="C9", label="thrust, down pass")
    ax.plot(grid, fit.thrust_n(grid), "-", color="C3", lw=1.2, label=f"fit: {fit.model}")
    lo, hi = fit.invertible_range_us
    ax.axvspan(lo, hi, color="0.9", zorder=0, label="invertible range")
    ax.set_xlabel("command (us)")
    ax.set_ylabel("thrust (N)")
    handles = ax.get_legend_handles_labels()[0]
    if fit.torque_fit is not None:
        tx = ax.twinx()
        q = stand.torque_nm if np.median(stand.torque_nm) >= 0 else -stand.torque_nm
        tx.plot(stand.command_us, q, ".", ms=3, color="C2")
        handles += tx.plot(grid, fit.torque_nm(grid), "-", color="C2", lw=1,
                           label=f"torque fit: {fit.torque_fit.name}")
        tx.set_ylabel("torque (N m)", color="C2")
    # one legend for both y axes; thrust rises with command, so the low-right corner is clear
    ax.legend(handles=handles, loc="lower right", fontsize=7)
    ax.set_title("stand data and fit")


def _residual_panel(ax, ident: ThrustIdentification) -> None:
    stand, fit = ident.stand, ident.fit
    r = stand.thrust_n - fit.thrust_n(stand.command_us)
    ax.axhline(0, color="0.5", lw=0.8)
    ax.plot(stand.command_us, r, "o", ms=3)
    for k in (-2, 2):
        ax.axhline(k * fit.rmse_n, color="C3", ls=":", lw=0.8)
    ax.set_xlabel("command (us)")
    ax.set_ylabel("thrust residual (N)")
    ax.set_title(f"residuals: RMS {fit.rmse_n:.3g} N (dotted: +-2 RMS)")


def _inverse_panel(ax, ident: ThrustIdentification) -> None:
    thrust, cmd = ident.inverse
    ax.plot(ident.stand.thrust_n, ident.stand.command_us, ".", ms=3, color="0.6", label="stand points")
    ax.plot(thrust, cmd, "-", color="C3", lw=1.2, label=f"inverse table ({thrust.size} points)")
    ax.set_xlabel("thrust (N)")
    ax.set_ylabel("command (us)")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("static inversion: thrust -> command")


def _linearity_panel(ax, ident: ThrustIdentification) -> None:
    """Measured minus commanded thrust: a perfectly linearized actuator gives the zero line."""
    lin = ident.linearity
    span = ident.fit.thrust_range_n[1] - ident.fit.thrust_range_n[0]
    ax.axhline(0, color="0.5", lw=0.8, label="ideal: measured = commanded")
    band = 0.002 * span
    ax.axhspan(-band, band, color="C2", alpha=0.15, label="+-0.2% of thrust range")
    ax.plot(lin["commanded_n"], lin["measured_n"] - lin["commanded_n"], "o", ms=3, color="C0",
            label="stand points")
    ax.set_xlabel("commanded thrust through the inverse (N)")
    ax.set_ylabel("measured - commanded thrust (N)")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(f"linearity: slope {lin['line_slope']:.4f}, RMS {lin['rms_error_n']:.3g} N")


def thrust_figure(ident: ThrustIdentification) -> Figure:
    """Four panels: stand data and fit, residuals, the inverse table, the linearity achieved."""
    fig = new_figure(11, 8)
    axes = fig.subplots(2, 2)
    _data_panel(axes[0, 0], ident)
    _residual_panel(axes[0, 1], ident)
    _inverse_panel(axes[1, 0], ident)
    _linearity_panel(axes[1, 1], ident)
    fig.suptitle(f"static thrust curve: {Path(ident.stand.source).name}", fontsize=10,
                 parse_math=False)   # a file name may hold '$'; the title is plain text
    return fig
