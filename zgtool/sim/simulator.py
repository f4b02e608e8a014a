"""Fly one mission in the 6-DOF simulator: plant at a fixed step, flight computer at the
controller (IMU) rate, everything logged as a FlightLog (SPEC section 4.1 channels).

Two engines fly the same mission: ``"compiled"`` (default), the whole closed loop in one numba
function (zgtool.sim.kernel), and ``"python"``, the readable reference below, whose objects
(FlightComputer, ServoChain, SensorModel, GustModel) are the physics as written down. They are
built once by ``prepare``; the compiled engine copies their parameters into its vectors, and the
tests fly whole missions through both and compare every channel and event.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from zgtool.control.gains import GainSet
from zgtool.dynamics.model import VehicleModel, build_model
from zgtool.dynamics.plant import STEPPERS, specific_force
from zgtool.dynamics.quaternion import normalize
from zgtool.errors import ParameterError
from zgtool.flight.flight_computer import FlightComputer
from zgtool.flight.mission import MissionMode
from zgtool.io.flightlog import PAYLOAD_ACC, FlightLog
from zgtool.sim.actuators import ServoChain
from zgtool.sim.outcome import (DT_MAX_S, DT_MIN_S, GROUND_SETTLE_ITERATIONS, MAX_TIME_MAX_S,  # noqa: F401
                                MAX_TIME_MIN_S, SEED_MAX, TRUE_ACC, LOG_NAMES, WIND_MAX_MPS, FaultResult, SimConfig,
                                SimOutcome, StatePoint, fault_report, initial_state)
from zgtool.sim.sensors import GustModel, SensorModel

#: The engines ``simulate_mission`` accepts.
ENGINES = ("compiled", "python")


@dataclass(eq=False)
class Prepared:
    """One mission's objects before the first step: the models, the flight computer, the plant
    side (servo chain, sensors, gusts) and the initial state and plant input."""

    vehicle: object
    truth: object
    model: VehicleModel
    fc: FlightComputer
    chain: ServoChain
    sensors: SensorModel
    gusts: GustModel
    x: np.ndarray
    u: tuple
    ctrl_dt: float
    substeps: int
    h: float
    n_steps: int


def prepare(vehicle, gains: GainSet, config: SimConfig, rng: np.random.Generator, truth=None) -> Prepared:
    """Build the mission's objects; draws the sensors' initial estimator errors from ``rng``."""
    truth = vehicle if truth is None else truth
    model = build_model(truth, fixed_pitch=config.fixed_pitch)
    fc_model = model if truth is vehicle else build_model(vehicle, fixed_pitch=config.fixed_pitch)
    ctrl_dt = 1.0 / vehicle.imu.rate_hz
    substeps = max(1, int(round(ctrl_dt / config.dt_s)))
    if abs(substeps * config.dt_s - ctrl_dt) > 1e-9 * ctrl_dt:
        raise ParameterError({"dt_s": config.dt_s}, f"must divide the controller period {ctrl_dt:g} s "
                             "(1 / imu.rate_hz) into whole steps")
    fc = FlightComputer(vehicle, fc_model, gains, ctrl_dt, config.pwm_quantization)
    x = np.array(initial_state(truth, model))
    chain = ServoChain(truth, model, ctrl_dt, config.faults, initial_us=x[13:17].tolist())
    sensors = SensorModel.for_vehicle(truth, model.effects.accel_bias_mps2, rng, config.sensor_noise)
    gusts = GustModel(config.wind_ned_mps, config.gust_sigma_mps, config.gust_correlation_s, ctrl_dt, rng)
    air_cd = truth.airframe.drag_coefficient
    u = (*x[13:17].tolist(), *[chain.inv_tau] * 4, 1.0, 1.0, 1.0, 1.0, air_cd, *config.wind_ned_mps)
    return Prepared(vehicle, truth, model, fc, chain, sensors, gusts, x, u, ctrl_dt, substeps,
                    ctrl_dt / substeps, int(config.max_time_s / ctrl_dt))


def simulate_mission(vehicle, gains: GainSet, config: SimConfig = SimConfig(), rng: np.random.Generator | None = None,
                     progress: Callable[[float], None] | None = None, truth=None,
                     engine: str = "compiled", log_buffer=None) -> SimOutcome:
    """Fly the mission once. ``rng`` drives every random draw (sensor noise, gusts).

    The flight computer knows ``vehicle`` (the vehicle file); the plant flies ``truth`` (default
    the same vehicle), so dispersions and model errors show as the controller would meet them.
    ``engine``: "compiled" (default) or "python", the same mission draw for draw (module doc).
    ``log_buffer`` (compiled engine; zgtool.sim.kernel.pack.LogBuffer): log into reused memory,
    the outcome's log then valid until the next mission flown into the same buffer.
    """
    if engine not in ENGINES:
        raise ParameterError({"engine": engine}, f"must be one of {', '.join(ENGINES)}")
    rng = np.random.default_rng(0) if rng is None else rng
    prepared = prepare(vehicle, gains, config, rng, truth)
    if engine == "python":
        if log_buffer is not None:
            raise ParameterError({"engine": engine}, "a log buffer is the compiled engine's")
        return simulate_mission_python(prepared, config, progress)
    from zgtool.sim.kernel.pack import fly_compiled

    return fly_compiled(prepared, config, progress, log_buffer)


def simulate_mission_python(prep: Prepared, config: SimConfig, progress=None) -> SimOutcome:
    """The readable reference loop: one Python step of every object per controller tick."""
    x, u = prep.x, prep.u
    fc, chain, sensors, gusts = prep.fc, prep.chain, prep.sensors, prep.gusts
    p = prep.model.plant
    pv, tt, qt = p.packed
    step = STEPPERS[config.integrator]
    air_cd = prep.truth.airframe.drag_coefficient
    brake_cd = prep.truth.airframe.air_brake_drag_coefficient
    ctrl_dt = prep.ctrl_dt
    rec = _Recorder()
    end_at, status = None, "timeout"
    ending = _Ending()
    for k in range(prep.n_steps):
        t = k * ctrl_dt
        sf = specific_force(t, x, u, p)
        meas = sensors.measure(x, sf)
        decision = fc.step(t, meas)
        if end_at is None:
            ending.tick(t, x, decision.cut)
        chain.cut = chain.cut or decision.cut
        targets, inv_tau, scale = chain.inputs(t, decision.commands)
        wind = gusts.step()
        u = (*targets, *inv_tau, *scale, brake_cd if decision.air_brake else air_cd, *wind)
        rec.add(t, x, meas, sf, decision)
        step(x, np.array(u), pv, tt, qt, prep.h, prep.substeps)
        x[6:10] = normalize(x[6], x[7], x[8], x[9])
        if progress is not None and k % 250 == 0:
            progress(t)
        if end_at is None:
            status = _finished(fc, x)
            if status is not None:
                end_at = t + config.linger_s
                ending.ended = ending.last
        elif t >= end_at:
            break
    status = status or "timeout"
    faults = fault_report(config.faults, fc.faults_detected)
    return SimOutcome(rec.flight_log(), tuple(fc.mission.events), faults, status, tuple(fc.geofence_events),
                      ending.cut, ending.apex, ending.ended or ending.last)


class _Ending:
    """The true states SimOutcome reports, taken at controller ticks while the mission runs:
    the motor cut, the highest point after it, the last tick (the end, once the mission ends)."""

    def __init__(self):
        self.cut = self.apex = self.last = self.ended = None

    def tick(self, t: float, x, cut: bool) -> None:
        self.last = StatePoint.of(t, x)
        if cut and self.cut is None:
            self.cut = self.last
        if self.cut is not None and (self.apex is None or self.last.altitude_m > self.apex.altitude_m):
            self.apex = self.last


def _finished(fc: FlightComputer, x) -> str | None:
    mission = fc.mission
    if mission.mode == MissionMode.TERMINATE and x[2] >= 0.0:
        return "terminated"
    if mission.mode == MissionMode.MANUAL and mission.completed:
        aborted = any(e[1].startswith(MissionMode.ABORT) for e in mission.events)
        return "aborted" if aborted else "completed"
    return None


class _Recorder:
    """Column-wise lists of what the flight log holds, one row per controller tick."""

    NAMES = LOG_NAMES

    def __init__(self):
        self.t: list[float] = []
        self.rows: list[tuple] = []
        self.modes: list[str] = []
        self.payload: list[tuple] = []

    def add(self, t, x, meas, sf, decision) -> None:
        self.t.append(t)
        self.modes.append(decision.mode)
        self.rows.append((*meas.accel, *meas.gyro, *meas.q, *meas.pos, *meas.vel, *decision.commands,
                          *meas.servo_pos_us, *sf, float(decision.mixer_level)))
        if meas.payload_accel is not None:
            self.payload.append(meas.payload_accel)

    def flight_log(self) -> FlightLog:
        data = np.asarray(self.rows, dtype=float)
        channels = {name: data[:, i] for i, name in enumerate(self.NAMES)}
        if self.payload:
            channels.update(zip(PAYLOAD_ACC, np.asarray(self.payload, dtype=float).T))
        return FlightLog(np.asarray(self.t), channels, np.asarray(self.modes, dtype=object),
                         source="<zgtool simulate>", meta={"format": "simulation"})
