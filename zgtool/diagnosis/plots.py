"""Figures of the force replay and of diagnose (matplotlib, Agg; PNG bytes)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def replay_figure(report, title: str) -> bytes:
    """Measured against model, and their difference, for the vertical channels."""
    s = report.series
    t, use = s["t_s"], s["use"]
    names = [n for n in ("acc_z", "kin_z", "acc_x", "alpha_x") if n in s]
    fig, axes = plt.subplots(len(names), 2, figsize=(11, 2.3 * len(names)), sharex=True, squeeze=False)
    for row, name in zip(axes, names):
        meas, model = s[name]
        m = np.where(use, meas, np.nan)
        row[0].plot(t, m, lw=0.9, label="measured")
        row[0].plot(t, np.where(use, model, np.nan), lw=0.9, ls="--", label="model")
        row[0].set_ylabel(name)
        row[1].plot(t, m - model, lw=0.8, color="C3")
        row[1].axhline(0.0, color="k", lw=0.5)
        row[1].set_ylabel(f"{name} residual")
    axes[0][0].legend(loc="best", fontsize=8)
    axes[0][0].set_title(title, fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.tight_layout()
    return _png(fig)


def diagnose_figure(before: dict, after: dict, t_s: np.ndarray, effect: str) -> bytes:
    """Residual of each force channel before and after the named effect is added."""
    names = [n for n in before if not n.startswith("servo")]
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 1.6 * len(names)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        ax.plot(t_s, before[name], lw=0.8, label="model as given")
        ax.plot(t_s, after[name], lw=0.8, label=f"with {effect}")
        ax.set_ylabel(name, fontsize=8)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    fig.tight_layout()
    return _png(fig)
