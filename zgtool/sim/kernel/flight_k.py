"""The compiled flight computer step: zgtool.flight.flight_computer.FlightComputer.step with the
same arithmetic in the same order (that class is the readable reference; the tests fly whole
missions through both). Measurements come in the ``meas`` vector (``M_*`` slots below); the
commands go out in ``cmd``; mission, geofence and fault events into their arrays."""

from __future__ import annotations

import math


from zgtool.constants import G0
from zgtool.dynamics import quaternion
from zgtool.dynamics.plant import _LAYOUT, _lookup_k, _rotation_k, air_density_k
from zgtool.flight import drift_plan, estimator, mission
from zgtool.flight.estimator import TURBULENCE_CORRELATION_S, TURBULENCE_SIGMA_MPS
from zgtool.flight.drift_plan import BRAKE_RESPONSE_S, HOVER_UPWIND_SHARE
from zgtool.flight.flight_computer import (ESTIMATOR_CLEAR_M,
                                           GROUND_IDLE_FRACTION, HOVER_ALTITUDE_M, HOVER_WIND_S,
                                           MIN_YAW_EFFECTIVENESS_M, WIND_SETTLE_S)
from zgtool.jit import step_kernel
from zgtool.sim.kernel.control_k import (altitude_hold, attitude_step, coast_tilt, compensate, drift_acceleration,
                                         inverse_position, lateral_acceleration, mix, quantize, tilt_for_acceleration, yaw_effectiveness,
                                         zero_g_reset, zero_g_step)
from zgtool.sim.kernel.estimate_k import bias_observe, feedforward_n, model_update, wind_update
from zgtool.sim.kernel.layout import FENCE_CRITICAL, FENCE_NOMINAL, FP, FS, REASON_CRITICAL, REASON_NOMINAL, \
    REASON_SERVO, REASON_THRUST
from zgtool.sim.kernel.safety_k import (ABORT, ASCENT, BRAKING, COUNTDOWN, HOLD, MANUAL, MICROGRAVITY, TERMINATE,
                                        abort, detector_step, enter, geofence_check, mission_step, terminate,
                                        thrust_monitor_step)

#: Slots of the measurement vector: gyro, accelerometer, attitude quaternion, position and
#: velocity (NED), servo read-back, payload accelerometer (zeros without one).
M_GYRO, M_ACC, M_Q, M_POS, M_VEL, M_SERVO, M_PAY, M_SIZE = 0, 3, 6, 10, 13, 16, 20, 23
#: Work floats of one flight computer step (corrected readings, flags, rotation, torques,
#: thrusts, positions), passed in so the compiled loop allocates nothing per step.
FC_WORK = M_SIZE + 4 + 9 + 3 + 4 + 4
_P_LO, _P_STEP, _P_KT = _LAYOUT["table_lo_us"], _LAYOUT["table_step_us"], _LAYOUT["kt_n_per_radps2"]
COAST_GAIN_POINTS = 24
#: The drift's time to the window's end, compiled from its Python source (one source for both engines).
time_to_window_end_s = step_kernel(drift_plan.time_to_window_end_s)
cone_room_at_m = step_kernel(drift_plan.cone_room_at_m)
drift_fraction = step_kernel(estimator.drift_fraction)
brake_ramp = step_kernel(mission.brake_ramp)
mean_wind_sigma = step_kernel(estimator.mean_wind_sigma)
body_z_ned = step_kernel(quaternion.body_z_ned)


@step_kernel
def _wind_settled(fp, fs):
    """FlightComputer._wind_settled: has the wind estimate filtered WIND_SETTLE_S?"""
    return fs[FS.W_SAMPLES] * fp[FP.DT] >= WIND_SETTLE_S


@step_kernel
def _fence_wind(fp, fs):
    """FlightComputer._fence_wind: the wind estimate once it has filtered WIND_SETTLE_S."""
    if _wind_settled(fp, fs):
        return fs[FS.W_N], fs[FS.W_E]
    return 0.0, 0.0


@step_kernel
def _air_velocity(fp, fs, m):
    """FlightComputer._air_velocity: measured velocity less the wind estimate (NED)."""
    wn, we = _fence_wind(fp, fs)
    return m[M_VEL] - wn, m[M_VEL + 1] - we, m[M_VEL + 2]


@step_kernel
def _body_z_speed(fp, fs, m):
    zn, ze, zd = body_z_ned(m[M_Q], m[M_Q + 1], m[M_Q + 2], m[M_Q + 3])
    un, ue, ud = _air_velocity(fp, fs, m)
    return zn * un + ze * ue + zd * ud


