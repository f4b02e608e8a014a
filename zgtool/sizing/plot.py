"""Figures of the sizing: the trajectory (the seed's Fig. "traj") and a trade study."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from zgtool.figures import legend_outside, new_figure

_PHASE_COLOURS = {"ascent": "tab:green", "microgravity": "tab:blue", "braking": "tab:red"}


#: unit of a swept vehicle number, from the suffix of its name (the vehicle file's convention)
_SUFFIX_UNITS = {"_kg": "kg", "_m": "m", "_m2": "m²", "_s": "s", "_n": "N", "_w": "W", "_us": "us", "_hz": "Hz",
                 "_mps": "m/s", "_radps": "rad/s", "_nm": "N m", "_g": "g", "_v": "V", "_wh": "Wh", "_deg": "deg"}


def swept_label(name: str) -> str:
    """Axis label of a swept vehicle number: its dotted name and the unit its suffix names."""
    unit = next((u for suffix, u in sorted(_SUFFIX_UNITS.items(), key=lambda kv: -len(kv[0]))
                 if name.endswith(suffix)), "as in the vehicle file")
    return f"{name} ({unit})"


def trajectory_figure(result) -> Figure:
    """Altitude, vertical speed and thrust against time, the three phases shaded."""
    tr, d = result.trajectory, result.to_dict()
    fig = new_figure(9, 9)
    axes = fig.subplots(3, 1, sharex=True)
    spans = [("ascent", 0.0, tr.boost_end_s), ("microgravity", tr.boost_end_s, tr.brake_start_s),
             ("braking", tr.brake_start_s, tr.stop_s)]
    for ax in axes:
        for name, a, b in spans:
            ax.axvspan(a, b, color=_PHASE_COLOURS[name], alpha=0.12, label=name if ax is axes[0] else None)
        ax.grid(True, alpha=0.3)
    axes[0].plot(tr.t_s, tr.altitude_m, "k")
    axes[0].axhline(result.apex_m, color="tab:blue", ls="--", lw=1, label=f"apex {result.apex_m:g} m")
    axes[0].axhline(result.park_altitude_m, color="tab:red", ls="--", lw=1,
                    label=f"park {result.park_altitude_m:g} m")
    axes[0].set_ylabel("altitude (m)")
    legend_outside(axes[0])
    axes[0].set_title(f"Bang-coast-bang: {d['microgravity_time_s']:.2f} s of microgravity "
                      f"(vacuum limit {d['vacuum_limit_s']:.2f} s)")
    axes[1].plot(tr.t_s, tr.speed_mps, "k")
    axes[1].set_ylabel("vertical speed (m/s)")
    axes[2].plot(tr.t_s, tr.thrust_n, "k", label="thrust used")
    coast = tr.phase == "microgravity"
    avail = np.where(coast, tr.thrust_available_n, np.nan)
    axes[2].plot(tr.t_s, avail, color="tab:gray", ls="--", lw=1, label="available +-thrust")
    axes[2].plot(tr.t_s, -avail, color="tab:gray", ls="--", lw=1)
    axes[2].axhline(result.weight_n, color="tab:orange", ls=":", lw=1, label="weight")
    axes[2].set_ylabel("thrust, all rotors (N)")
    axes[2].set_xlabel("time (s)")
    legend_outside(axes[2])
    return fig


def sweep_figure(sweep, required_s=(4.0, 5.0), vacuum_limit_s: float | None = None) -> Figure:
    """Microgravity time against the swept number; infeasible points marked on the axis."""
    df = sweep.to_pandas()
    x = df[sweep.spec.name].to_numpy(dtype=float)
    feasible = df["feasible"].to_numpy(dtype=bool)
    y = np.where(feasible, df["microgravity_time_s"].to_numpy(dtype=float, na_value=np.nan), np.nan)
    held = np.where(feasible, df["microgravity_time_thrust_limited_s"].to_numpy(dtype=float, na_value=np.nan),
                    np.nan)
    fig = new_figure(9, 5)
    ax = fig.subplots()
    ax.plot(x, y, "o-", color="tab:blue", label="microgravity time (bang-coast-bang)")
    ax.plot(x, held, "s--", color="tab:purple", ms=4, label="holdable with the available thrust")
    if (~feasible).any():
        ax.plot(x[~feasible], np.zeros((~feasible).sum()), "x", color="tab:red", ms=8, label="cannot fly")
    for req, style in zip(required_s, (":", "--")):
        ax.axhline(req, color="tab:green", ls=style, lw=1, label=f"requirement {req:g} s")
    if vacuum_limit_s is not None:
        ax.axhline(vacuum_limit_s, color="tab:gray", ls="-.", lw=1, label=f"vacuum limit {vacuum_limit_s:.2f} s")
    ax.set_xlabel(swept_label(sweep.spec.name))
    ax.set_ylabel("microgravity time (s)")
    ax.set_title(f"Trade study: microgravity time against {sweep.spec.name}")
    ax.grid(True, alpha=0.3)
    legend_outside(ax)
    return fig
