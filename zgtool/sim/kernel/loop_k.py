"""The compiled closed loop: one numba function advances a mission step by step, the plant
inlined (zgtool.dynamics.plant's kernels), the flight computer (``flight_k``), the sensors,
the servo chain and the gusts, logging into preallocated arrays. It is
zgtool.sim.simulator.simulate_mission_python step for step, draw for draw: the sensors draw
from the same numpy Generators in the same order (numba's Generator support gives NumPy's
streams), so a seed flies the same mission in both (tested over whole missions).

The loop runs a block of steps and returns, so the caller can report progress and resume:
every state it needs lives in the ``ss``/``fs`` vectors and the arrays passed in.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from zgtool.dynamics.plant import (_LAYOUT, N_STATE, STEP_WORK_ROWS, _forces_k, air_density_k, bs3_steps_into,
                                   rk4_steps_into)
from zgtool.sim.kernel.flight_k import FC_WORK, M_ACC, M_GYRO, M_PAY, M_POS, M_Q, M_SERVO, M_SIZE, M_VEL, fc_step
from zgtool.sim.kernel.layout import (END_APEX, END_CUT, END_ENDED, END_LAST, FAULT_CODES, FS, SP, SS,
                                      STATUS_ABORTED, STATUS_COMPLETED, STATUS_ERROR, STATUS_TERMINATED)
from zgtool.sim.kernel.safety_k import MANUAL, TERMINATE
from zgtool.sim.sensors import ATTITUDE_SIGMA_RAD, POSITION_SIGMA_M, VELOCITY_SIGMA_MPS
from zgtool.dynamics.model import SERVO_READBACK_SIGMA_US
from zgtool.jit import step_kernel

_P_MASS = _LAYOUT["mass_kg"]
_STUCK, _RUNAWAY, _SLOW, _LOSS = (FAULT_CODES[k] for k in ("stuck", "runaway", "slow", "loss"))


@step_kernel
def _specific_force(x, u, pv, tt, qt, density, sf, work):
    fm = work[6]
    _forces_k(x, u, pv, tt, qt, density, work[5], fm, work[7], work[8])
    for i in range(3):
        sf[i] = fm[i] / pv[_P_MASS]


@step_kernel
def _normalize(qw, qx, qy, qz):
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return qw / n, qx / n, qy / n, qz / n


@step_kernel
def _measure(sp, ss, x, sf, rng, rng_pay, meas, noise):
    """SensorModel.measure and PayloadSensor.read into meas (flight_k's M_* slots)."""
    noisy = sp[SP.NOISY] != 0.0
    for j in range(19):
        noise[j] = rng.standard_normal() if noisy else 0.0
    a, b = sp[SP.GM_A], sp[SP.GM_B]
    for i in range(9):
        ss[SS.EST + i] = a * ss[SS.EST + i] + b * noise[6 + i]
        noise[6 + i] = ss[SS.EST + i]
    for i in range(3):
        meas[M_ACC + i] = sf[i] + sp[SP.ACC_BIAS + i] + sp[SP.ACC_SIGMA] * noise[i]
        meas[M_GYRO + i] = x[10 + i] + sp[SP.GYRO_SIGMA] * noise[3 + i]
    half = 0.5 * ATTITUDE_SIGMA_RAD
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    ex, ey, ez = half * noise[6], half * noise[7], half * noise[8]
    q = _normalize(qw - qx * ex - qy * ey - qz * ez, qx + qw * ex + qy * ez - qz * ey,
                   qy + qw * ey + qz * ex - qx * ez, qz + qw * ez + qx * ey - qy * ex)
    for i in range(4):
        meas[M_Q + i] = q[i]
    for i in range(3):
        meas[M_POS + i] = x[i] + POSITION_SIGMA_M * noise[9 + i]
    vel = _ned_velocity(x)
    for i in range(3):
        meas[M_VEL + i] = vel[i] + VELOCITY_SIGMA_MPS * noise[12 + i]
    for i in range(4):
        meas[M_SERVO + i] = x[13 + i] + SERVO_READBACK_SIGMA_US * noise[15 + i]
    if sp[SP.PAY_ON] != 0.0:
        ss[SS.PAY_SINCE] += sp[SP.CTRL_DT]
        if ss[SS.PAY_SINCE] + 1e-12 >= sp[SP.PAY_HOLD]:
            ss[SS.PAY_SINCE] = 0.0
            for i in range(3):
                n = rng_pay.standard_normal() * sp[SP.PAY_SIGMA] if noisy else 0.0
                ss[SS.PAY_LAST + i] = sf[i] + n
        for i in range(3):
            meas[M_PAY + i] = ss[SS.PAY_LAST + i]


@step_kernel
def _ned_velocity(x):
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    r0, r1, r2 = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)
    r3, r4, r5 = 2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)
    r6, r7, r8 = 2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)
    u, v, w = x[3], x[4], x[5]
    return r0 * u + r1 * v + r2 * w, r3 * u + r4 * v + r5 * w, r6 * u + r7 * v + r8 * w