@step_kernel
def _coast_drag_n(fp, fs, m, density):
    wb = _body_z_speed(fp, fs, m)
    return -0.5 * density * fp[FP.PLANFORM] * fp[FP.CD] * wb * abs(wb)


@step_kernel
def _static_thrust(fp, fpv, ftt, s):
    if fp[FP.FIXED] != 0.0:
        return fpv[_P_KT] * s * s
    return _lookup_k(ftt, fpv[_P_LO], fpv[_P_STEP], s)


@step_kernel
def _coast_speed_gain(fp, fs, fpv, ftt, icmd, m, density, ratio):
    """FlightComputer._coast_speed_gain: speed the decaying excess thrust still adds (m/s)."""
    t_coast = feedforward_n(fs, _coast_drag_n(fp, fs, m, density))
    s0 = (m[M_SERVO] + m[M_SERVO + 1] + m[M_SERVO + 2] + m[M_SERVO + 3]) / 4.0
    s_end = inverse_position(fp, icmd, t_coast / 4.0 / ratio)
    tau = fp[FP.PLAN_TAU]
    h = 4.0 * tau / COAST_GAIN_POINTS
    gain = 0.0
    for k in range(COAST_GAIN_POINTS):
        s = s_end + (s0 - s_end) * math.exp(-(k + 0.5) * h / tau)
        gain += (4.0 * _static_thrust(fp, fpv, ftt, s) * ratio - t_coast) / fp[FP.MASS] * h
    return gain


@step_kernel
def _hover_mean_wind(fs):
    """WindEstimator.mean_ne: the hover's mean reading (N, E), the low-passed one without any."""
    n = fs[FS.W_AVERAGED]
    if n == 0.0:
        return fs[FS.W_N], fs[FS.W_E]
    return fs[FS.W_SUM] / n, fs[FS.W_SUM + 1] / n


@step_kernel
def _drift_share(fp, fs):
    """FlightComputer._drift_share: drift fraction, the hover's mean wind (N, E) and its speed."""
    wn, we = _hover_mean_wind(fs)
    speed = math.hypot(wn, we)
    spread = mean_wind_sigma(TURBULENCE_SIGMA_MPS, TURBULENCE_CORRELATION_S, fs[FS.W_AVERAGED] * fp[FP.DT])
    fraction = drift_fraction(speed, spread) if _wind_settled(fp, fs) else 0.0
    return fraction, wn, we, speed


@step_kernel
def _hover_base_ne(fp, fs):
    """FlightComputer._hover_base_ne: the hover's hold point (N, E), upwind by HOVER_UPWIND_SHARE of
    the drift's share of the cone's room at the hover altitude (cone_room_m)."""
    fraction, wn, we, speed = _drift_share(fp, fs)
    if fraction <= 0.0:
        return 0.0, 0.0
    back = cone_room_at_m(fp[FP.G_CONE0], fp[FP.G_SLOPE], HOVER_ALTITUDE_M) * HOVER_UPWIND_SHARE * fraction / speed
    return -wn * back, -we * back


@step_kernel
def _drift_velocity(fp, fs, m, alt, climb, density):
    """FlightComputer._drift_velocity: the boost's drift target (N, E), m/s."""
    fraction, wn, we, speed = _drift_share(fp, fs)
    if fraction <= 0.0:
        return 0.0, 0.0
    t_s = time_to_window_end_s(alt, climb, fp[FP.APEX], fp[FP.WINDOW_EDGE], fp[FP.MAX_TOTAL_T] / fp[FP.MASS] - G0)
    downwind_m = (m[M_POS] * wn + m[M_POS + 1] * we) / speed
    cap = max(fp[FP.DRIFT_ROOM] - downwind_m, 0.0) / t_s
    scale = min(cap, fraction * speed) / speed
    return wn * scale, we * scale


@step_kernel
def _drift_leaves_cone(fp, m, alt, climb):
    """FlightComputer._drift_leaves_cone: would the drift leave the cone (ahead, or past the window)?"""
    t_r = BRAKE_RESPONSE_S
    ahead = alt + climb * t_r - 0.5 * G0 * t_r * t_r
    room = cone_room_at_m(fp[FP.G_CONE0], fp[FP.G_SLOPE], ahead)
    if math.hypot(m[M_POS] + m[M_VEL] * t_r, m[M_POS + 1] + m[M_VEL + 1] * t_r) > room:
        return True
    if climb >= -fp[FP.WINDOW_EDGE]:
        return False
    t_s = (math.sqrt(climb * climb + 2.0 * G0 * max(alt - fp[FP.PARK], 0.0)) + climb) / G0
    return math.hypot(m[M_POS] + m[M_VEL] * t_s, m[M_POS + 1] + m[M_VEL + 1] * t_s) > fp[FP.PARK_ROOM]


