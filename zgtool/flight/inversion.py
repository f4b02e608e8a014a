"""The flight computer's actuator inversion: static thrust inversion (thrust -> whole PWM
microseconds) and the servo lag and backlash compensator."""

from __future__ import annotations

import math

import numpy as np

from zgtool.dynamics.model import VehicleModel


def grid_index(value: float, lo: float, step: float, last: int) -> tuple[int, float]:
    """Cell and fraction of ``value`` on the uniform grid lo + k step, k = 0..last, clamped to
    its ends: plain floats, so the compiled closed loop runs this source as is."""
    s = (value - lo) / step
    if s <= 0.0:
        return 0, 0.0
    if s >= last:
        return last - 1, 1.0
    i = int(s)
    return i, s - i


def _inverse_tables(curve, lo_n: float, hi_n: float, points: int) -> tuple[float, tuple, tuple]:
    """(thrust step N, servo command per grid thrust us, dQ/dT per grid thrust m) of the inverse
    table: a pure function of the curve and the grid, so the curve memoizes it."""
    grid = np.linspace(lo_n, hi_n, points)
    cmd = tuple(float(c) for c in curve.command_us(grid))
    # yaw effectiveness dQ/dT on the same thrust grid (m), sign flips with negative thrust
    dq = np.asarray(curve.dtorque_dcommand(np.asarray(cmd)), dtype=float)
    dt = np.asarray(curve.dthrust_dcommand(np.asarray(cmd)), dtype=float)
    return float(grid[1] - grid[0]), cmd, tuple(float(v) for v in dq / np.maximum(dt, 1e-9))


class ThrustInverter:
    """Static inversion of the thrust curve (seed "System Identification of actuators"): per-rotor
    thrust (N, at the stand density) -> servo command, through a dense table of the same fit the
    plant uses, then rounded to whole microseconds as a flight controller emits them."""

    def __init__(self, vehicle, model: VehicleModel, points: int = 2001):
        self.fixed_pitch = model.fixed_pitch
        self.lo_n, self.hi_n = model.thrust_min_n, model.thrust_max_n
        if model.fixed_pitch:
            self.kt = model.plant.kt_n_per_radps2
            self.w_max = model.max_rotor_speed_radps
            return
        curve = vehicle.thrust_curve.curve
        self.step_n, self.cmd, self.dq_dt = curve.memo(
            ("inverse", self.lo_n, self.hi_n, points), lambda: _inverse_tables(curve, self.lo_n, self.hi_n, points))
        self.cmd_lo, self.cmd_hi = model.command_lo_us, model.command_hi_us

    def _index(self, thrust_n: float):
        return grid_index(thrust_n, self.lo_n, self.step_n, len(self.cmd) - 1)

    def position(self, thrust_n: float) -> float:
        """Actuator position for a per-rotor thrust: servo us (variable pitch) or rad/s (fixed)."""
        if self.fixed_pitch:
            return min(self.w_max, math.sqrt(max(thrust_n, 0.0) / self.kt))
        i, f = self._index(thrust_n)
        return self.cmd[i] + f * (self.cmd[i + 1] - self.cmd[i])

    #: Staggered rounding: rotor i rounds after adding STAGGER_US[i], so the four 1-us steps of a
    #: slowly ramping collective fall at four different times and the total thrust moves in
    #: quarter-microsecond steps (sub-LSB resolution from parallel actuators; the offsets sum to
    #: zero, so the mean command is unbiased). With equal rounding the four steps coincide and
    #: each is a 4-us collective jump: about 1.4e-3 g at the coast's thrust slope.
    STAGGER_US = (-0.375, -0.125, 0.125, 0.375)

    def quantize(self, command: float, rotor: int = 1) -> float:
        """Whole microseconds inside the deflection limits, as a flight controller emits them."""
        if self.fixed_pitch:
            return command
        return float(min(self.cmd_hi, max(self.cmd_lo, round(command + self.STAGGER_US[rotor - 1]))))

    def command(self, thrust_n: float, rotor: int = 1) -> float:
        return self.quantize(self.position(thrust_n), rotor)

    def yaw_effectiveness(self, thrust_n: float, kq_fixed: float = 0.0) -> float:
        """dQ/dT at a per-rotor thrust (m): reaction torque gained per newton of thrust."""
        if self.fixed_pitch:
            return kq_fixed
        i, f = self._index(thrust_n)
        return self.dq_dt[i] + f * (self.dq_dt[i + 1] - self.dq_dt[i])


class ServoCompensator:
    """Actuator inversion on the flight computer: lead tau * d/dt cancels the known servo lag
    (the inverse of 1/(tau s + 1), its derivative low-passed at ``derivative_hz`` so sensor noise
    is not amplified without bound: the gains' servo_lead_hz, which `zgtool tune` chooses with
    the 0-g loop, zgtool.tuning.zero_g), and half the deadband is added in the direction of motion to
    cancel the backlash (backlash inverse, Tao & Kokotovic 1996, ch. 2). Without it the servo
    trails a ramping command by tau * rate + deadband / 2, which is what holds the 0-g phase
    above 1e-2 g (a type-1 loop cannot follow the drag ramp)."""

    #: Lead filter when none is given (the attitude loops' original choice).
    DERIVATIVE_HZ = 8.0
    REVERSAL_US_PER_S = 4.0   # direction-of-motion hysteresis, so noise does not flip it
    MAX_LEAD_US = 20.0        # the lead cancels ramps; on steps (phase changes) it would only saturate

    def __init__(self, tau_s: float, deadband_us: float, dt: float, neutral_us: float,
                 derivative_hz: float | None = None):
        self.tau, self.half, self.dt = tau_s, 0.5 * deadband_us, dt
        self.derivative_hz = self.DERIVATIVE_HZ if derivative_hz is None else derivative_hz
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * self.derivative_hz * dt)
        self.prev = None
        self.rate = [0.0] * 4
        self.direction = [0.0] * 4

    def step(self, desired) -> list[float]:
        if self.tau == 0.0 and self.half == 0.0:
            return list(desired)
        if self.prev is None:
            self.prev = list(desired)
        out = []
        for i in range(4):
            raw = (desired[i] - self.prev[i]) / self.dt
            self.rate[i] += self.alpha * (raw - self.rate[i])
            r = self.rate[i]
            if r > self.REVERSAL_US_PER_S:
                self.direction[i] = 1.0
            elif r < -self.REVERSAL_US_PER_S:
                self.direction[i] = -1.0
            lead = max(-self.MAX_LEAD_US, min(self.MAX_LEAD_US, self.tau * r))
            out.append(desired[i] + lead + self.half * self.direction[i])
        self.prev = list(desired)
        return out
