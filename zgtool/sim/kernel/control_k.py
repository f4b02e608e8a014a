"""Compiled control laws of the flight computer, each the same arithmetic, in the same order, as
its readable Python reference: the PID and cascade (zgtool.control.pid), the mixer with its
priority (zgtool.control.mixer.mix), the static inversion and the lag/backlash compensator
(zgtool.flight.inversion), the outer loops and the 0-g loop (zgtool.flight.controller).

Parameters and states live in the flat vectors of ``layout`` (``fp`` the flight computer's
parameters, ``fs`` its state); the tests fly whole missions through both and compare.
"""

from __future__ import annotations

import math


from zgtool.control import mixer
from zgtool.control import pid
from zgtool.flight import controller
from zgtool.flight.controller import ALT_KD_PER_S, ALT_KI_PER_S3, ALT_KP_PER_S2, MAX_CLIMB_ACC_MPS2, SpecificForceLoop
from zgtool.flight import inversion
from zgtool.flight.inversion import ServoCompensator
from zgtool.jit import step_kernel
from zgtool.sim.kernel.layout import FP, FS, PID_PARAMS, PID_STATE

_ENGAGE_MPS2 = SpecificForceLoop.ENGAGE_MPS2
_REVERSAL_US_PER_S = ServoCompensator.REVERSAL_US_PER_S
_MAX_LEAD_US = ServoCompensator.MAX_LEAD_US
#: Outer-loop laws and the yaw wrap, compiled from their Python source (one source for both engines).
wrap_pi = step_kernel(pid.wrap_pi)
tilt_for_acceleration = step_kernel(controller.tilt_for_acceleration)
lateral_acceleration = step_kernel(controller.lateral_acceleration)
drift_acceleration = step_kernel(controller.drift_acceleration)
coast_tilt = step_kernel(controller.coast_tilt)


@step_kernel
def pid_step(fp, fs, j, setpoint, measurement, dt, measurement_rate, has_rate):
    """zgtool.control.pid.Pid.step (derivative on measurement, back-calculation) for PID block j."""
    p, s = FP.PID + PID_PARAMS * j, FS.PID + PID_STATE * j
    e = setpoint - measurement
    if has_rate:
        x = -measurement_rate
    else:
        x = 0.0 if fs[s + 3] == 0.0 else -(measurement - fs[s + 2]) / dt
    fs[s + 2], fs[s + 3] = measurement, 1.0
    a = fp[p + 3]
    fs[s + 1] = a * fs[s + 1] + (1.0 - a) * fp[p + 2] * x
    v = fp[p + 0] * e + fs[s + 0] + fs[s + 1]
    lo, hi = fp[p + 4], fp[p + 5]
    u = lo if v < lo else (hi if v > hi else v)
    ki = fp[p + 1]
    if ki != 0.0:
        inc = ki * dt * e
        inc += fp[p + 7] * (u - v)
        lim = fp[p + 6]
        i = fs[s + 0] + inc
        fs[s + 0] = -lim if i < -lim else (lim if i > lim else i)
    return u


@step_kernel
def attitude_step(fp, fs, sp_roll, sp_pitch, sp_yaw, rpy, gyro, out):
    """AttitudeController.step: out = (roll, pitch, yaw) torques (N m)."""
    dt = fp[FP.DT]
    for axis in range(3):
        sp = (sp_roll, sp_pitch, sp_yaw)[axis]
        if axis == 2:
            err = wrap_pi(sp - rpy[axis])
            rate_sp = pid_step(fp, fs, 2 * axis, err, 0.0, dt, gyro[axis], True) + 0.0
        else:
            rate_sp = pid_step(fp, fs, 2 * axis, sp, rpy[axis], dt, gyro[axis], True) + 0.0
        out[axis] = pid_step(fp, fs, 2 * axis + 1, rate_sp, gyro[axis], dt, 0.0, False)


@step_kernel
def altitude_hold(fp, fs, alt_sp, alt, climb):
    """zgtool.flight.controller.AltitudeHold.step (climb-rate limit 4 m/s)."""
    max_speed = 4.0
    err = alt_sp - alt
    speed_sp = max(-max_speed, min(max_speed, ALT_KP_PER_S2 / ALT_KD_PER_S * err))
    fs[FS.ALT_INT] = max(-2.0, min(2.0, fs[FS.ALT_INT] + ALT_KI_PER_S3 * err * fp[FP.DT]))
    acc = ALT_KD_PER_S * (speed_sp - climb) + fs[FS.ALT_INT]
    return max(-MAX_CLIMB_ACC_MPS2, min(MAX_CLIMB_ACC_MPS2, acc))


@step_kernel
def zero_g_reset(fs, accel_z):
    fs[FS.ZG_FILT] = accel_z
    fs[FS.ZG_PREV] = accel_z
    fs[FS.ZG_INT] = 0.0
    fs[FS.ZG_DIST] = 0.0
    fs[FS.ZG_ENGAGED] = 0.0
    fs[FS.ZG_TICKS] = 0.0


