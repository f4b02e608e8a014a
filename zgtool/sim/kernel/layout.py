"""Where each number of the compiled closed loop lives: the slots of its flat float arrays.

The compiled loop (``zgtool.sim.kernel.loop_k``) carries the flight computer's and the plant
side's parameters and states in a few float64 vectors, so one numba function can advance a
whole mission without a Python object per step. Each vector's slots are an ``IntEnum`` (numba
indexes arrays with its members as compile-time constants): ``FP`` the flight computer's
parameters, ``FS`` its state, ``SP`` the plant side's parameters (servo chain, sensors,
gusts), ``SS`` their state. Multi-slot entries (four rotors, a 3x3 covariance) give the first
index; the next name starts after them. ``pack.py`` fills them from the Python objects, which
stay the readable reference (``zgtool.sim.simulator.simulate_mission_python``).
"""

from __future__ import annotations

from enum import IntEnum


def _layout(name: str, spec: list[tuple[str, int]]) -> type[IntEnum]:
    """An IntEnum of the first index of each (name, size) entry, and SIZE, the vector length."""
    slots, i = {}, 0
    for key, size in spec:
        slots[key] = i
        i += size
    slots["SIZE"] = i
    return IntEnum(name, slots)


def _pid_slots(prefix: str) -> list[tuple[str, int]]:
    # gains, limits, filter factor a = Tf / (Tf + dt), back-calculation factor min(1, dt / Tt)
    return [(f"{prefix}_{k}", 1) for k in ("KP", "KI", "KD", "A", "LO", "HI", "ILIM", "BC")]


#: Attitude PIDs, in the order of the state and parameter blocks: roll angle, roll rate, pitch
#: angle, pitch rate, yaw angle, yaw rate (zgtool.flight.controller.AttitudeController).
PID_NAMES = ("ROLL_ANGLE", "ROLL_RATE", "PITCH_ANGLE", "PITCH_RATE", "YAW_ANGLE", "YAW_RATE")
PID_PARAMS = 8
PID_STATE = 4   # integral, derivative, previous measurement, has-previous flag

FP = _layout("FP", [
    ("DT", 1), ("MASS", 1), ("STAND_RHO", 1), ("T_MAX", 1), ("T_MIN", 1), ("FIXED", 1), ("NEUTRAL", 1),
    ("QUANTIZE", 1), ("HAS_PAYLOAD", 1),
    # mission plan
    ("MANUAL_S", 1), ("COUNTDOWN_S", 1), ("APEX", 1), ("PARK", 1), ("PLAN_TAU", 1), ("MAX_TOTAL_T", 1),
    ("BRAKE_AREA", 1),
    # airframe
    ("PLANFORM", 1), ("CD", 1), ("ARM_X", 1), ("ARM_Y", 1),
    # flight computer's plant (its model of the curve) and inversion
    ("KT", 1), ("KQ_FIXED", 1), ("W_MAX", 1), ("INV_LO_N", 1), ("INV_HI_N", 1), ("INV_STEP_N", 1),
    ("CMD_LO", 1), ("CMD_HI", 1), ("STAGGER", 4),
    # attitude PIDs: six blocks of PID_PARAMS
    ("PID", PID_PARAMS * 6),
    # 0-g specific-force loop
    ("ZG_KP", 1), ("ZG_KI", 1), ("ZG_KD", 1), ("ZG_ALPHA", 1), ("ZG_ENGAGE_TICKS", 1), ("ZG_BETA", 1),
    # lag and backlash compensator
    ("CMP_TAU", 1), ("CMP_HALF", 1), ("CMP_ALPHA", 1),
    # wind estimator
    ("W_CDA", 1), ("W_ALPHA", 1), ("W_ALPHA_F", 1), ("DRIFT_ROOM", 1), ("PARK_ROOM", 1), ("WINDOW_EDGE", 1),
    # 0-g model estimator (Kalman): random-walk variances per step, measurement noises
    ("E_Q", 3), ("E_RACC", 1), ("E_THRUST_SIGMA", 1),
    # servo fault detector
    ("D_ON", 1), ("D_GAIN", 1), ("D_HALF", 1), ("D_THRESHOLD", 1), ("D_PERSIST", 1), ("D_DELAY", 1),
    ("D_BOUND_ON", 1), ("D_C_SLOW", 1), ("D_DC", 1), ("D_C_FAST", 1),
    # rotor thrust monitor
    ("M_ON", 1), ("M_ALPHA", 1), ("M_IXX", 1), ("M_IYY", 1), ("M_IZZ", 1), ("M_F_THRESHOLD", 1), ("M_T_THRESHOLD", 1),

    # geofence
    ("G_RADIUS", 1), ("G_CEILING", 1), ("G_FLOOR", 1), ("G_MARGIN", 1), ("G_CONE0", 1), ("G_SLOPE", 1),
    ("G_G", 1), ("G_K_CLIMB", 1), ("G_K_FALL", 1), ("G_C_HORIZONTAL", 1),
])