@step_kernel
def _servo_inputs(sp, ss, queue, faults_in, t, cmd, u, c):
    """ServoChain.inputs into u[0:12]: lag targets after the delay and the play, 1/tau, scales
    (``c``: four floats of scratch)."""
    delay = int(sp[SP.DELAY_STEPS])
    if delay:
        head = int(ss[SS.QUEUE_HEAD])
        for i in range(4):
            c[i] = queue[head, i]
            queue[head, i] = cmd[i]
        ss[SS.QUEUE_HEAD] = (head + 1) % delay
    else:
        for i in range(4):
            c[i] = cmd[i]
    half = sp[SP.HALF_WIDTH]
    for i in range(4):
        b = ss[SS.BACKLASH + i]
        lo, hi = c[i] - half, c[i] + half
        b = lo if b < lo else (hi if b > hi else b)
        ss[SS.BACKLASH + i] = b
        u[i] = b
        u[4 + i] = sp[SP.INV_TAU]
        u[8 + i] = 0.0 if ss[SS.CUT] != 0.0 else 1.0
    for f in range(faults_in.shape[0]):
        if t >= faults_in[f, 2]:
            i, kind = int(faults_in[f, 0]), int(faults_in[f, 1])
            if kind == _STUCK:
                u[4 + i] = 0.0
            elif kind == _RUNAWAY:
                u[i] = sp[SP.RUNAWAY_TARGET]
            elif kind == _SLOW:
                u[4 + i] = sp[SP.INV_TAU] / 5.0
            elif kind == _LOSS:
                u[8 + i] *= 0.5


@step_kernel
def _gust(sp, ss, rng, u):
    """GustModel.step into u[13:16]."""
    if sp[SP.GUST_SIGMA] > 0.0:
        for i in range(3):
            ss[SS.GUST + i] = sp[SP.GUST_A] * ss[SS.GUST + i] + sp[SP.GUST_S] * rng.standard_normal()
    for i in range(3):
        u[13 + i] = sp[SP.WIND_MEAN + i] + ss[SS.GUST + i]


@step_kernel
def _keep(ends, row, t, x):
    ends[row, 0], ends[row, 1] = 1.0, t
    for j in range(18):
        ends[row, 2 + j] = x[j]


@step_kernel
def _tick_ending(ends, t, x, cut):
    """simulator._Ending.tick: the last tick, the motor cut, the highest point after it."""
    _keep(ends, END_LAST, t, x)
    if cut and ends[END_CUT, 0] == 0.0:
        _keep(ends, END_CUT, t, x)
    if ends[END_CUT, 0] != 0.0 and (ends[END_APEX, 0] == 0.0 or -x[2] > -ends[END_APEX, 4]):
        _keep(ends, END_APEX, t, x)


@step_kernel
def _finished(fs, x):
    mode = int(fs[FS.MODE])
    if mode == TERMINATE and x[2] >= 0.0:
        return STATUS_TERMINATED
    if mode == MANUAL and fs[FS.COMPLETED] != 0.0:
        return STATUS_ABORTED if fs[FS.ABORTED] != 0.0 else STATUS_COMPLETED
    return 0