@step_kernel
def zero_g_step(fp, fs, accel_z, drag_feedforward_n, thrust_now_n, has_thrust):
    """zgtool.flight.controller.SpecificForceLoop.step: collective thrust (N); ``thrust_now_n``
    the onboard servo model's thrust, read when ``has_thrust`` (the reference's not None)."""
    dt, mass = fp[FP.DT], fp[FP.MASS]
    fs[FS.ZG_FILT] += fp[FP.ZG_ALPHA] * (accel_z - fs[FS.ZG_FILT])
    e = fs[FS.ZG_FILT]
    de = (e - fs[FS.ZG_PREV]) / dt
    fs[FS.ZG_PREV] = e
    beta = fp[FP.ZG_BETA]
    if beta > 0.0 and has_thrust:
        felt = thrust_now_n + mass * accel_z
        fs[FS.ZG_DIST] += beta * (felt - drag_feedforward_n - fs[FS.ZG_DIST])
    fs[FS.ZG_TICKS] += 1.0
    if fs[FS.ZG_ENGAGED] == 0.0 and (abs(e) <= _ENGAGE_MPS2 or fs[FS.ZG_TICKS] >= fp[FP.ZG_ENGAGE_TICKS]):
        fs[FS.ZG_ENGAGED] = 1.0
    if fs[FS.ZG_ENGAGED] == 0.0:
        return drag_feedforward_n + mass * fs[FS.ZG_INT]
    fs[FS.ZG_INT] = max(-3.0, min(3.0, fs[FS.ZG_INT] + fp[FP.ZG_KI] * e * dt))
    return drag_feedforward_n + fs[FS.ZG_DIST] + mass * (fp[FP.ZG_KP] * e + fs[FS.ZG_INT] + fp[FP.ZG_KD] * de)


_mix_unchecked = step_kernel(mixer.mix_unchecked)


@step_kernel
def mix(roll, pitch, yaw, thrust, u_min, u_max, out):
    """zgtool.control.mixer.mix (its closed form compiled from the Python source) into out[0:4];
    returns the MixLevel, or -1 for a non-finite command (the Python reference raises; the loop
    stops with an error)."""
    if not (math.isfinite(roll) and math.isfinite(pitch) and math.isfinite(yaw) and math.isfinite(thrust)):
        return -1
    u1, u2, u3, u4, level = _mix_unchecked(roll, pitch, yaw, thrust, u_min, u_max)
    out[0], out[1], out[2], out[3] = u1, u2, u3, u4
    return level.value


_grid_index = step_kernel(inversion.grid_index)


@step_kernel
def inverse_position(fp, cmd_table, thrust_n):
    """ThrustInverter.position: servo us (variable pitch) or rotor speed rad/s (fixed)."""
    if fp[FP.FIXED] != 0.0:
        return min(fp[FP.W_MAX], math.sqrt(max(thrust_n, 0.0) / fp[FP.KT]))
    i, f = _grid_index(thrust_n, fp[FP.INV_LO_N], fp[FP.INV_STEP_N], cmd_table.shape[0] - 1)
    return cmd_table[i] + f * (cmd_table[i + 1] - cmd_table[i])


@step_kernel
def yaw_effectiveness(fp, dq_table, thrust_n):
    """ThrustInverter.yaw_effectiveness: dQ/dT (m) at a per-rotor thrust."""
    if fp[FP.FIXED] != 0.0:
        return fp[FP.KQ_FIXED]
    i, f = _grid_index(thrust_n, fp[FP.INV_LO_N], fp[FP.INV_STEP_N], dq_table.shape[0] - 1)
    return dq_table[i] + f * (dq_table[i + 1] - dq_table[i])


@step_kernel
def quantize(fp, command, rotor):
    """ThrustInverter.quantize: whole microseconds after the rotor's stagger, inside the limits."""
    if fp[FP.FIXED] != 0.0:
        return command
    return float(min(fp[FP.CMD_HI], max(fp[FP.CMD_LO], round(command + fp[FP.STAGGER + rotor]))))


@step_kernel
def compensate(fp, fs, desired, out):
    """ServoCompensator.step: lead tau * d/dt plus half the deadband in the direction of motion."""
    tau, half, dt = fp[FP.CMP_TAU], fp[FP.CMP_HALF], fp[FP.DT]
    if tau == 0.0 and half == 0.0:
        for i in range(4):
            out[i] = desired[i]
        return
    if fs[FS.CMP_HAS_PREV] == 0.0:
        fs[FS.CMP_HAS_PREV] = 1.0
        for i in range(4):
            fs[FS.CMP_PREV + i] = desired[i]
    alpha = fp[FP.CMP_ALPHA]
    for i in range(4):
        raw = (desired[i] - fs[FS.CMP_PREV + i]) / dt
        fs[FS.CMP_RATE + i] += alpha * (raw - fs[FS.CMP_RATE + i])
        r = fs[FS.CMP_RATE + i]
        if r > _REVERSAL_US_PER_S:
            fs[FS.CMP_DIR + i] = 1.0
        elif r < -_REVERSAL_US_PER_S:
            fs[FS.CMP_DIR + i] = -1.0
        lead = max(-_MAX_LEAD_US, min(_MAX_LEAD_US, tau * r))
        out[i] = desired[i] + lead + half * fs[FS.CMP_DIR + i]
    for i in range(4):
        fs[FS.CMP_PREV + i] = desired[i]
