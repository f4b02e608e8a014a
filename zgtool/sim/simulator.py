"""Fly one mission in the 6-DOF simulator: plant at a fixed step, flight computer at the
controller (IMU) rate, everything logged as a FlightLog (SPEC section 4.1 channels)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from zgtool.control.gains import GainSet
from zgtool.dynamics.integrators import INTEGRATORS
from zgtool.dynamics.plant import N_STATE, STEPPERS, specific_force
from zgtool.dynamics.quaternion import normalize
from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import ACC, GYRO, PAYLOAD_ACC, POS, QUAT, SERVO_CMD, SERVO_POS, VEL, FlightLog
from zgtool.sim.actuators import FaultSpec, ServoChain
from zgtool.flight.flight_computer import FlightComputer
from zgtool.dynamics.model import build_model
from zgtool.sim.sensors import GustModel, SensorModel

TRUE_ACC = ("true_acc_x_mps2", "true_acc_y_mps2", "true_acc_z_mps2")


@dataclass(frozen=True)
class SimConfig:
    dt_s: float = 0.004                 # plant integration step (seed: 0.004 s)
    integrator: str = "rk4"             # "rk4" or "bs3"
    fixed_pitch: bool = False           # the seed's Fig. "fp" comparison vehicle
    faults: tuple[FaultSpec, ...] = ()
    max_time_s: float = 60.0
    sensor_noise: bool = True
    wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_sigma_mps: float = 0.0
    gust_correlation_s: float = 2.0
    linger_s: float = 1.0               # keep logging this long after the mission ends
    pwm_quantization: bool = True       # False: fractional-us commands (noise budget, zgtool.sim.budget)

    def __post_init__(self):
        if self.integrator not in INTEGRATORS:
            raise ZgtoolError(f"integrator '{self.integrator}': must be one of {', '.join(INTEGRATORS)}")
        if not 0 < self.dt_s <= 0.02:
            raise ZgtoolError(f"dt: must be in (0, 0.02] s, got {self.dt_s}")


@dataclass(frozen=True, eq=False)
class SimOutcome:
    log: FlightLog
    events: tuple[tuple[float, str], ...]
    faults: tuple[dict, ...]
    exit_status: str
    geofence_events: tuple[tuple[float, str], ...] = field(default=())


def initial_state(vehicle) -> list[float]:
    x = [0.0] * N_STATE
    x[2] = -vehicle.mission.launch_altitude_m
    x[5] = -vehicle.mission.launch_speed_mps
    x[6] = 1.0
    for i in range(4):
        x[13 + i] = vehicle.servo.neutral_us
    return x


def simulate_mission(vehicle, gains: GainSet, config: SimConfig = SimConfig(), rng: np.random.Generator | None = None,
                     progress: Callable[[float], None] | None = None, truth=None) -> SimOutcome:
    """Fly the mission once. ``rng`` drives every random draw (sensor noise, gusts).

    The flight computer knows ``vehicle`` (the vehicle file); the plant flies ``truth`` (default
    the same vehicle), so dispersions and model errors show as the controller would meet them.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    truth = vehicle if truth is None else truth
    model = build_model(truth, fixed_pitch=config.fixed_pitch)
    fc_model = model if truth is vehicle else build_model(vehicle, fixed_pitch=config.fixed_pitch)
    ctrl_dt = 1.0 / vehicle.imu.rate_hz
    substeps = max(1, int(round(ctrl_dt / config.dt_s)))
    if abs(substeps * config.dt_s - ctrl_dt) > 1e-9 * ctrl_dt:
        raise ZgtoolError(f"dt: {config.dt_s} s must divide the controller period {ctrl_dt:g} s "
                          f"(1 / imu.rate_hz) into whole steps")
    h = ctrl_dt / substeps
    step = STEPPERS[config.integrator]
    p = model.plant
    pv, tt, qt = p.packed
    fc = FlightComputer(vehicle, fc_model, gains, ctrl_dt, config.pwm_quantization)
    x = np.array(initial_state(truth))
    if model.fixed_pitch:
        x[13:17] = 0.0
    chain = ServoChain(truth, model, ctrl_dt, config.faults, initial_us=x[13:17].tolist())
    sensors = SensorModel.for_vehicle(truth, model.effects.accel_bias_mps2, rng, config.sensor_noise)
    gusts = GustModel(config.wind_ned_mps, config.gust_sigma_mps, config.gust_correlation_s, ctrl_dt, rng)
    air_cd = truth.airframe.drag_coefficient
    brake_cd = truth.airframe.air_brake_drag_coefficient
    u = (*x[13:17].tolist(), *[chain.inv_tau] * 4, 1.0, 1.0, 1.0, 1.0, air_cd, *config.wind_ned_mps)
    rec = _Recorder()
    t, end_at, status = 0.0, None, "timeout"
    n_steps = int(config.max_time_s / ctrl_dt)
    for k in range(n_steps):
        t = k * ctrl_dt
        sf = specific_force(t, x, u, p)
        meas = sensors.measure(x, sf)
        decision = fc.step(t, meas)
        chain.cut = chain.cut or decision.cut
        targets, inv_tau, scale = chain.inputs(t, decision.commands)
        wind = gusts.step()
        u = (*targets, *inv_tau, *scale, brake_cd if decision.air_brake else air_cd, *wind)
        rec.add(t, x, meas, sf, decision)
        step(x, np.array(u), pv, tt, qt, h, substeps)
        x[6:10] = normalize(x[6], x[7], x[8], x[9])
        if progress is not None and k % 250 == 0:
            progress(t)
        if end_at is None:
            status = _finished(fc, x)
            if status is not None:
                end_at = t + config.linger_s
        elif t >= end_at:
            break
    status = status or "timeout"
    faults = _fault_report(config.faults, fc.faults_detected)
    return SimOutcome(rec.flight_log(), tuple(fc.mission.events), faults, status, tuple(fc.geofence_events))


def _finished(fc: FlightComputer, x) -> str | None:
    mission = fc.mission
    if mission.mode == "terminate" and x[2] >= 0.0:
        return "terminated"
    if mission.mode == "manual" and mission.completed:
        aborted = any(e[1].startswith("abort") for e in mission.events)
        return "aborted" if aborted else "completed"
    return None


def _fault_report(injected, detected) -> tuple[dict, ...]:
    out = []
    for f in injected:
        hits = [t for rotor, t in detected if rotor == f.rotor and t >= f.t_s]
        out.append({"rotor": f.rotor, "kind": f.kind, "injected_s": f.t_s,
                    "detected_s": hits[0] if hits else None})
    for rotor, t in detected:
        if not any(f.rotor == rotor and t >= f.t_s for f in injected):
            out.append({"rotor": rotor, "kind": "false_alarm", "injected_s": None, "detected_s": t})
    return tuple(out)


class _Recorder:
    """Column-wise lists of what the flight log holds, one row per controller tick."""

    NAMES = ACC + GYRO + QUAT + POS + VEL + SERVO_CMD + SERVO_POS + TRUE_ACC + ("mixer_level",)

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
