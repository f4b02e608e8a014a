"""Figures of `zgtool simulate`: the seed's Fig. "simgz" (altitude, speed, |specific force| on a
log axis with the threshold, rotor commands and modes against time), and the Monte Carlo
summary (window distributions at 1e-3 g and 1e-2 g, outcomes, fault detection)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.ticker import MaxNLocator

from zgtool.constants import G0
from zgtool.figures import LEGEND_RIGHT_IN, Margins, figure_grid, legend_outside, new_figure, log_ticks
from zgtool.io.flightlog import ACC, SERVO_CMD, FlightLog

#: The mission figure, 10 x 10 in, four panels sharing the time axis: the suptitle above, the
#: legends of the level and command panels right, the time axis and the mode legend (two rows)
#: below, no tick labels between the panels.
_MISSION = Margins(right_in=LEGEND_RIGHT_IN, bottom_in=1.05, top_in=0.4, row_gap_in=0.2)
MODE_COLOURS = {"manual": "#dddddd", "countdown": "#f5e6a8", "ascent": "#f4b183", "microgravity": "#a9d18e",
                "braking": "#9dc3e6", "hold": "#c9c9ff", "abort": "#ff9999", "terminate": "#ff4d4d"}


def shade_modes(ax, log: FlightLog) -> None:
    if log.mode is None:
        return
    t, mode = log.t_s, log.mode
    starts = np.flatnonzero(np.r_[True, mode[1:] != mode[:-1]])
    ends = np.r_[starts[1:], len(t) - 1]
    for s, e in zip(starts, ends):
        ax.axvspan(t[s], t[e], color=MODE_COLOURS.get(str(mode[s]), "#eeeeee"), alpha=0.5, lw=0)


def mission_figure(log: FlightLog, threshold_g: float, title: str = "", fixed_pitch: bool = False) -> Figure:
    """Altitude, climb speed, level and the four rotor commands against time, modes shaded.
    With ``fixed_pitch`` the command channels hold rotor-speed targets (rad/s), not servo pulses."""
    t = log.t_s
    fig, axes = figure_grid(10, 10, _MISSION, 4, sharex=True)
    axes[0].plot(t, -log["pos_d_m"], "k")
    axes[0].set_ylabel("altitude (m)")
    axes[1].plot(t, -log["vel_d_mps"], "k")
    axes[1].set_ylabel("climb speed (m/s)")
    level = np.linalg.norm(log.stack(ACC), axis=1) / G0
    axes[2].semilogy(t, np.maximum(level, 1e-6), "k", lw=0.6, label="|specific force|,\nmeasured (raw)")
    if "true_acc_x_mps2" in log:
        true = np.linalg.norm(log.stack(("true_acc_x_mps2", "true_acc_y_mps2", "true_acc_z_mps2")), axis=1) / G0
        axes[2].semilogy(t, np.maximum(true, 1e-6), "tab:green", lw=0.8, label="true (raw)")
    axes[2].axhline(threshold_g, color="tab:red", ls="--", label=f"threshold\n{threshold_g:g} g")
    axes[2].set_ylabel("level (g)")
    axes[2].set_ylim(1e-5, 10)
    log_ticks(axes[2])
    legend_outside(axes[2])
    for i, name in enumerate(SERVO_CMD):
        axes[3].plot(t, log[name], lw=0.8, label=f"rotor {i + 1}")
    axes[3].set_ylabel("rotor speed command (rad/s)" if fixed_pitch else "servo command (us)")
    axes[3].set_xlabel("time (s)")
    legend_outside(axes[3])
    for ax in axes:
        shade_modes(ax, log)
        ax.grid(True, alpha=0.3)
    handles = [Rectangle((0, 0), 1, 1, color=c, alpha=0.5) for c in MODE_COLOURS.values()]
    fig.legend(handles, list(MODE_COLOURS), loc="lower center", bbox_to_anchor=(0.5, 0.01), ncol=8, fontsize=8,
               title="mode", title_fontsize=8)
    fig.suptitle(title or "zgtool simulate: microgravity mission", parse_math=False)   # names may hold '$'
    return fig


def _window_histograms(ax, df, columns, threshold_g: float, required_s: float) -> None:
    bins = np.linspace(0.0, max(required_s, float(df[[c for c, _ in columns]].to_numpy().max())) * 1.05, 31)
    for column, label in columns:
        ax.hist(df[column], bins=bins, alpha=0.6, label=label)
    ax.axvline(required_s, color="tab:red", ls="--", label=f"requirement {required_s:g} s")
    ax.set_xlabel(f"longest window under {threshold_g:g} g (s)")
    ax.set_ylabel("missions (count)")
    ax.legend(fontsize=8, loc="best")


def _outcomes(ax, summary: dict) -> None:
    status = summary["exit_status"]
    names = sorted(status)
    bars = ax.bar(names, [status[k] for k in names], color="tab:gray")
    ax.bar_label(bars, fontsize=8)
    ax.set_ylabel("missions (count)")
    ax.set_xlabel("exit status")
    ax.set_title(f"outcomes: {summary['fraction_inside_geofence']:.1%} inside the geofence, "
                 f"max radius {summary['max_radius_m']:.1f} m", fontsize=9)


def _fault_results(ax, df) -> None:
    """Injected faults by kind, detected or not, and false alarms (runs with a spurious flag)."""
    injected = df[df["fault"].fillna("").astype(bool)]
    kinds = injected["fault"].str.split(";").str[0].str.extract(r":(\w+)@")[0]
    names = sorted(set(kinds))
    detected = [int(injected.loc[kinds == k, "detected_s"].notna().sum()) for k in names]
    missed = [int((kinds == k).sum()) - d for k, d in zip(names, detected)]
    alarms = int(df["false_alarms"].sum())
    labels = [*names, "false alarms"]
    ax.bar(labels, [*detected, 0], color="tab:green", label="detected")
    top = ax.bar(labels, [*missed, alarms], bottom=[*detected, 0], color="tab:orange",
                 label="not detected / false alarm")
    ax.bar_label(top, labels=[str(int((kinds == k).sum())) for k in names] + [str(alarms)], fontsize=8)
    ax.set_ylabel("faults (count)")
    ax.set_xlabel("injected fault kind")
    ax.set_title("servo fault detector" if names else "servo fault detector (no fault injected)", fontsize=9)
    ax.legend(fontsize=8, loc="best")


def monte_carlo_figure(df, summary: dict, threshold_g: float, required_s: float) -> Figure:
    """Four panels of a Monte Carlo: the longest window under the mission threshold (measured and
    true), the true longest window under 1e-2 g, exit statuses, and fault detection."""
    fig = new_figure(11, 8)
    (a, b), (c, d) = fig.subplots(2, 2)
    _window_histograms(a, df, (("longest_window_s", "measured accelerometer"),
                               ("longest_window_true_s", "true specific force")), threshold_g, required_s)
    _window_histograms(b, df, (("longest_window_true_1e-2g_s", "true specific force"),), 1e-2, required_s)
    _outcomes(c, summary)
    _fault_results(d, df)
    for ax in (a, b, c, d):
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))   # counts of missions
    fig.suptitle(f"Monte Carlo: {len(df)} dispersed missions")
    return fig
