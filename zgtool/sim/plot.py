"""The seed's Fig. "simgz": altitude, speed, |specific force| (log axis) with the threshold,
servo commands and modes against time."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from zgtool.constants import G0  # noqa: E402
from zgtool.io.atomic import write_with  # noqa: E402
from zgtool.io.flightlog import ACC, SERVO_CMD, FlightLog  # noqa: E402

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


def mission_figure(log: FlightLog, threshold_g: float, path, title: str = "") -> None:
    t = log.t_s
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    alt = -log["pos_d_m"]
    climb = -log["vel_d_mps"]
    level = np.linalg.norm(log.stack(ACC), axis=1) / G0
    axes[0].plot(t, alt, "k")
    axes[0].set_ylabel("altitude (m)")
    axes[1].plot(t, climb, "k")
    axes[1].set_ylabel("climb speed (m/s)")
    axes[2].semilogy(t, np.maximum(level, 1e-6), "k", lw=0.6, label="|specific force|, measured (raw, unfiltered)")
    if "true_acc_x_mps2" in log:
        true = np.linalg.norm(log.stack(("true_acc_x_mps2", "true_acc_y_mps2", "true_acc_z_mps2")), axis=1) / G0
        axes[2].semilogy(t, np.maximum(true, 1e-6), "tab:green", lw=0.8, label="true (raw)")
    axes[2].axhline(threshold_g, color="tab:red", ls="--", label=f"threshold {threshold_g:g} g")
    axes[2].set_ylabel("level (g)")
    axes[2].set_ylim(1e-5, 10)
    axes[2].legend(loc="upper right", fontsize=8)
    for i, name in enumerate(SERVO_CMD):
        axes[3].plot(t, log[name], lw=0.8, label=f"rotor {i + 1}")
    axes[3].set_ylabel("servo command (us)")
    axes[3].set_xlabel("time (s)")
    axes[3].legend(loc="upper right", fontsize=8, ncol=4)
    for ax in axes:
        shade_modes(ax, log)
        ax.grid(True, alpha=0.3)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.5) for c in MODE_COLOURS.values()]
    fig.legend(handles, list(MODE_COLOURS), loc="lower center", ncol=8, fontsize=8)
    fig.suptitle(title or "zgtool simulate: microgravity mission", parse_math=False)   # names may hold '$'
    fig.tight_layout(rect=(0, 0.03, 1, 0.97))
    write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