FS = _layout("FS", [
    ("MODE", 1), ("ENTERED", 1), ("SETTLED", 1), ("COMPLETED", 1), ("ABORTED", 1),
    ("PID", PID_STATE * 6), ("ALT_INT", 1),
    ("ZG_FILT", 1), ("ZG_INT", 1), ("ZG_PREV", 1), ("ZG_ENGAGED", 1), ("ZG_TICKS", 1), ("ZG_DIST", 1),
    ("CMP_HAS_PREV", 1), ("CMP_PREV", 4), ("CMP_RATE", 4), ("CMP_DIR", 4),
    ("W_FX", 1), ("W_FY", 1), ("W_N", 1), ("W_E", 1), ("W_SAMPLES", 1), ("W_SUM", 2), ("W_AVERAGED", 1),
    # the hover before the boost (FlightComputer.boosting, hover_ticks)
    ("BOOSTING", 1), ("HOVER_TICKS", 1), ("COAST_T", 1),
    ("E_X", 3), ("E_P", 9),
    ("BIAS_N", 1), ("BIAS_SUM", 3), ("PBIAS_N", 1), ("PBIAS_SUM", 3),
    ("LAST_CMD", 4), ("FC_FLAG", 4),
    ("D_STARTED", 1), ("D_PLAY", 4), ("D_POS", 4), ("D_RUN", 4), ("D_FIRST", 4), ("D_DETECTED", 4), ("D_BOUND", 4),
    ("D_K", 1),
    ("M_RES", 3), ("M_PREV_GYRO", 3), ("M_HAS_PREV", 1), ("M_EXCEED", 1), ("M_FLAGGED", 1),
    # event counters (rows used in the event arrays)
    ("N_EVENTS", 1), ("N_FENCE", 1), ("N_FAULTS", 1),
])

SP = _layout("SP", [
    ("CTRL_DT", 1), ("H", 1), ("SUBSTEPS", 1), ("INTEGRATOR", 1), ("LINGER", 1), ("N_STEPS", 1),
    # servo chain
    ("INV_TAU", 1), ("HALF_WIDTH", 1), ("DELAY_STEPS", 1), ("RUNAWAY_TARGET", 1), ("AIR_CD", 1),
    ("BRAKE_CD", 1),
    # sensors
    ("NOISY", 1), ("ACC_SIGMA", 1), ("GYRO_SIGMA", 1), ("ACC_BIAS", 3), ("GM_A", 1), ("GM_B", 1),
    ("PAY_ON", 1), ("PAY_SIGMA", 1), ("PAY_HOLD", 1),
    # gusts
    ("WIND_MEAN", 3), ("GUST_A", 1), ("GUST_S", 1), ("GUST_SIGMA", 1),
])

SS = _layout("SS", [
    ("X", 18), ("U", 16), ("BACKLASH", 4), ("QUEUE_HEAD", 1), ("CUT", 1),
    ("EST", 9), ("PAY_SINCE", 1), ("PAY_LAST", 3), ("GUST", 3),
    ("END_AT", 1), ("STATUS", 1), ("STEP", 1), ("DONE", 1),
])

#: Rows of the ending array: the motor cut, the highest point after it, the last tick, the end;
#: each row [valid, t, x(18)] (zgtool.sim.config.StatePoint is made from it in Python).
END_CUT, END_APEX, END_LAST, END_ENDED = 0, 1, 2, 3
END_COLUMNS = 20

#: Exit status codes of SS.STATUS (0: still flying).
STATUS_NAMES = ("", "timeout", "terminated", "completed", "aborted", "error")
STATUS_TIMEOUT, STATUS_TERMINATED, STATUS_COMPLETED, STATUS_ABORTED, STATUS_ERROR = 1, 2, 3, 4, 5

#: Mission event codes: 0..7 a mode entered (zgtool.modes.MissionMode order); abort and terminate
#: with a reason (the event's third column: the rotor, for a fault).
EV_ABORT, EV_TERMINATE = 10, 20
REASON_SERVO, REASON_THRUST, REASON_CRITICAL, REASON_NOMINAL = 0, 1, 2, 3
#: Geofence event codes.
FENCE_CRITICAL, FENCE_NOMINAL = 0, 1
#: Capacity of the event arrays (a mission has a dozen; the loop stops with an error past it).
EVENT_CAPACITY = 256

#: Fault kinds in the faults array (zgtool.sim.actuators.FaultKind order).
FAULT_CODES = {"stuck": 0, "runaway": 1, "slow": 2, "loss": 3}

#: Log columns (zgtool.sim.simulator._Recorder.NAMES order, then the payload accelerometer).
LOG_COLUMNS = 28 + 3
