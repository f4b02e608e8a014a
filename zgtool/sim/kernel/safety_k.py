"""Compiled mission logic and safety monitors, the same arithmetic as their Python references:
the mission state machine (zgtool.flight.mission), the servo fault detector's onboard model
(zgtool.safety.fault_detector), the rotor thrust monitor (zgtool.safety.thrust_monitor) and the
layered geofence's test (zgtool.safety.geofence)."""

from __future__ import annotations

import math


from zgtool.constants import G0
from zgtool.dynamics.plant import ROTOR_SIGNS, _lookup_k, _LAYOUT
from zgtool.flight import mission
from zgtool.flight.mission import BRAKE_MARGIN_M, BRAKE_RAMP_S, BRAKE_THRUST_FRACTION, SETTLE_TIME_S
from zgtool.jit import step_kernel
from zgtool.models.servo import _lag_step_k, _play_step_k
from zgtool.modes import MissionMode
from zgtool.safety.geofence import critical_and_nominal
from zgtool.safety.thrust_monitor import ThrustMonitor
from zgtool.sim.kernel.layout import EV_ABORT, EV_TERMINATE, FP, FS

MODES = tuple(MissionMode)
MANUAL, COUNTDOWN, ASCENT, MICROGRAVITY, BRAKING, HOLD, ABORT, TERMINATE = range(len(MODES))
_SX = tuple(s[0] for s in ROTOR_SIGNS)
_SY = tuple(s[1] for s in ROTOR_SIGNS)
_P_LO, _P_STEP = _LAYOUT["table_lo_us"], _LAYOUT["table_step_us"]
_MON_PERSIST_S = ThrustMonitor.PERSISTENCE_S


# --- mission logic (MissionLogic) --------------------------------------------------------------

@step_kernel
def enter(fs, ev, t, mode, code, arg):
    """MissionLogic._enter, and the event it appends (code: the mode, or an abort/terminate)."""
    fs[FS.MODE] = mode
    fs[FS.ENTERED] = t
    fs[FS.SETTLED] = math.nan
    n = int(fs[FS.N_EVENTS])
    if n < ev.shape[0]:
        ev[n, 0], ev[n, 1], ev[n, 2] = t, code, arg
    fs[FS.N_EVENTS] = n + 1


@step_kernel
def abort(fs, ev, t, reason, arg):
    m = int(fs[FS.MODE])
    if m == COUNTDOWN or m == ASCENT or m == MICROGRAVITY or m == BRAKING or m == HOLD:
        enter(fs, ev, t, ABORT, EV_ABORT + reason, arg)
        fs[FS.ABORTED] = 1.0


@step_kernel
def terminate(fs, ev, t, reason):
    if int(fs[FS.MODE]) != TERMINATE:
        enter(fs, ev, t, TERMINATE, EV_TERMINATE + reason, -1.0)


#: The mission's closed forms, compiled from their Python source (one source for both engines).
stopping_distance = step_kernel(mission.stopping_distance)
_apex_prediction = step_kernel(mission.apex_prediction)


@step_kernel
def _must_brake(fp, alt, climb, density):
    ratio = density / fp[FP.STAND_RHO]
    decel = BRAKE_THRUST_FRACTION * fp[FP.MAX_TOTAL_T] * ratio / fp[FP.MASS] - G0
    k = 0.5 * density * fp[FP.BRAKE_AREA] / fp[FP.MASS]
    dist = stopping_distance(-climb, decel, k) + (-climb) * (fp[FP.PLAN_TAU] + 0.5 * BRAKE_RAMP_S) + BRAKE_MARGIN_M
    return alt - dist <= fp[FP.PARK]


@step_kernel
def _settle(fp, fs, ev, t, alt, climb):
    near = abs(alt - fp[FP.PARK]) < 0.5 and abs(climb) < 0.3
    if not near:
        fs[FS.SETTLED] = math.nan
        return
    if math.isnan(fs[FS.SETTLED]):
        fs[FS.SETTLED] = t
    elif t - fs[FS.SETTLED] >= SETTLE_TIME_S:
        fs[FS.COMPLETED] = 1.0
        enter(fs, ev, t, MANUAL, MANUAL, -1.0)


@step_kernel
def mission_step(fp, fs, ev, t, alt, climb, coast_gain, density):
    """MissionLogic.step: the transitions computed from the model; returns the mode."""
    m = int(fs[FS.MODE])
    if m == MANUAL and fs[FS.COMPLETED] == 0.0 and t - fs[FS.ENTERED] >= fp[FP.MANUAL_S]:
        enter(fs, ev, t, COUNTDOWN, COUNTDOWN, -1.0)
    elif m == COUNTDOWN and t - fs[FS.ENTERED] >= fp[FP.COUNTDOWN_S]:
        enter(fs, ev, t, ASCENT, ASCENT, -1.0)
    elif m == ASCENT and _apex_prediction(alt, climb, coast_gain) >= fp[FP.APEX]:
        enter(fs, ev, t, MICROGRAVITY, MICROGRAVITY, -1.0)
    elif m == MICROGRAVITY and climb < 0.0 and _must_brake(fp, alt, climb, density):
        enter(fs, ev, t, BRAKING, BRAKING, -1.0)
    elif m == BRAKING and climb >= -0.3:
        enter(fs, ev, t, HOLD, HOLD, -1.0)
    elif m == HOLD or m == ABORT:
        _settle(fp, fs, ev, t, alt, climb)
    return int(fs[FS.MODE])


# --- servo fault detector (ServoFaultDetector, sample_delay 0) --------------------------------