@njit(cache=True, error_model="numpy")
def run_steps(fp, fs, fpv, ftt, icmd, idq, sp, ss, pv, tt, qt, queue, faults_in, rng, rng_pay,
              ev, fence, faults_out, cols, modes, ends, k_stop):
    """Fly from step ss[STEP] up to k_stop (exclusive) or the end; returns the steps logged.

    The step's scratch is allocated here, once per block, and lives until ``_steps`` returns:
    the step kernels below allocate nothing (zgtool.jit)."""
    return _steps(fp, fs, fpv, ftt, icmd, idq, sp, ss, pv, tt, qt, queue, faults_in, rng, rng_pay,
                  ev, fence, faults_out, cols, modes, ends, k_stop,
                  np.empty(3), np.zeros(M_SIZE), np.empty(19), np.empty(4), np.empty(4), np.empty(FC_WORK),
                  np.empty((STEP_WORK_ROWS, N_STATE)))


@step_kernel
def _steps(fp, fs, fpv, ftt, icmd, idq, sp, ss, pv, tt, qt, queue, faults_in, rng, rng_pay,
           ev, fence, faults_out, cols, modes, ends, k_stop, sf, meas, noise, cmd, c, fc_work, step_work):
    """run_steps' loop."""
    x = ss[SS.X:SS.X + 18]
    u = ss[SS.U:SS.U + 16]
    ctrl_dt, h, substeps = sp[SP.CTRL_DT], sp[SP.H], int(sp[SP.SUBSTEPS])
    k = int(ss[SS.STEP])
    while k < k_stop and ss[SS.DONE] == 0.0:
        t = k * ctrl_dt
        density = air_density_k(-x[2])   # at x until the plant's step below
        _specific_force(x, u, pv, tt, qt, density, sf, step_work)
        _measure(sp, ss, x, sf, rng, rng_pay, meas, noise)
        mode, cut, air_brake, level = fc_step(fp, fs, fpv, ftt, icmd, idq, t, meas, ev, fence, faults_out, cmd, fc_work)
        if level < 0 or fs[FS.N_EVENTS] > ev.shape[0] or fs[FS.N_FENCE] > fence.shape[0]:
            ss[SS.STATUS], ss[SS.DONE] = STATUS_ERROR, 1.0
            break
        if math.isnan(ss[SS.END_AT]):
            _tick_ending(ends, t, x, cut)
        if cut:
            ss[SS.CUT] = 1.0
        _servo_inputs(sp, ss, queue, faults_in, t, cmd, u, c)
        _gust(sp, ss, rng, u)
        u[12] = sp[SP.BRAKE_CD] if air_brake else sp[SP.AIR_CD]
        _log_row(cols, modes, k, meas, cmd, sf, mode, level)
        if sp[SP.INTEGRATOR] == 0.0:
            rk4_steps_into(x, u, pv, tt, qt, h, substeps, step_work, density)
        else:
            bs3_steps_into(x, u, pv, tt, qt, h, substeps, step_work, density)
        x[6], x[7], x[8], x[9] = _normalize(x[6], x[7], x[8], x[9])
        k += 1
        if math.isnan(ss[SS.END_AT]):
            status = _finished(fs, x)
            if status:
                ss[SS.STATUS] = status
                ss[SS.END_AT] = t + sp[SP.LINGER]
                for j in range(ends.shape[1]):
                    ends[END_ENDED, j] = ends[END_LAST, j]
        elif t >= ss[SS.END_AT]:
            ss[SS.DONE] = 1.0
        if k >= int(sp[SP.N_STEPS]):
            ss[SS.DONE] = 1.0
    ss[SS.STEP] = k
    return k


@step_kernel
def _log_row(cols, modes, k, meas, cmd, sf, mode, level):
    """Sample k of every channel, in simulator._Recorder's column order, then the payload
    accelerometer: ``cols`` is channel-major (one contiguous row per channel), so the log's
    channels are views of it, not copies."""
    for i in range(3):
        cols[i, k] = meas[M_ACC + i]
        cols[3 + i, k] = meas[M_GYRO + i]
    for i in range(4):
        cols[6 + i, k] = meas[M_Q + i]
    for i in range(3):
        cols[10 + i, k] = meas[M_POS + i]
        cols[13 + i, k] = meas[M_VEL + i]
    for i in range(4):
        cols[16 + i, k] = cmd[i]
        cols[20 + i, k] = meas[M_SERVO + i]
    for i in range(3):
        cols[24 + i, k] = sf[i]
    cols[27, k] = level
    for i in range(3):
        cols[28 + i, k] = meas[M_PAY + i]
    modes[k] = mode