@step_kernel
def _zero_g_accel_z(fp, m):
    return m[M_PAY + 2] if fp[FP.HAS_PAYLOAD] != 0.0 else m[M_ACC + 2]


@step_kernel
def _append(fs, counter, rows, a, b):
    """Row (a, b) onto an event array whose fill count is fs[counter] (counted past its end, so
    the loop can stop with an error rather than lose an event)."""
    n = int(fs[counter])
    if n < rows.shape[0]:
        rows[n, 0], rows[n, 1] = a, b
    fs[counter] = n + 1


@step_kernel
def _monitor(fp, fs, fpv, ftt, t, m, alt, density, ratio, ev, fence, faults, flags):
    """FlightComputer._monitor: servo detector, thrust monitor, geofence."""
    if int(fs[FS.MODE]) == TERMINATE:
        return
    if fp[FP.D_ON] != 0.0:
        detector_step(fp, fs, fs[FS.LAST_CMD:FS.LAST_CMD + 4], m[M_SERVO:M_SERVO + 4], flags)
        for i in range(4):
            if flags[i] != 0.0 and fs[FS.FC_FLAG + i] == 0.0:
                _append(fs, FS.N_FAULTS, faults, i + 1, t)
                abort(fs, ev, t, REASON_SERVO, i + 1.0)
        for i in range(4):
            fs[FS.FC_FLAG + i] = flags[i]
    mode = int(fs[FS.MODE])
    if fp[FP.M_ON] != 0.0 and fs[FS.N_FAULTS] == 0.0 and (mode == ASCENT or mode == MICROGRAVITY or mode == BRAKING
                                                          or mode == HOLD or mode == ABORT) and alt > ESTIMATOR_CLEAR_M:
        rotor = thrust_monitor_step(fp, fs, fpv, ftt, ratio, m[M_SERVO:M_SERVO + 4], m[M_ACC + 2],
                                    m[M_GYRO:M_GYRO + 3], _coast_drag_n(fp, fs, m, density))
        if rotor != 0:
            _append(fs, FS.N_FAULTS, faults, rotor, t)
            abort(fs, ev, t, REASON_THRUST, float(rotor))
    wn, we = _fence_wind(fp, fs)
    critical, nominal = geofence_check(fp, m[M_POS:M_POS + 3], m[M_VEL:M_VEL + 3], wn, we)
    mode = int(fs[FS.MODE])
    if not critical:
        _append(fs, FS.N_FENCE, fence, t, FENCE_CRITICAL)
        terminate(fs, ev, t, REASON_CRITICAL)
    elif not nominal and (mode == ASCENT or mode == MICROGRAVITY or mode == BRAKING):
        _append(fs, FS.N_FENCE, fence, t, FENCE_NOMINAL)
        abort(fs, ev, t, REASON_NOMINAL, -1.0)


@step_kernel
def _corrected(fp, fs, meas, m):
    """The readings the flight computer uses, into m: the ground-calibrated accelerometer biases
    removed (the payload sensor's on z only, as GroundBiasEstimator and FlightComputer.step do)."""
    for i in range(M_SIZE):
        m[i] = meas[i]
    n = fs[FS.BIAS_N]
    if n != 0.0:
        for i in range(3):
            m[M_ACC + i] = meas[M_ACC + i] - fs[FS.BIAS_SUM + i] / n
    n = fs[FS.PBIAS_N]
    if fp[FP.HAS_PAYLOAD] != 0.0 and n != 0.0:
        m[M_PAY + 2] = meas[M_PAY + 2] - fs[FS.PBIAS_SUM + 2] / n


@step_kernel
def _euler(m):
    qw, qx, qy, qz = m[M_Q], m[M_Q + 1], m[M_Q + 2], m[M_Q + 3]
    roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    s = 2 * (qw * qy - qz * qx)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return roll, pitch, yaw


