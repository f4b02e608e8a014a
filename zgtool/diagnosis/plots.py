"""Figures of the force replay and of diagnose, as matplotlib Figures (no pyplot)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from zgtool.figures import new_figure

#: what a replay/diagnose channel prefix measures, and its unit (diagnose.replay: body axes)
_CHANNELS = {"acc": ("accelerometer", "m/s²"), "kin": ("specific force from velocity", "m/s²"),
             "alpha": ("angular acceleration", "rad/s²")}


def channel_label(name: str, suffix: str = "") -> str:
    """Axis label of a channel such as ``acc_z``: what it is, the body axis, and its unit."""
    kind, axis = name.rsplit("_", 1)
    what, unit = _CHANNELS.get(kind, (kind, "as logged"))
    return f"{what} {axis}{suffix}\n({unit})"


def replay_figure(report, title: str) -> Figure:
    """Measured against model (left), and their difference (right), for the vertical channels
    and the roll channels, on the samples the comparison uses."""
    s = report.series
    t, use = s["t_s"], s["use"]
    names = [n for n in ("acc_z", "kin_z", "acc_x", "alpha_x") if n in s]
    fig = new_figure(11, 2.4 * len(names) + 0.6)
    axes = fig.subplots(len(names), 2, sharex=True, squeeze=False)
    for row, name in zip(axes, names):
        meas, model = s[name]
        m = np.where(use, meas, np.nan)
        row[0].plot(t, m, lw=0.9, label="measured")
        row[0].plot(t, np.where(use, model, np.nan), lw=0.9, ls="--", label="model")
        row[0].set_ylabel(channel_label(name))
        row[1].plot(t, m - model, lw=0.8, color="C3")
        row[1].axhline(0.0, color="k", lw=0.5)
        row[1].set_ylabel(channel_label(name, ",\nmeasured - model"))
        for ax in row:
            ax.grid(True, alpha=0.3)
    axes[0][0].legend(loc="best", fontsize=8)
    axes[0][0].set_title("measured and model", fontsize=10)
    axes[0][1].set_title("residual", fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    return fig


def diagnose_figure(before: dict, after: dict, t_s: np.ndarray, model_label: str) -> Figure:
    """Residual (measured - model) of each force channel with the model as given and with the
    final model, named by ``model_label`` (every effect found, refitted together)."""
    names = [n for n in before if not n.startswith("servo")]
    fig = new_figure(10, 2.0 * len(names) + 0.8)
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        ax.plot(t_s, before[name], lw=0.8, label="model as given")
        ax.plot(t_s, after[name], lw=0.8, label=model_label)
        ax.set_ylabel(f"{name}\n({_CHANNELS.get(name.rsplit('_', 1)[0], ('', 'as logged'))[1]})", fontsize=9)
        ax.grid(True, alpha=0.3)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=9)
    fig.suptitle("residual = measured - model, body axes (acc: accelerometer; kin: specific force from "
                 "the logged velocity)", fontsize=9)
    axes[-1, 0].set_xlabel("time (s)")
    return fig
