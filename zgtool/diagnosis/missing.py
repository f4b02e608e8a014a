"""Missing samples in a log (NaN rows: a logger that dropped samples, a ULog topic that paused):
bridged before the zero-phase filter, so that a few bad rows do not blank the filter's whole span."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import SERVO_CMD, FlightLog


def bridge_missing(log: FlightLog, max_bridge_s: float) -> tuple[FlightLog, int, np.ndarray]:
    """The log with every missing (NaN) sample of a channel bridged -- linear in time, commands
    held (zero-order, as a servo holds its last command) -- so one bad row does not blank the
    zero-phase filter's whole span; returns (log, samples bridged, mask of samples in bridges
    longer than ``max_bridge_s``, to be left out). A channel with nothing to bridge from is refused."""
    t = log.t_s
    chans, count, long_gap = {}, 0, np.zeros(t.size, dtype=bool)
    for name, v in log.channels.items():
        bad = ~np.isfinite(v)
        if not bad.any():
            chans[name] = v
            continue
        if bad.all():
            raise ZgtoolError(f"{log.source}: field '{name}': no finite sample")
        count = max(count, int(bad.sum()))
        good = np.flatnonzero(~bad)
        if name in SERVO_CMD:
            held = good[np.clip(np.searchsorted(good, np.arange(t.size), side="right") - 1, 0, None)]
            chans[name] = v[held]
        else:
            chans[name] = np.interp(t, t[good], v[good])
        long_gap |= _long_runs(bad, t, max_bridge_s)
    if not count:
        return log, 0, long_gap
    return FlightLog(t, chans, log.mode, log.source, log.meta), count, long_gap


def _long_runs(bad: np.ndarray, t: np.ndarray, max_s: float) -> np.ndarray:
    """Mask of the runs of ``bad`` longer than ``max_s``."""
    labels, n = ndimage.label(bad)
    out = np.zeros(bad.size, dtype=bool)
    for k, sl in enumerate(ndimage.find_objects(labels), 1):
        a, b = sl[0].start, sl[0].stop
        if t[min(b, t.size - 1)] - t[max(a - 1, 0)] > max_s:
            out[a:b] = True
    return out
