"""The compiled engine's two ends: copy a prepared mission's Python objects (zgtool.sim.simulator
.prepare) into the loop's vectors, and turn the loop's arrays back into a SimOutcome. Every
number is read from the object that uses it in the Python reference, so the engines cannot
disagree about a parameter."""

from __future__ import annotations

import math

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.flight.drift_plan import cone_room_m, drift_room_m, window_edge_mps
from zgtool.flight.inversion import ThrustInverter
from zgtool.io.flightlog import PAYLOAD_ACC, FlightLog
from zgtool.models.servo import lag_gain
from zgtool.modes import MissionMode
from zgtool.sim.kernel import layout as L
from zgtool.sim.kernel.layout import FP, FS, SP, SS
from zgtool.sim.kernel.loop_k import run_steps
from zgtool.sim.outcome import LOG_NAMES, SimOutcome, StatePoint, fault_report

MODES = tuple(MissionMode)
#: Steps per compiled call between progress reports (40 s of flight at 250 Hz).
BLOCK_STEPS = 10_000
_REASONS = {L.REASON_SERVO: "servo fault on rotor {}", L.REASON_THRUST: "thrust fault on rotor {}",
            L.REASON_CRITICAL: "critical volume breached", L.REASON_NOMINAL: "nominal volume breached"}
_FENCE_TEXT = {L.FENCE_CRITICAL: "critical volume breached: motors cut",
               L.FENCE_NOMINAL: "nominal volume breached: abort"}


def _pid_block(fp: np.ndarray, j: int, pid, dt: float) -> None:
    g = pid.gains
    tf = pid._tf
    base = FP.PID + L.PID_PARAMS * j
    fp[base:base + L.PID_PARAMS] = (g.kp, g.ki, g.kd, tf / (tf + dt), pid._lo, pid._hi, g.integrator_limit,
                                    min(1.0, dt / pid.tracking_time_s))
    if pid.derivative_on != "measurement" or pid.anti_windup != "back_calculation":
        raise ZgtoolError("compiled engine: flies only derivative-on-measurement, back-calculation PIDs")


def flight_params(prep) -> np.ndarray:
    """FP vector of the prepared flight computer."""
    fc, v = prep.fc, prep.vehicle
    fp = np.zeros(FP.SIZE)
    model, inv, plan = fc.model, fc.inverter, fc.mission.plan
    af = v.airframe
    fp[[FP.DT, FP.MASS, FP.STAND_RHO, FP.T_MAX, FP.T_MIN]] = (fc.dt, fc.mass, v.thrust_curve.stand_air_density_kg_m3,
                                                              model.thrust_max_n, model.thrust_min_n)
    fp[[FP.FIXED, FP.NEUTRAL, FP.QUANTIZE]] = (model.fixed_pitch, v.servo.neutral_us, fc.quantize_pwm)
    fp[FP.HAS_PAYLOAD] = v.payload_accelerometer is not None
    fp[[FP.MANUAL_S, FP.COUNTDOWN_S, FP.APEX, FP.PARK, FP.PLAN_TAU, FP.MAX_TOTAL_T, FP.BRAKE_AREA]] = (
        plan.manual_s, plan.countdown_s, plan.apex_m, plan.park_altitude_m, plan.servo_tau_s, plan.max_total_thrust_n,
        plan.brake_drag_area_m2)
    fp[[FP.PLANFORM, FP.CD, FP.ARM_X, FP.ARM_Y]] = (af.planform_area_m2, af.drag_coefficient, af.arm_x_m, af.arm_y_m)
    plant = model.plant
    fp[FP.KT] = plant.kt_n_per_radps2
    fp[FP.KQ_FIXED] = plant.kq_nm_per_radps2 / max(plant.kt_n_per_radps2, 1e-12)
    fp[[FP.INV_LO_N, FP.INV_HI_N]] = (inv.lo_n, inv.hi_n)
    if model.fixed_pitch:
        fp[FP.W_MAX] = inv.w_max
        fp[FP.INV_STEP_N] = 1.0
    else:
        fp[[FP.INV_STEP_N, FP.CMD_LO, FP.CMD_HI]] = (inv.step_n, inv.cmd_lo, inv.cmd_hi)
    fp[FP.STAGGER:FP.STAGGER + 4] = ThrustInverter.STAGGER_US
    for axis, cascade in enumerate(fc.attitude.axes):
        _pid_block(fp, 2 * axis, cascade.angle, fc.dt)
        _pid_block(fp, 2 * axis + 1, cascade.rate, fc.dt)
    zg = fc.zero_g
    fp[[FP.ZG_KP, FP.ZG_KI, FP.ZG_KD, FP.ZG_ALPHA, FP.ZG_ENGAGE_TICKS, FP.ZG_BETA]] = (
        zg.g.kp, zg.g.ki, zg.g.kd, zg.alpha, zg.engage_ticks, zg.beta)
    cmp = fc.compensator
    fp[[FP.CMP_TAU, FP.CMP_HALF, FP.CMP_ALPHA]] = (cmp.tau, cmp.half, cmp.alpha)
    fp[[FP.W_CDA, FP.W_ALPHA, FP.W_ALPHA_F]] = (fc.wind.cda, fc.wind.alpha, fc.wind.alpha_force)
    fp[[FP.DRIFT_ROOM, FP.PARK_ROOM, FP.WINDOW_EDGE]] = (
        drift_room_m(v, fc.geofence), cone_room_m(fc.geofence, v.mission.park_altitude_m), window_edge_mps(v))
    est = fc.model_estimator
    fp[FP.E_Q:FP.E_Q + 3] = est.q_diag
    fp[[FP.E_RACC, FP.E_THRUST_SIGMA]] = (est.r_accel, est.thrust_sigma_n)
    _safety_params(fp, fc)
    return fp