@step_kernel
def fc_step(fp, fs, fpv, ftt, icmd, idq, t, meas, ev, fence, faults, cmd, work):
    """FlightComputer.step; returns (mode, cut, air_brake, mixer level); commands into cmd.
    ``work``: FC_WORK floats of scratch."""
    m, flags, r = work[0:M_SIZE], work[M_SIZE:M_SIZE + 4], work[M_SIZE + 4:M_SIZE + 13]
    torque, rest = work[M_SIZE + 13:M_SIZE + 16], work[M_SIZE + 16:FC_WORK]
    if int(fs[FS.MODE]) == COUNTDOWN:
        bias_observe(fs, FS.BIAS_N, FS.BIAS_SUM, meas[M_ACC:M_ACC + 3], meas[M_Q:M_Q + 4])
        if fp[FP.HAS_PAYLOAD] != 0.0:
            bias_observe(fs, FS.PBIAS_N, FS.PBIAS_SUM, meas[M_PAY:M_PAY + 3], meas[M_Q:M_Q + 4])
    _corrected(fp, fs, meas, m)
    rpy = _euler(m)
    alt, climb = -m[M_POS + 2], -m[M_VEL + 2]
    density = air_density_k(alt)
    ratio = density / fp[FP.STAND_RHO]
    _monitor(fp, fs, fpv, ftt, t, m, alt, density, ratio, ev, fence, faults, flags)
    mode = int(fs[FS.MODE])
    hovering = mode == ASCENT and fs[FS.BOOSTING] == 0.0 and alt > ESTIMATOR_CLEAR_M
    if (hovering or mode == MICROGRAVITY) and fp[FP.HAS_PAYLOAD] != 0.0:   # the hover and the coast
        _rotation_k(m[M_Q], m[M_Q + 1], m[M_Q + 2], m[M_Q + 3], r)
        wind_update(fp, fs, m[M_PAY], m[M_PAY + 1], r, m[M_VEL:M_VEL + 3], density, hovering)
    if hovering:
        fs[FS.HOVER_TICKS] += 1.0   # FlightComputer._hover_tick
        if fs[FS.HOVER_TICKS] * fp[FP.DT] >= HOVER_WIND_S:
            fs[FS.BOOSTING] = 1.0
            fs[FS.ALT_INT] = 0.0
    boost = mode == ASCENT and fs[FS.BOOSTING] != 0.0
    learns = boost or (mode == MICROGRAVITY and (fp[FP.ZG_BETA] == 0.0 or fp[FP.D_ON] == 0.0))
    if learns and alt > ESTIMATOR_CLEAR_M:   # FlightComputer._learns_model
        thrust = 0.0
        for i in range(4):
            thrust += _static_thrust(fp, fpv, ftt, m[M_SERVO + i])
        model_update(fp, fs, _zero_g_accel_z(fp, m), _coast_drag_n(fp, fs, m, density), ratio * thrust)
    gain = _coast_speed_gain(fp, fs, fpv, ftt, icmd, m, density, ratio) if boost else 0.0
    if mode == MICROGRAVITY and _drift_leaves_cone(fp, m, alt, climb):
        enter(fs, ev, t, BRAKING, BRAKING, -1.0)   # MissionLogic.brake
    mode = mission_step(fp, fs, ev, t, alt, climb, gain, density)
    if mode == TERMINATE:
        for i in range(4):
            cmd[i] = fs[FS.LAST_CMD + i] = fp[FP.NEUTRAL]
        return mode, True, False, 0
    if mode == MICROGRAVITY and fs[FS.ENTERED] == t:
        zero_g_reset(fs, _zero_g_accel_z(fp, m))
    collective, sp_roll, sp_pitch = _collective(fp, fs, fpv, ftt, mode, m, rpy, alt, climb, density, ratio, t)
    if mode == MICROGRAVITY:
        fs[FS.COAST_T] = collective
    attitude_step(fp, fs, sp_roll, sp_pitch, 0.0, rpy, m[M_GYRO:M_GYRO + 3], torque)
    level = _allocate(fp, fs, icmd, idq, collective, torque, ratio, mode, cmd, rest)
    return mode, False, mode == BRAKING, level