@step_kernel
def detector_step(fp, fs, cmd, pos, flags):
    """ServoFaultDetector.step: advance the onboard servo model with the commands that drove the
    servos over the period, compare with the measured positions; flags the latched rotors."""
    half, gain, dt = fp[FP.D_HALF], fp[FP.D_GAIN], fp[FP.DT]
    fs[FS.D_K] += 1.0
    if fs[FS.D_STARTED] == 0.0:
        fs[FS.D_STARTED] = 1.0
        for i in range(4):
            fs[FS.D_POS + i] = pos[i]
            fs[FS.D_PLAY + i] = _play_step_k(cmd[i], pos[i], half)
            flags[i] = fs[FS.D_DETECTED + i]
        return
    for i in range(4):
        b0 = fs[FS.D_PLAY + i]
        b = _play_step_k(cmd[i], b0, half)
        fs[FS.D_PLAY + i] = b
        y = fs[FS.D_POS + i]
        fs[FS.D_POS + i] = _lag_step_k(y, b, gain)
        if fp[FP.D_BOUND_ON] != 0.0:   # ServoFaultDetector._step_model: the mis-model bound R
            fs[FS.D_BOUND + i] = ((1.0 - fp[FP.D_C_SLOW]) * fs[FS.D_BOUND + i] + fp[FP.D_DC] * abs(b - y)
                                  + fp[FP.D_C_FAST] * abs(b - b0))
    for i in range(4):
        if fs[FS.D_DETECTED + i] != 0.0:
            continue
        r = abs(fs[FS.D_POS + i] - pos[i])
        if r > fp[FP.D_THRESHOLD] + fs[FS.D_BOUND + i]:
            fs[FS.D_RUN + i] += dt
            if fs[FS.D_RUN + i] >= fp[FP.D_PERSIST] - 1e-9 * dt:
                fs[FS.D_DETECTED + i] = 1.0
        else:
            fs[FS.D_RUN + i] = 0.0
    for i in range(4):
        flags[i] = fs[FS.D_DETECTED + i]


# --- rotor thrust monitor (ThrustMonitor) -------------------------------------------------------

@step_kernel
def thrust_monitor_step(fp, fs, fpv, ftt, ratio, servo_pos, accel_z, gyro, drag_z_n):
    """ThrustMonitor.step: the rotor (1-4) once a thrust fault is flagged, else 0."""
    if fs[FS.M_HAS_PREV] == 0.0:
        fs[FS.M_HAS_PREV] = 1.0
        for k in range(3):
            fs[FS.M_PREV_GYRO + k] = gyro[k]
        return 0
    total = mx_pred = my_pred = 0.0
    ax, ay = fp[FP.ARM_X], fp[FP.ARM_Y]
    for i in range(4):
        thrust = _lookup_k(ftt, fpv[_P_LO], fpv[_P_STEP], servo_pos[i]) * ratio
        total += thrust
        mx_pred += -_SY[i] * ay * thrust
        my_pred += _SX[i] * ax * thrust
    fz_pred = drag_z_n - total
    dt = fp[FP.DT]
    ix, iy, iz = fp[FP.M_IXX], fp[FP.M_IYY], fp[FP.M_IZZ]
    p, q, r = gyro[0], gyro[1], gyro[2]
    mx = ix * (p - fs[FS.M_PREV_GYRO]) / dt - (iy - iz) * q * r
    my = iy * (q - fs[FS.M_PREV_GYRO + 1]) / dt - (iz - ix) * r * p
    for k in range(3):
        fs[FS.M_PREV_GYRO + k] = gyro[k]
    raw = (mx - mx_pred, my - my_pred, fp[FP.MASS] * accel_z - fz_pred)
    alpha = fp[FP.M_ALPHA]
    for k in range(3):
        fs[FS.M_RES + k] += alpha * (raw[k] - fs[FS.M_RES + k])
    dmx, dmy, dfz = fs[FS.M_RES], fs[FS.M_RES + 1], fs[FS.M_RES + 2]
    if math.copysign(1.0, total) * dfz < fp[FP.M_F_THRESHOLD] or math.hypot(dmx, dmy) < fp[FP.M_T_THRESHOLD]:
        fs[FS.M_EXCEED] = 0.0
        return 0
    fs[FS.M_EXCEED] += dt
    if fs[FS.M_FLAGGED] != 0.0 or fs[FS.M_EXCEED] < _MON_PERSIST_S:
        return 0
    fs[FS.M_FLAGGED] = 1.0
    best, best_i = -math.inf, 0
    for i in range(4):
        thrust = _lookup_k(ftt, fpv[_P_LO], fpv[_P_STEP], servo_pos[i]) * ratio
        score = math.copysign(1.0, thrust) * (_SY[i] * dmx - _SX[i] * dmy)
        if score > best:
            best, best_i = score, i
    return best_i + 1


# --- layered geofence (Geofence.check) ----------------------------------------------------------

@step_kernel
def geofence_check(fp, pos, vel, wind_n, wind_e):
    """Geofence.check in a wind (N, E): (inside the critical volume, inside the nominal volume), by
    the fence's own compiled ``critical_and_nominal`` (classify's two booleans)."""
    fence = (fp[FP.G_RADIUS], fp[FP.G_CEILING], fp[FP.G_FLOOR], fp[FP.G_MARGIN], fp[FP.G_CONE0], fp[FP.G_SLOPE],
             fp[FP.G_G], fp[FP.G_K_CLIMB], fp[FP.G_K_FALL], fp[FP.G_C_HORIZONTAL])
    return critical_and_nominal(fence, pos[0], pos[1], pos[2], vel[0], vel[1], vel[2], wind_n, wind_e)