def _safety_params(fp: np.ndarray, fc) -> None:
    det = fc.detector
    if det is not None:
        if det.sample_delay != 0:
            raise ZgtoolError("compiled engine: flies only the detector's sample_delay 0")
        fp[[FP.D_ON, FP.D_GAIN, FP.D_HALF, FP.D_THRESHOLD, FP.D_PERSIST]] = (
            1.0, lag_gain(det.dt, det.model.time_constant_s), det.model.half_band_us, det.threshold_us,
            det.persistence_s)
        fp[FP.D_BOUND_ON] = det.tau_tolerance != 0.0 or det.skew_tolerance
        fp[[FP.D_C_SLOW, FP.D_DC, FP.D_C_FAST]] = det.bound_gains(det.dt)
    mon = fc.thrust_monitor
    if mon is not None:
        fp[[FP.M_ON, FP.M_ALPHA, FP.M_IXX, FP.M_IYY, FP.M_IZZ, FP.M_F_THRESHOLD, FP.M_T_THRESHOLD]] = (
            1.0, mon.alpha, *mon.inertia, mon.force_threshold, mon.torque_threshold)
        if (mon.dt, mon.mass, mon.arms) != (fc.dt, fc.mass, (fc.vehicle.airframe.arm_x_m, fc.vehicle.airframe.arm_y_m)):
            raise ZgtoolError("compiled engine: the thrust monitor's constants differ from the flight computer's")
    g = fc.geofence
    fp[[FP.G_RADIUS, FP.G_CEILING, FP.G_FLOOR, FP.G_MARGIN, FP.G_CONE0, FP.G_SLOPE, FP.G_G]] = (
        g.radius_m, g.ceiling_m, g.floor_m, g.margin_m, g.cone_base_radius_m, g.cone_slope, g.g)
    fp[[FP.G_K_CLIMB, FP.G_K_FALL, FP.G_C_HORIZONTAL]] = (g.k_climb, g.k_fall, g.c_horizontal)


def flight_state(prep) -> np.ndarray:
    """FS vector at the start: the flight computer as constructed (nothing has run)."""
    fc = prep.fc
    fs = np.zeros(FS.SIZE)
    fs[FS.MODE] = MODES.index(fc.mission.mode)
    fs[FS.SETTLED] = math.nan
    for i, row in enumerate(fc.model_estimator.P):
        fs[FS.E_P + 3 * i:FS.E_P + 3 * i + 3] = row
    fs[FS.LAST_CMD:FS.LAST_CMD + 4] = fc.last_commands
    fs[[FS.BOOSTING, FS.HOVER_TICKS, FS.COAST_T]] = (fc.boosting, fc.hover_ticks, fc.coast_collective_n)
    fs[[FS.W_SUM, FS.W_SUM + 1, FS.W_AVERAGED]] = (*fc.wind.sum_ne, fc.wind.averaged)
    return fs


