"""Online servo fault detection (seed, "Online Fault Detection").

An onboard model of each servo runs beside the real one; the residual r(t) = |y_m(t) - y_a(t)|
between the model's and the measured position raises a fault flag when it exceeds a predefined
threshold (seed). Here the flag needs the residual above the threshold for ``persistence_s``
without a break, so that single noisy samples do not trip it.

The model is the seed's servo: a backlash (play) of total width ``deadband_us`` on the PWM command
(the seed's 5 us dead band for servo backlash), then the first-order lag H(s) = 1/(tau s + 1)
discretised exactly for a command held over each period: y += (1 - exp(-dt/tau)) (b - y). Both
are the steps of ``zgtool.models.servo``, the model the servo fit identifies.

Timing convention (``sample_delay``): 0 means position[k] already reflects command[k] (the model
is advanced with command[k] before the comparison), which is how the reference bench sweeps are
sampled (that fits them better than 1: residual RMS 0.66 vs 0.83 us on the large sweep);
1 means position[k] reflects commands up to k-1 only. A wrong choice costs c |u - y| of residual
per sample, c = 1 - exp(-dt/tau) (5 % of the tracking error at 250 Hz), so it must match the logs.

Threshold (``default_threshold_us``): deadband/2 + k sigma. A healthy servo's position stays
within half the band of what the play leaves it at, so a model whose play state or band is off
errs by up to deadband/2 after a reversal; the rest is the read-back noise sigma. With white
Gaussian noise and that mismatch, a sample exceeds the threshold with probability at most
P(|n| > k sigma) = erfc(k/sqrt 2) (5.7e-7 for k = 5), and N consecutive ones (persistence) with
at most that to the power N for independent samples.

A healthy servo is not the model exactly: its time constant, its timing and its band differ
from the vehicle file's within tolerances, and what that leaves is bounded, not noise. With the
lag gains c = 1 - exp(-dt / tau) of the model and c_t of a true servo whose tau lies in
tau (1 +- d) and whose command may arrive one sample late, the residual r = y_model - y_true
obeys r_k = (1 - c_t) r_{k-1} + (c - c_t)(b_k - y_{k-1}) + c_t (b_k - b_{k-1}) (b the play
output, y the model position; subtract the two lag steps), so

    R_k = (1 - c_slow) R_{k-1} + max|c - c_t| |b_k - y_{k-1}| + c_fast |b_k - b_{k-1}|

bounds |r_k| (c_slow, c_fast: the gains of tau (1 + d) and tau (1 - d)): R grows with what the
model still has to travel, so a step of 300 us (the boost's start) allows the ~10 us a 7 %
slower servo trails by, while a servo at rest allows nothing. The detector flags a residual above
the threshold plus R (``from_vehicle``: tau +-30 %, one sample of skew, a band up to three times
the file's); a stuck, runaway or five-times-slow servo leaves the band within a few samples of
the command moving (the residual grows with (1 - exp(-t / tau)) of the step, R with at most 0.3
of it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.models.servo import lag_gain, lag_step, play_step

N_ROTORS = 4
#: Tolerances of a healthy servo against the vehicle file's model (``from_vehicle``): its time
#: constant within +-30 % (the range `zgtool tune` checks the loops' margins against, the Monte
#: Carlo's 3-sigma spread), its command up to one sample late (SPEC 4.1: channels may lag one
#: another by up to one sample period; a PWM frame), its backlash up to three times the file's
#: band (servos wear; healthy builds flown at 9-14 us against the file's 5 us aborted their
#: missions on a false servo fault).
TAU_TOLERANCE = 0.3
DEADBAND_TOLERANCE = 2.0


@dataclass(frozen=True)
class FaultEvent:
    """One detected fault: rotor 1..4, when it was flagged, when the residual run that led to
    the flag began, and the largest residual seen on that rotor from then on."""

    rotor: int
    detected_s: float
    first_exceed_s: float
    peak_residual_us: float

    def to_dict(self) -> dict:
        return {"rotor": self.rotor, "detected_s": self.detected_s, "first_exceed_s": self.first_exceed_s,
                "peak_residual_us": self.peak_residual_us}


def default_threshold_us(deadband_us: float, noise_sigma_us: float, k_sigma: float = 5.0) -> float:
    """deadband/2 (largest healthy play mismatch) + k sigma (read-back noise); see module docstring."""
    if deadband_us < 0 or noise_sigma_us < 0 or k_sigma <= 0:
        raise ZgtoolError("fault threshold: needs deadband_us >= 0, noise_sigma_us >= 0, k_sigma > 0")
    return 0.5 * deadband_us + k_sigma * noise_sigma_us


def noise_sigma_us(positions_us) -> float:
    """White-noise sigma of a position read-back, from its second differences.

    For white noise n, n[k+1] - 2 n[k] + n[k-1] has variance 6 sigma^2; a servo's own motion
    contributes (omega dt)^2 of its amplitude, negligible at the sample rates used. The median
    absolute deviation (x 1.4826, its Gaussian consistency factor) ignores the odd step.
    """
    p = np.asarray(positions_us, dtype=float).ravel()
    if p.size < 10 or not np.all(np.isfinite(p)):
        raise ZgtoolError("noise estimate: needs at least 10 finite position samples")
    d2 = np.diff(p, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


class ServoModel:
    """N servos as play (total width ``deadband_us``) then first-order lag, on plain floats: the
    streaming form of ``zgtool.models.servo`` (its ``play_step`` and ``lag_step``)."""

    __slots__ = ("time_constant_s", "half_band_us", "play", "position", "_dt", "_c")

    def __init__(self, time_constant_s: float, deadband_us: float, positions_us=(0.0,) * N_ROTORS):
        if not time_constant_s > 0 or not deadband_us >= 0:
            raise ZgtoolError(f"servo model: needs time_constant_s > 0 and deadband_us >= 0, "
                              f"got {time_constant_s}, {deadband_us}")
        self.time_constant_s = float(time_constant_s)
        self.half_band_us = 0.5 * float(deadband_us)
        self._dt = self._c = -1.0
        self.reset(positions_us)

    def reset(self, positions_us, commands_us=None) -> None:
        """At rest at ``positions_us``; with commands, the play state is placed within half the band of them."""
        self.position = [float(p) for p in positions_us]
        if commands_us is None:
            self.play = list(self.position)
        else:
            self.play = [play_step(u, p, self.half_band_us) for p, u in zip(self.position, commands_us)]

    def step(self, commands_us, dt: float) -> list[float]:
        """Hold ``commands_us`` for ``dt`` seconds; returns the positions at the end."""
        if dt != self._dt:
            self._dt, self._c = dt, lag_gain(dt, self.time_constant_s)
        c, hb, play, pos = self._c, self.half_band_us, self.play, self.position
        for i, u in enumerate(commands_us):
            b = play[i] = play_step(u, play[i], hb)
            pos[i] = lag_step(pos[i], b, c)
        return pos


class ServoFaultDetector:
    """Residual fault detector for the four servos (seed); see the module docstring."""

    def __init__(self, time_constant_s: float, deadband_us: float, threshold_us: float,
                 persistence_s: float, dt: float, *, sample_delay: int = 0, tau_tolerance: float = 0.0,
                 skew_tolerance: bool = False):
        """``tau_tolerance`` (relative) and ``skew_tolerance`` (one sample) widen the threshold
        by the mis-modelled servo's bound R (module docstring); 0 and False: the exact model."""
        if not threshold_us > 0 or not persistence_s >= 0 or not dt > 0:
            raise ZgtoolError(f"fault detector: needs threshold_us > 0, persistence_s >= 0, dt > 0, "
                              f"got {threshold_us}, {persistence_s}, {dt}")
        if sample_delay not in (0, 1):
            raise ZgtoolError(f"fault detector: sample_delay must be 0 or 1, got {sample_delay}")
        if not 0.0 <= tau_tolerance < 1.0:
            raise ZgtoolError(f"fault detector: tau_tolerance must be in [0, 1), got {tau_tolerance}")
        self.model = ServoModel(time_constant_s, deadband_us)
        self.threshold_us = float(threshold_us)
        self.persistence_s = float(persistence_s)
        self.dt = float(dt)
        self.sample_delay = sample_delay
        self.tau_tolerance = float(tau_tolerance)
        self.skew_tolerance = bool(skew_tolerance)
        self.reset()

    def bound_gains(self, dt: float) -> tuple[float, float, float]:
        """(c_slow, max |c - c_t|, c_fast or 0 without skew) of the bound R over a step dt."""
        tau, d = self.model.time_constant_s, self.tau_tolerance
        c, slow, fast = lag_gain(dt, tau), lag_gain(dt, tau * (1.0 + d)), lag_gain(dt, tau * (1.0 - d))
        return slow, max(fast - c, c - slow), fast if self.skew_tolerance else 0.0

    @classmethod
    def from_vehicle(cls, vehicle, dt: float, noise_sigma_us: float, *, k_sigma: float = 5.0,
                     persistence_s: float = 0.02, sample_delay: int = 0) -> ServoFaultDetector:
        """The vehicle's servo model with the default threshold.

        persistence_s = 0.02 s is 5 samples at 250 Hz: it multiplies the exponent of the white-noise
        false-alarm probability by 5 and adds only a quarter of the 0.075 s servo lag to detection.
        """
        s = vehicle.servo
        widest = s.deadband_us * (1.0 + DEADBAND_TOLERANCE)
        return cls(s.time_constant_s, s.deadband_us, default_threshold_us(widest, noise_sigma_us, k_sigma),
                   persistence_s, dt, sample_delay=sample_delay, tau_tolerance=TAU_TOLERANCE, skew_tolerance=True)

    def reset(self) -> None:
        self._started = False
        self._k = 0
        self.residual_us = [0.0] * N_ROTORS
        self.bound_us = [0.0] * N_ROTORS
        self._run_s = [0.0] * N_ROTORS
        self._first_s = [0.0] * N_ROTORS
        self._run_peak = [0.0] * N_ROTORS
        self._detected: list[tuple[float, float] | None] = [None] * N_ROTORS
        self._peak = [0.0] * N_ROTORS
        self.flags = (False,) * N_ROTORS

    @property
    def events(self) -> list[FaultEvent]:
        """Faults found so far, in order of detection."""
        out = [FaultEvent(i + 1, d[0], d[1], self._peak[i]) for i, d in enumerate(self._detected) if d is not None]
        return sorted(out, key=lambda e: (e.detected_s, e.rotor))

    def step(self, commands_us4, positions_us4) -> tuple[bool, bool, bool, bool]:
        """One sample at the detector's own period ``dt``; returns the latched per-rotor flags."""
        t = self._k * self.dt  # (a running sum would drift from k dt by round-off)
        self._k += 1
        return self._update(commands_us4, positions_us4, self.dt, t)

    def _update(self, cmd, pos, dt: float, t: float):
        model = self.model
        if not self._started:
            self._started = True
            if self.sample_delay == 0:
                model.reset(pos, cmd)
            else:
                model.reset(pos)
                model.step(cmd, dt)
            return self.flags
        if self.sample_delay == 0:
            self._step_model(cmd, dt)
            ym = model.position
            res = [abs(ym[i] - pos[i]) for i in range(N_ROTORS)]
        else:
            ym = model.position
            res = [abs(ym[i] - pos[i]) for i in range(N_ROTORS)]
            bound = list(self.bound_us)
            self._step_model(cmd, dt)
        self.residual_us = res
        bound = self.bound_us if self.sample_delay == 0 else bound
        changed = False
        for i in range(N_ROTORS):
            r = res[i]
            if self._detected[i] is not None:
                if r > self._peak[i]:
                    self._peak[i] = r
                continue
            if r > self.threshold_us + bound[i]:
                if self._run_s[i] == 0.0:
                    self._first_s[i], self._run_peak[i] = t, r
                self._run_s[i] += dt
                if r > self._run_peak[i]:
                    self._run_peak[i] = r
                # Each sample stands for the period ending at it; 1e-9 dt absorbs round-off in the sum.
                if self._run_s[i] >= self.persistence_s - 1e-9 * dt:
                    self._detected[i] = (t, self._first_s[i])
                    self._peak[i] = self._run_peak[i]
                    changed = True
            else:
                self._run_s[i] = 0.0
        if changed:
            self.flags = tuple(d is not None for d in self._detected)
        return self.flags

    def _step_model(self, cmd, dt: float) -> None:
        """Advance the model over dt and the mis-model bound R with it (module docstring)."""
        model = self.model
        play0, pos0 = list(model.play), list(model.position)
        model.step(cmd, dt)
        if self.tau_tolerance == 0.0 and not self.skew_tolerance:
            return
        slow, dc, fast = self.bound_gains(dt)
        for i in range(N_ROTORS):
            b = model.play[i]
            self.bound_us[i] = (1.0 - slow) * self.bound_us[i] + dc * abs(b - pos0[i]) + fast * abs(b - play0[i])

    def run(self, t_s, commands_us, positions_us) -> list[FaultEvent]:
        """Replay a log from a fresh state: t_s (N,), commands and positions (N, 4) in us.

        The sample spacing is taken from t_s (the lag is re-discretised when it changes).
        Leaves the residuals in ``residuals_us_`` (N, 4).
        """
        t = np.asarray(t_s, dtype=float)
        cmd = np.asarray(commands_us, dtype=float)
        pos = np.asarray(positions_us, dtype=float)
        _check_log(t, cmd, pos)
        self.reset()
        out = np.zeros((t.size, N_ROTORS))
        cmd_rows, pos_rows, times = cmd.tolist(), pos.tolist(), t.tolist()
        prev = times[0] - self.dt
        for k, (tk, c, p) in enumerate(zip(times, cmd_rows, pos_rows)):
            self._update(c, p, tk - prev, tk)
            prev = tk
            out[k] = self.residual_us
        self.residuals_us_ = out
        return self.events


def _check_log(t, cmd, pos) -> None:
    if t.ndim != 1 or t.size < 2:
        raise ZgtoolError("fault replay: t_s must be a 1-D array of at least 2 samples")
    for name, a in (("commands_us", cmd), ("positions_us", pos)):
        if a.shape != (t.size, N_ROTORS):
            raise ZgtoolError(f"fault replay: {name} must have shape ({t.size}, {N_ROTORS}), got {a.shape}")
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise ZgtoolError(f"fault replay: {name} has a non-finite value in row {int(np.argmax(bad))}")
    steps = np.diff(t)
    if not np.all(steps > 0):
        raise ZgtoolError(f"fault replay: t_s not strictly increasing at row {int(np.argmax(steps <= 0)) + 1}")