@step_kernel
def _collective(fp, fs, fpv, ftt, mode, m, rpy, alt, climb, density, ratio, t):
    """FlightComputer._collective: total thrust (N, up) and roll, pitch setpoints (rad)."""
    mass = fp[FP.MASS]
    weight = mass * G0
    t_full = 4.0 * fp[FP.T_MAX] * ratio
    up_f = max(-m[M_ACC + 2], 0.0)
    if (mode == MANUAL or mode == COUNTDOWN) and fs[FS.COMPLETED] == 0.0:
        return GROUND_IDLE_FRACTION * weight, 0.0, 0.0
    if mode == MICROGRAVITY:
        accel_z = _zero_g_accel_z(fp, m) - fs[FS.E_X + 2]
        ff = feedforward_n(fs, _coast_drag_n(fp, fs, m, density))
        thrust = 0.0
        if fp[FP.D_ON] != 0.0:   # FlightComputer._thrust_now_n: the detector's servo model
            for i in range(4):
                thrust += _static_thrust(fp, fpv, ftt, fs[FS.D_POS + i])
        collective = zero_g_step(fp, fs, accel_z, ff, ratio * thrust, fp[FP.D_ON] != 0.0)
        if fs[FS.ZG_ENGAGED] == 0.0:   # level until the loop engages
            return collective, 0.0, 0.0
        un, ue, ud = _air_velocity(fp, fs, m)
        roll, pitch = coast_tilt(un, ue, ud, rpy[2])
        return collective, roll, pitch
    boost = mode == ASCENT and fs[FS.BOOSTING] != 0.0
    vn, ve = _drift_velocity(fp, fs, m, alt, climb, density) if boost else (0.0, 0.0)
    if vn != 0.0 or ve != 0.0:
        zn, ze, _ = body_z_ned(m[M_Q], m[M_Q + 1], m[M_Q + 2], m[M_Q + 3])
        an, ae = drift_acceleration((m[M_VEL], m[M_VEL + 1]), (vn, ve), (fs[FS.W_N], fs[FS.W_E]),
                                    0.5 * density * fp[FP.W_CDA] / mass, (-zn * up_f, -ze * up_f))
    else:
        bn, be = _hover_base_ne(fp, fs) if mode == ASCENT else (0.0, 0.0)
        an, ae = lateral_acceleration((bn, be), (m[M_POS], m[M_POS + 1]), (m[M_VEL], m[M_VEL + 1]))
    if boost or mode == BRAKING:
        roll, pitch = tilt_for_acceleration(an, ae, rpy[2], up_f)
        thrust = t_full
        if mode == BRAKING:   # from the coast's thrust, on a smoothstep (mission.brake_ramp)
            c0 = fs[FS.COAST_T]
            thrust = c0 + (t_full - c0) * brake_ramp(t - fs[FS.ENTERED])
        return thrust, roll, pitch
    acc_up = altitude_hold(fp, fs, HOVER_ALTITUDE_M if mode == ASCENT else fp[FP.PARK], alt, climb)
    tilt = math.cos(rpy[0]) * math.cos(rpy[1])
    roll, pitch = tilt_for_acceleration(an, ae, rpy[2], G0 + acc_up)
    return mass * (G0 + acc_up) / max(tilt, 0.7), roll, pitch


@step_kernel
def _allocate(fp, fs, icmd, idq, collective, torque, ratio, mode, cmd, work):
    """FlightComputer._allocate with rotor_positions: mixer, inversion, compensator, rounding."""
    per_rotor_n = collective / 4.0
    kq = yaw_effectiveness(fp, idq, per_rotor_n / ratio)
    yaw = torque[2] / (4.0 * kq) if abs(kq) > MIN_YAW_EFFECTIVENESS_M and mode != MICROGRAVITY else 0.0
    u_lo, u_hi = fp[FP.T_MIN] * ratio, fp[FP.T_MAX] * ratio
    if mode != MICROGRAVITY and per_rotor_n > 0.0:
        u_lo = max(u_lo, 0.0)
    thrusts, positions = work[0:4], work[4:8]
    level = mix(torque[0] / (4.0 * fp[FP.ARM_Y]), torque[1] / (4.0 * fp[FP.ARM_X]), yaw, per_rotor_n, u_lo, u_hi,
                thrusts)
    if level < 0:
        return level
    for i in range(4):
        positions[i] = inverse_position(fp, icmd, thrusts[i] / ratio)
    compensate(fp, fs, positions, cmd)
    for i in range(4):
        if fp[FP.QUANTIZE] != 0.0:
            cmd[i] = quantize(fp, cmd[i], i)
        elif fp[FP.FIXED] == 0.0:
            cmd[i] = min(fp[FP.CMD_HI], max(fp[FP.CMD_LO], cmd[i]))
        fs[FS.LAST_CMD + i] = cmd[i]
    return level