def plant_params(prep, config) -> np.ndarray:
    chain, sensors, gusts = prep.chain, prep.sensors, prep.gusts
    sp = np.zeros(SP.SIZE)
    sp[[SP.CTRL_DT, SP.H, SP.SUBSTEPS, SP.LINGER, SP.N_STEPS]] = (prep.ctrl_dt, prep.h, prep.substeps,
                                                                  config.linger_s, prep.n_steps)
    sp[SP.INTEGRATOR] = ("rk4", "bs3").index(config.integrator)
    sp[[SP.INV_TAU, SP.HALF_WIDTH, SP.DELAY_STEPS, SP.RUNAWAY_TARGET]] = (chain.inv_tau, 0.5 * chain.width,
                                                                          chain.delay_steps, chain.hi)
    sp[[SP.AIR_CD, SP.BRAKE_CD]] = (prep.truth.airframe.drag_coefficient,
                                    prep.truth.airframe.air_brake_drag_coefficient)
    sp[[SP.NOISY, SP.ACC_SIGMA, SP.GYRO_SIGMA, SP.GM_A, SP.GM_B]] = (sensors.noisy, sensors.accel_sigma,
                                                                     sensors.gyro_sigma, sensors.a, sensors.b)
    sp[SP.ACC_BIAS:SP.ACC_BIAS + 3] = sensors.accel_bias
    pay = sensors.payload
    if pay is not None:
        sp[[SP.PAY_ON, SP.PAY_SIGMA, SP.PAY_HOLD]] = (1.0, pay.sigma_mps2, pay.hold_s)
        if pay.control_dt_s != prep.ctrl_dt or pay.noisy != sensors.noisy:
            raise ZgtoolError("compiled engine: the payload sensor's period or noise switch differs from the IMU's")
    sp[SP.WIND_MEAN:SP.WIND_MEAN + 3] = gusts.mean
    sp[[SP.GUST_A, SP.GUST_S, SP.GUST_SIGMA]] = (gusts.a, gusts.s, gusts.sigma)
    return sp


def plant_state(prep) -> np.ndarray:
    chain, sensors = prep.chain, prep.sensors
    ss = np.zeros(SS.SIZE)
    ss[SS.X:SS.X + 18] = prep.x
    ss[SS.U:SS.U + 16] = prep.u
    ss[SS.BACKLASH:SS.BACKLASH + 4] = chain.backlash
    ss[SS.CUT] = chain.cut
    ss[SS.EST:SS.EST + 9] = sensors.est
    if sensors.payload is not None:
        ss[SS.PAY_SINCE] = sensors.payload.since_s
        ss[SS.PAY_LAST:SS.PAY_LAST + 3] = sensors.payload.last
    ss[SS.GUST:SS.GUST + 3] = prep.gusts.g
    ss[SS.END_AT] = math.nan
    return ss


def _faults_array(chain) -> np.ndarray:
    return np.array([(f.rotor - 1, L.FAULT_CODES[str(f.kind)], f.t_s) for f in chain.faults],
                    dtype=np.float64).reshape(-1, 3)


def _delay_queue(chain) -> np.ndarray:
    q = np.array(chain.queue, dtype=np.float64).reshape(-1, 4)
    return q if q.shape[0] else np.zeros((1, 4))


class LogBuffer:
    """Memory the compiled loop logs into, reused from mission to mission: a campaign that
    scores each run before flying the next need not have the operating system hand it (and
    zero) fresh pages for every log (measured: 8 % of a dispersed run). The log of the mission
    flown into it is a view of it, so it is overwritten by the next mission flown into it."""

    def __init__(self):
        self._cols = np.empty((L.LOG_COLUMNS, 0))

    def columns(self, n_steps: int) -> np.ndarray:
        """The (LOG_COLUMNS, n_steps) channel-major array of the next mission (a campaign's runs
        all have the same n_steps; it stays one C-contiguous array, the loop's one signature)."""
        if self._cols.shape[1] != n_steps:
            self._cols = np.empty((L.LOG_COLUMNS, n_steps))
        return self._cols


def fly_compiled(prep, config, progress=None, log_buffer: LogBuffer | None = None) -> SimOutcome:
    """Fly the prepared mission in the compiled loop and decode its arrays. With ``log_buffer``
    the loop logs into that buffer's memory (see LogBuffer) instead of a new array."""
    fp, fs, sp, ss = flight_params(prep), flight_state(prep), plant_params(prep, config), plant_state(prep)
    fpv, ftt, _ = prep.fc.model.plant.packed
    pv, tt, qt = prep.model.plant.packed
    inv = prep.fc.inverter
    icmd = np.asarray(getattr(inv, "cmd", (0.0, 0.0)), dtype=np.float64)
    idq = np.asarray(getattr(inv, "dq_dt", (0.0, 0.0)), dtype=np.float64)
    sensors = prep.sensors
    rng = sensors.rng
    rng_pay = sensors.payload.rng if sensors.payload is not None else np.random.default_rng(0)
    cap = L.EVENT_CAPACITY
    ev, fence, faults = np.zeros((cap, 3)), np.zeros((cap, 2)), np.zeros((cap, 2))
    # channel-major: the log's channels are its rows
    cols = np.empty((L.LOG_COLUMNS, prep.n_steps)) if log_buffer is None else log_buffer.columns(prep.n_steps)
    modes = np.empty(prep.n_steps, dtype=np.int8)
    ends = np.zeros((4, L.END_COLUMNS))
    queue, faults_in = _delay_queue(prep.chain), _faults_array(prep.chain)
    while ss[SS.DONE] == 0.0:
        k_stop = min(int(ss[SS.STEP]) + BLOCK_STEPS, prep.n_steps)
        run_steps(fp, fs, fpv, ftt, icmd, idq, sp, ss, pv, tt, qt, queue, faults_in, rng, rng_pay,
                  ev, fence, faults, cols, modes, ends, k_stop)
        if progress is not None:
            progress((int(ss[SS.STEP]) - 1) * prep.ctrl_dt)
    if int(ss[SS.STATUS]) == L.STATUS_ERROR:
        raise ZgtoolError(f"simulate: the compiled loop stopped at t = {(int(ss[SS.STEP])) * prep.ctrl_dt:.3f} s "
                          "(a non-finite mixer command or more events than it keeps)")
    return _outcome(prep, config, fs, ss, ev, fence, faults, cols[:, :int(ss[SS.STEP])], modes[:int(ss[SS.STEP])],
                    ends)


def _events(fs, ev) -> tuple:
    out = [(0.0, MissionMode.MANUAL)]
    for t, code, arg in ev[:int(fs[FS.N_EVENTS])]:
        code = int(code)
        if code < L.EV_ABORT:
            out.append((float(t), MODES[code]))
        else:
            head = "abort" if code < L.EV_TERMINATE else "terminate"
            reason = _REASONS[code - (L.EV_ABORT if code < L.EV_TERMINATE else L.EV_TERMINATE)]
            out.append((float(t), f"{head}: {reason.format(int(arg))}"))
    return tuple(out)


def _point(ends, row) -> StatePoint | None:
    return StatePoint.of(float(ends[row, 1]), ends[row, 2:]) if ends[row, 0] else None


def _outcome(prep, config, fs, ss, ev, fence, faults, cols, modes, ends) -> SimOutcome:
    n = cols.shape[1]
    t = np.arange(n) * prep.ctrl_dt
    # the channels are the loop's own rows (nobody else holds them): handed over, not copied
    channels = {name: cols[i] for i, name in enumerate(LOG_NAMES)}
    if prep.sensors.payload is not None:
        channels.update((name, cols[28 + i]) for i, name in enumerate(PAYLOAD_ACC))
    log = FlightLog(t, channels, np.asarray(MODES, dtype=object)[modes], source="<zgtool simulate>",
                    meta={"format": "simulation"}, copy=False)
    detected = [(int(r), float(tk)) for r, tk in faults[:int(fs[FS.N_FAULTS])]]
    fence_events = tuple((float(tk), _FENCE_TEXT[int(c)]) for tk, c in fence[:int(fs[FS.N_FENCE])])
    status = L.STATUS_NAMES[int(ss[SS.STATUS])] or "timeout"
    last = _point(ends, L.END_LAST)
    return SimOutcome(log, _events(fs, ev), fault_report(config.faults, detected), status, fence_events,
                      _point(ends, L.END_CUT), _point(ends, L.END_APEX), _point(ends, L.END_ENDED) or last)
