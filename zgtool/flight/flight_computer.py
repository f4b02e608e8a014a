"""The flight computer: what runs on the vehicle at the controller rate. Estimates in,
whole-microsecond servo commands out; mission logic, safety monitors and the mixer in between."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from zgtool.constants import G0
from zgtool.control.gains import GainSet
from zgtool.control.mixer import mix
from zgtool.dynamics.plant import air_density, curve_lookup
from zgtool.dynamics.quaternion import body_z_ned, rotation_matrix, to_euler
from zgtool.safety.fault_detector import TAU_TOLERANCE, ServoFaultDetector
from zgtool.safety.geofence import Geofence
from zgtool.safety.thrust_monitor import ThrustMonitor
from zgtool.flight.inversion import ServoCompensator, ThrustInverter
from zgtool.flight.drift_plan import (BRAKE_RESPONSE_S, HOVER_UPWIND_SHARE, cone_room_m, drift_room_m,
                                      time_to_window_end_s, window_edge_mps)
from zgtool.flight.controller import (AltitudeHold, AttitudeController, SpecificForceLoop, coast_tilt,
                                      drift_acceleration, lateral_acceleration, tilt_for_acceleration)
from zgtool.flight.mission import MissionLogic, MissionMode, MissionPlan, brake_ramp
from zgtool.flight.estimator import (TURBULENCE_CORRELATION_S, TURBULENCE_SIGMA_MPS, WindEstimator, ZeroGModelEstimator,
                                    drift_fraction, mean_wind_sigma)
from zgtool.dynamics.model import SERVO_READBACK_SIGMA_US, VehicleModel, actuator_params

#: Collective (fraction of the weight) while sitting on the ground before the ascent.
GROUND_IDLE_FRACTION = 0.6
#: Yaw is left uncontrolled where the reaction torque barely changes with thrust (near 0 N):
#: dividing the yaw torque by a tiny dQ/dT would turn gyro noise into large differential thrust,
#: which the curved thrust map turns into vertical force noise. Likewise in the 0-g coast, where
#: the vertical force is what the mission is about and yaw does not matter.
MIN_YAW_EFFECTIVENESS_M = 1e-2
#: Share of the hover thrust per rotor that yaw may move between the spin pairs.
YAW_THRUST_SHARE = 0.5
#: Kept in hand by the critical-volume test for what its ballistic model leaves out.
CRITICAL_MARGIN_M = 1.0
#: Relative uncertainty of the drag coefficients the critical-volume test allows for (2 sigma of
#: the 15 % the Monte Carlo disperses: C_d is not measured on each build).
DRAG_UNCERTAINTY = 0.3
#: The mission's transitions are planned for a servo this much slower than the vehicle file's (the
#: healthy servo's tolerance, zgtool.safety.fault_detector): with the file's own, a 33 % slower
#: servo kept the boost's excess thrust on long enough to carry the apex past the ceiling margin
#: and the critical test cut the motors (it costs the nominal coast 1.6 m of apex, 0.1 s).
PLAN_TAU_TOLERANCE = TAU_TOLERANCE
#: Time on the ground in manual before the pilot flips the mission switch (s).
MANUAL_BEFORE_SWITCH_S = 1.0
#: The 0-g model estimator starts this high in the boost: below it the ground's reaction (and
#: its effect on the rotors) is a force its model does not have.
ESTIMATOR_CLEAR_M = 2.0
#: The wind estimate is used once it has filtered this long (its time constant: 0.5 s).
WIND_SETTLE_S = 0.5
#: The ascent starts with a hover this high (m) while the wind is estimated, clear of the ground's
#: effect on the rotors (T_IGE/T_OGE = 1/(1 - (R/4z)^2), Cheeseman & Bennett, ARC R&M 3021, 1955:
#: 3e-4 at 5 m for the 0.33 m rotor) and of the ground's reaction the estimators do not model.
HOVER_ALTITUDE_M = 5.0
#: The boost starts after this long in the hover (s), over which the wind readings are averaged
#: for the drift (WindEstimator.mean_ne): the apex meets a gust of its own ~5 s later, so the drift
#: can only aim at the mean wind, and the average of 10 s of the design turbulence is 0.17 m/s off
#: it (mean_wind_sigma) where a 0.5 s low-pass at the hover's end read 0.27 m/s of gust. Started
#: from the ground, the ~1.3 s boost had the estimate only in its last half second and entered the
#: coast at a third of the drift it asked for (1.5 to 2 m/s of wind: 36 % of the Monte Carlo's
#: runs held 4 s).
HOVER_WIND_S = 10.0
#: Modes in which the rotor-thrust monitor runs (off the ground, power on).
FLYING = frozenset({MissionMode.ASCENT, MissionMode.MICROGRAVITY, MissionMode.BRAKING, MissionMode.HOLD,
                    MissionMode.ABORT})
#: Modes on the ground before the mission switch (accelerometer bias calibrated, idle thrust).
ON_GROUND = (MissionMode.MANUAL, MissionMode.COUNTDOWN)
#: Modes in which a nominal-volume breach aborts the mission.
ABORT_ON_NOMINAL_BREACH = (MissionMode.ASCENT, MissionMode.MICROGRAVITY, MissionMode.BRAKING)


@dataclass
class Measurements:
    gyro: tuple[float, float, float]
    accel: tuple[float, float, float]
    q: tuple[float, float, float, float]
    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    servo_pos_us: tuple[float, float, float, float]
    #: payload accelerometer (SPEC 3), body FRD specific force; None on a vehicle without one
    payload_accel: tuple[float, float, float] | None = None


def torque_limits(vehicle, model: VehicleModel, inverter: ThrustInverter) -> tuple[float, float, float]:
    """Roll, pitch, yaw torque limits (N m) of the attitude loops. Roll and pitch: two rotors at
    full thrust on their arm. Yaw: what half the hover thrust moved between the spin pairs gives
    (dQ/dT at hover); beyond that the rotors leave the range where torque rises with thrust."""
    af = vehicle.airframe
    t_max = model.thrust_max_n
    hover = vehicle.weight_n / 4.0
    kq_fixed = model.plant.kq_nm_per_radps2 / max(model.plant.kt_n_per_radps2, 1e-12)
    yaw = 4.0 * abs(inverter.yaw_effectiveness(hover, kq_fixed)) * YAW_THRUST_SHARE * hover
    return 2.0 * af.arm_y_m * t_max, 2.0 * af.arm_x_m * t_max, yaw


class GroundBiasEstimator:
    """Accelerometer bias from the wait on the ground before the ascent (as flight controllers
    calibrate at rest): at rest the specific force is R(q)^T [0, 0, -g0], so the mean of the
    reading less that is the bias; 5 s at 250 Hz averages the white noise down by sqrt(1250).
    Only the countdown counts: in the manual second before it the skids are still settling
    (the first 0.1 s bounce alone would leave 3e-4 g of false bias, a third of the 0-g budget).
    The estimate is then subtracted from every reading the flight computer uses."""

    def __init__(self):
        self.n = 0
        self.sum = [0.0, 0.0, 0.0]

    def observe(self, accel, q) -> None:
        qw, qx, qy, qz = q
        expected = (-G0 * 2 * (qx * qz - qw * qy), -G0 * 2 * (qy * qz + qw * qx), -G0 * (1 - 2 * (qx * qx + qy * qy)))
        self.n += 1
        for i in range(3):
            self.sum[i] += accel[i] - expected[i]

    @property
    def bias_mps2(self) -> tuple[float, float, float]:
        return tuple(v / self.n for v in self.sum) if self.n else (0.0, 0.0, 0.0)

    def remove(self, accel) -> tuple[float, float, float]:
        b = self.bias_mps2
        return (accel[0] - b[0], accel[1] - b[1], accel[2] - b[2])

    def corrected(self, m: "Measurements") -> "Measurements":
        if not self.n:
            return m
        return dataclasses.replace(m, accel=self.remove(m.accel))


def zero_g_accel_z(m: Measurements) -> float:
    """Body-z specific force the 0-g loop and the boost's drag observer use: the payload
    accelerometer when the vehicle has one (16x less noise than the IMU's, SPEC 3), else the IMU."""
    return m.accel[2] if m.payload_accel is None else m.payload_accel[2]


def zero_g_sensor_sigma(vehicle) -> float:
    """Per-reading white-noise sigma of the sensor ``zero_g_accel_z`` reads (m/s^2)."""
    pay = vehicle.payload_accelerometer
    if pay is None:
        return vehicle.imu.accel_noise_sigma_mps2
    return pay.accel_noise_density_mps2_rthz * math.sqrt(min(pay.rate_hz, vehicle.imu.rate_hz) / 2.0)


def measured_thrust_n(plant, servo_pos_us) -> float:
    """Total static thrust (N, stand density) at the measured actuator positions."""
    if plant.fixed_pitch:
        return sum(plant.kt_n_per_radps2 * s * s for s in servo_pos_us)
    return sum(curve_lookup(plant, s)[0] for s in servo_pos_us)


def thrust_readback_sigma_n(model: VehicleModel) -> float:
    """1-sigma of the total thrust the servo read-back noise puts into measured_thrust_n: four
    independent rotors at the curve's steepest slope (a bound: the filter trusts it no more)."""
    if model.fixed_pitch:
        return 2.0 * SERVO_READBACK_SIGMA_US * 2.0 * model.plant.kt_n_per_radps2 * model.max_rotor_speed_radps
    thrust = model.plant.packed[1]    # the table as the kernels hold it (made once per model)
    slope = float(np.max(np.abs(np.diff(thrust))))
    return 2.0 * SERVO_READBACK_SIGMA_US * slope / model.plant.table_step_us


@dataclass
class Decision:
    commands: list[float]
    mode: MissionMode
    cut: bool
    air_brake: bool
    mixer_level: int


class FlightComputer:
    def __init__(self, vehicle, model: VehicleModel, gains: GainSet, dt: float, quantize_pwm: bool = True):
        """``quantize_pwm`` False emits fractional microseconds (the noise budget's ideal PWM)."""
        self.vehicle, self.model, self.dt = vehicle, model, dt
        self.quantize_pwm = quantize_pwm
        af = vehicle.airframe
        self.mass = af.mass_kg
        self.inverter = ThrustInverter(vehicle, model)
        t_max = model.thrust_max_n
        self.attitude = AttitudeController(gains, dt, torque_limits(vehicle, model, self.inverter))
        self.altitude = AltitudeHold(dt)
        actuator = actuator_params(vehicle, model, assumed=True)
        tau = actuator.time_constant_s
        self.zero_g = SpecificForceLoop(gains.vertical_accel, gains.accel_filter_hz, dt, self.mass, tau,
                                        gains.observer_hz)
        self.mission = MissionLogic(MissionPlan(
            manual_s=MANUAL_BEFORE_SWITCH_S, countdown_s=vehicle.mission.countdown_s, apex_m=vehicle.mission.apex_m,
            park_altitude_m=vehicle.mission.park_altitude_m, servo_tau_s=tau * (1.0 + PLAN_TAU_TOLERANCE),
            mass_kg=self.mass,
            max_total_thrust_n=4.0 * t_max, stand_density_kg_m3=vehicle.thrust_curve.stand_air_density_kg_m3,
            brake_drag_area_m2=af.planform_area_m2 * af.air_brake_drag_coefficient))
        self.detector = None if model.fixed_pitch else ServoFaultDetector.from_vehicle(
            vehicle, dt, SERVO_READBACK_SIGMA_US)
        self.servo_flags = (False,) * 4
        # the critical test keeps CRITICAL_MARGIN_M in hand for what its ballistic model leaves
        # out (gusts, estimator error, the attitude), as zgtool.safety.geofence asks; it is given
        # the wind estimate (_fence_wind)
        self.geofence = Geofence(vehicle, margin_m=CRITICAL_MARGIN_M, drag_uncertainty=DRAG_UNCERTAINTY)
        self.thrust_monitor = ThrustMonitor(vehicle, model, dt) if not model.fixed_pitch else None
        # the compensator leads a servo's lag; a fixed-pitch motor's speed command gets no lead
        self.compensator = ServoCompensator(0.0 if model.fixed_pitch else tau, actuator.deadband_us, dt,
                                            vehicle.servo.neutral_us, gains.servo_lead_hz)
        self.wind = WindEstimator(self.mass, af.lateral_drag_area_m2, dt)
        self.model_estimator = ZeroGModelEstimator(self.mass, dt, zero_g_sensor_sigma(vehicle),
                                                   thrust_readback_sigma_n(model))
        self.accel_bias = GroundBiasEstimator()
        self.payload_bias = GroundBiasEstimator()
        self.yaw_sp = 0.0
        # the hover before the boost needs the wind estimator: the payload accelerometer's lateral
        # axes and a lateral drag area to invert (without them the boost starts from the ground)
        self.boosting = vehicle.payload_accelerometer is None or af.lateral_drag_area_m2 <= 0.0
        self.hover_ticks = 0
        self.coast_collective_n = 0.0    # the 0-g loop's last collective: where the braking ramps from
        self.faults_detected: list[tuple[int, float]] = []
        self.geofence_events: list[tuple[float, str]] = []
        self.last_commands = [vehicle.servo.neutral_us] * 4

    def step(self, t: float, m: Measurements) -> Decision:
        if self.mission.mode == MissionMode.COUNTDOWN:
            self.accel_bias.observe(m.accel, m.q)
            if m.payload_accel is not None:
                self.payload_bias.observe(m.payload_accel, m.q)
        m = self.accel_bias.corrected(m)
        if m.payload_accel is not None and self.payload_bias.n:
            # z only: on the ground the horizontal axes read the attitude estimate's error (1 mrad
            # is 1e-3 g), which would show as a false wind (WindEstimator)
            p = m.payload_accel
            m = dataclasses.replace(m, payload_accel=(p[0], p[1], self.payload_bias.remove(p)[2]))
        rpy = to_euler(*m.q)
        alt, climb = -m.pos[2], -m.vel[2]
        density = air_density(alt)
        ratio = density / self.vehicle.thrust_curve.stand_air_density_kg_m3
        self._monitor(t, m, alt, density, ratio)
        hovering = self.mission.mode == MissionMode.ASCENT and not self.boosting and alt > ESTIMATOR_CLEAR_M
        if (hovering or self.mission.mode == MissionMode.MICROGRAVITY) and m.payload_accel is not None:
            # the wind is estimated in the hover and the coast, not in the boost: there the 40 m/s
            # climb turns any lag of the body-axis force behind the rotation into a false wind
            # (WindEstimator). In the coast the attitude moves slowly and the estimate follows the
            # gusts the coast's tilt turns against (coast_tilt): a hover's estimate 1.5 s old was
            # 1 m/s off in a 3-sigma gust of the Monte Carlo's calm day (seed 1, run 14).
            self.wind.update(m.payload_accel[:2], rotation_matrix(*m.q), m.vel, density, average=hovering)
        if hovering:
            self._hover_tick()
        if self._learns_model() and alt > ESTIMATOR_CLEAR_M:
            self.model_estimator.update(zero_g_accel_z(m), self._coast_drag_n(m, density),
                                        ratio * measured_thrust_n(self.model.plant, m.servo_pos_us))
        boost = self.mission.mode == MissionMode.ASCENT and self.boosting
        gain = self._coast_speed_gain(m, density, ratio) if boost else 0.0
        if self.mission.mode == MissionMode.MICROGRAVITY and self._drift_leaves_cone(m, alt, climb):
            self.mission.brake(t)
        mode = self.mission.step(t, alt, climb, gain, density)
        if mode == MissionMode.TERMINATE:
            self.last_commands = [self.vehicle.servo.neutral_us] * 4
            return Decision(self.last_commands, mode, True, False, 0)
        if mode == MissionMode.MICROGRAVITY and self.mission.entered_s == t:
            self.zero_g.reset(zero_g_accel_z(m))
        collective, sp_rp = self._collective(mode, m, rpy, alt, climb, density, ratio, t)
        if mode == MissionMode.MICROGRAVITY:
            self.coast_collective_n = collective
        torque = self.attitude.step((sp_rp[0], sp_rp[1], self.yaw_sp), rpy, m.gyro)
        return self._allocate(collective, torque, ratio, mode)

    def _monitor(self, t: float, m: Measurements, alt: float, density: float, ratio: float) -> None:
        if self.mission.mode == MissionMode.TERMINATE:
            return
        if self.detector is not None:
            # last_commands drove the servos over the period that ends at this sample
            flags = self.detector.step(self.last_commands, m.servo_pos_us)
            for i in range(4):
                if flags[i] and not self.servo_flags[i]:
                    self.faults_detected.append((i + 1, t))
                    self.mission.abort(t, f"servo fault on rotor {i + 1}")
            self.servo_flags = flags
        if (self.thrust_monitor is not None and not self.faults_detected and self.mission.mode in FLYING
                and alt > ESTIMATOR_CLEAR_M):
            # (clear of the ground: its reaction is a force the monitor's model does not have; and
            # only until a first fault is flagged: its model is four healthy rotors, and on a vehicle
            # fighting a stuck or runaway one a 5 % thrust-curve error read as a second rotor's
            # torque, 12 false alarms in 1,800 faulted runs, all after the real fault was caught)
            # the vehicle file's drag, not the model estimator's: that one learns a lost rotor's
            # thrust as drag within a fraction of a second and would hide the loss from the monitor
            rotor = self.thrust_monitor.step(ratio, m.servo_pos_us, m.accel[2], m.gyro, self._coast_drag_n(m, density))
            if rotor is not None:
                self.faults_detected.append((rotor, t))
                self.mission.abort(t, f"thrust fault on rotor {rotor}")
        status = self.geofence.check(m.pos, m.vel, self._fence_wind())
        if not status.inside_critical:
            self.geofence_events.append((t, "critical volume breached: motors cut"))
            self.mission.terminate(t, "critical volume breached")
        elif not status.inside_nominal and self.mission.mode in ABORT_ON_NOMINAL_BREACH:
            self.geofence_events.append((t, "nominal volume breached: abort"))
            self.mission.abort(t, "nominal volume breached")

    def _fence_wind(self) -> tuple[float, float]:
        """Wind (N, E) the critical test carries the unpowered fall in, and the coast's tilt turns
        against: the estimate once it has filtered WIND_SETTLE_S (calm before), not shrunk as the
        drift's is (drift_fraction): the fall takes 5-9 s, so even 0.3 m/s is 2-3 m of the fence."""
        return self.wind.wind_ne if self._wind_settled() else (0.0, 0.0)

    def _wind_settled(self) -> bool:
        """Has the wind estimate filtered WIND_SETTLE_S (its time constant)?"""
        return self.wind.samples * self.dt >= WIND_SETTLE_S

    def _collective(self, mode, m, rpy, alt, climb, density, ratio, t):
        """Total thrust (N, up) and roll/pitch setpoints for the mode."""
        weight = self.mass * G0
        t_full = 4.0 * self.model.thrust_max_n * ratio
        up_f = max(-m.accel[2], 0.0)
        if mode in ON_GROUND and not self.mission.completed:
            return GROUND_IDLE_FRACTION * weight, (0.0, 0.0)
        if mode == MissionMode.MICROGRAVITY:
            accel_z = zero_g_accel_z(m) - self.model_estimator.bias_mps2
            thrust = self.zero_g.step(accel_z, self._coast_thrust_n(m, density), self._thrust_now_n(ratio))
            # level until the loop engages: tilted while the boost's thrust decays, the coast's
            # tilt pushed 0.1 m/s off the drift in 2 m/s of wind
            return thrust, coast_tilt(*self._air_velocity(m), rpy[2]) if self.zero_g.engaged else (0.0, 0.0)
        boost = mode == MissionMode.ASCENT and self.boosting
        vt = self._drift_velocity(m.pos, alt, climb, density) if boost else (0.0, 0.0)
        if vt != (0.0, 0.0):
            # enter the coast drifting with the air mass, as fast as the nominal cone allows
            zn, ze, _ = body_z_ned(*m.q)    # the thrust's lateral acceleration: -z_b up_f
            an, ae = drift_acceleration(m.vel[:2], vt, self.wind.wind_ne, 0.5 * density * self.wind.cda / self.mass,
                                        (-zn * up_f, -ze * up_f))
        else:   # hold the hover's base (the launch point once the ascent is over)
            base = self._hover_base_ne() if mode == MissionMode.ASCENT else (0.0, 0.0)
            an, ae = lateral_acceleration(base, m.pos[:2], m.vel[:2])
        if boost or mode == MissionMode.BRAKING:
            thrust = t_full
            if mode == MissionMode.BRAKING:   # from the coast's thrust, on a smoothstep (brake_ramp)
                c0 = self.coast_collective_n
                thrust = c0 + (t_full - c0) * brake_ramp(t - self.mission.entered_s)
            return thrust, tilt_for_acceleration(an, ae, rpy[2], up_f)
        hover = mode == MissionMode.ASCENT
        acc_up = self.altitude.step(HOVER_ALTITUDE_M if hover else self.vehicle.mission.park_altitude_m, alt, climb)
        tilt = math.cos(rpy[0]) * math.cos(rpy[1])
        return self.mass * (G0 + acc_up) / max(tilt, 0.7), tilt_for_acceleration(an, ae, rpy[2], G0 + acc_up)

    def _hover_tick(self) -> None:
        """One tick of the hover before the boost (clear of the ground); the boost starts after
        HOVER_WIND_S of it, the span of the drift's mean wind. The altitude hold's integral is left for the
        park altitude's hold."""
        self.hover_ticks += 1
        if self.hover_ticks * self.dt >= HOVER_WIND_S:
            self.boosting = True
            self.altitude.reset()

    def _thrust_now_n(self, ratio: float) -> float | None:
        """Total thrust (N) at the onboard servo model's positions, the fault detector's model
        advanced to this instant by the commands that drove the servos (None without one)."""
        if self.detector is None:
            return None
        return ratio * measured_thrust_n(self.model.plant, self.detector.model.position)

    def _learns_model(self) -> bool:
        """The model estimator learns in the boost, and in the coast only without the disturbance
        observer: with it, the coast's drag errors (gusts above all, which the estimator's model
        does not have) are the observer's, and the estimator, fed them, would move its bias
        state, the loop's zero (measured: the descent's level 0.53 against 0.21e-3 g rms with it
        frozen, median of 16 gusty Monte Carlo runs)."""
        mode = self.mission.mode
        return (mode == MissionMode.ASCENT and self.boosting) or (mode == MissionMode.MICROGRAVITY and
                                              (self.zero_g.beta == 0.0 or self.detector is None))

    def _drift_leaves_cone(self, m: Measurements, alt: float, climb: float) -> bool:
        """True once the lateral drift would leave the nominal cone less the critical margin: in
        BRAKE_RESPONSE_S on the coast's parabola (the cone narrows on the way down by its slope
        times the descent, 1.7 m/s at the window's end), or, once the required window is over
        (descending faster than its edge speed, window_edge_mps), if kept up over the free fall
        to the park altitude. The braking then starts early and, at full thrust, steers back
        (the coast itself has no lateral authority)."""
        plan = self.vehicle.mission
        t_r = BRAKE_RESPONSE_S
        ahead = alt + climb * t_r - 0.5 * G0 * t_r * t_r
        if math.hypot(m.pos[0] + m.vel[0] * t_r, m.pos[1] + m.vel[1] * t_r) > cone_room_m(self.geofence, ahead):
            return True
        if climb >= -window_edge_mps(self.vehicle):
            return False
        t_s = (math.sqrt(climb * climb + 2.0 * G0 * max(alt - plan.park_altitude_m, 0.0)) + climb) / G0
        return (math.hypot(m.pos[0] + m.vel[0] * t_s, m.pos[1] + m.vel[1] * t_s)
                > cone_room_m(self.geofence, plan.park_altitude_m))

    def _drift_velocity(self, pos, alt: float, climb: float, density: float) -> tuple[float, float]:
        """Ground velocity (N, E) to enter the coast with: the hover's mean wind, shrunk by its
        error (drift_fraction, mean_wind_sigma), capped so that the drift stays inside the nominal
        cone until the required window ends (drift_room_m). The drift is counted from where the
        vehicle is now along the wind (upwind of the launch point after the hover,
        _hover_base_ne), over the time to the window's end (time_to_window_end_s). The lateral
        drag adds no push: the boost's drift loop cancels it (drift_acceleration), the coast's
        tilt turns it onto the axis the 0-g loop cancels (coast_tilt)."""
        fraction, wn, we, speed = self._drift_share()
        if fraction <= 0.0:
            return 0.0, 0.0
        plan = self.mission.plan
        t_s = time_to_window_end_s(alt, climb, plan.apex_m, window_edge_mps(self.vehicle),
                                   plan.max_total_thrust_n / plan.mass_kg - G0)
        downwind_m = (pos[0] * wn + pos[1] * we) / speed   # < 0 from the hover's upwind base
        cap = max(drift_room_m(self.vehicle, self.geofence) - downwind_m, 0.0) / t_s
        scale = min(cap, fraction * speed) / speed
        return wn * scale, we * scale

    def _drift_share(self) -> tuple[float, float, float, float]:
        """The share of the hover's mean wind the drift takes (drift_fraction, 0 until the
        estimate has filtered WIND_SETTLE_S), the mean wind (N, E) and its speed (m/s)."""
        wn, we = self.wind.mean_ne
        speed = math.hypot(wn, we)
        spread = mean_wind_sigma(TURBULENCE_SIGMA_MPS, TURBULENCE_CORRELATION_S, self.wind.averaged * self.dt)
        fraction = drift_fraction(speed, spread) if self._wind_settled() else 0.0
        return fraction, wn, we, speed

    def _hover_base_ne(self) -> tuple[float, float]:
        """Where the hover holds (N, E, m): upwind of the launch point by HOVER_UPWIND_SHARE of the
        drift's share of the nominal cone's room at the hover altitude, so that the drift that
        follows has that much more of the cone (at 2 m/s of wind, 0.97 m: +0.12 m/s of its cap)."""
        fraction, wn, we, speed = self._drift_share()
        if fraction <= 0.0:
            return 0.0, 0.0
        back = cone_room_m(self.geofence, HOVER_ALTITUDE_M) * HOVER_UPWIND_SHARE * fraction / speed
        return -wn * back, -we * back

    def _coast_thrust_n(self, m: Measurements, density: float) -> float:
        """Feed-forward thrust of the 0-g coast: the modelled drag through the drag and thrust
        errors the model estimator has learnt in the boost and the coast (zgtool.flight.estimator)."""
        return self.model_estimator.feedforward_n(self._coast_drag_n(m, density))

    def _coast_drag_n(self, m: Measurements, density: float) -> float:
        """Thrust (N, up +) that cancels the body-z drag at the estimated airspeed."""
        af = self.vehicle.airframe
        wb = self._body_z_speed(m)
        return -0.5 * density * af.planform_area_m2 * af.drag_coefficient * wb * abs(wb)

    def _coast_speed_gain(self, m: Measurements, density: float, ratio: float, points: int = 24) -> float:
        """Speed (m/s) the excess thrust still adds if the coast starts now: the servos decay
        exponentially (time constant tau) from where they are to the coast command, and the
        thrust follows through the static curve: dv = int (T(s(t)) - T_coast) / m dt."""
        plant = self.model.plant
        t_coast = self._coast_thrust_n(m, density)
        s0 = sum(m.servo_pos_us) / 4.0
        s_end = self.inverter.position(t_coast / 4.0 / ratio)
        tau = self.mission.plan.servo_tau_s
        h = 4.0 * tau / points
        gain = 0.0
        for k in range(points):
            s = s_end + (s0 - s_end) * math.exp(-(k + 0.5) * h / tau)
            thrust = plant.kt_n_per_radps2 * s * s if plant.fixed_pitch else curve_lookup(plant, s)[0]
            gain += (4.0 * thrust * ratio - t_coast) / self.mass * h
        return gain

    def _air_velocity(self, m: Measurements) -> tuple[float, float, float]:
        """Air-relative velocity (NED, m/s): the measured velocity less the wind estimate."""
        wn, we = self._fence_wind()
        return m.vel[0] - wn, m.vel[1] - we, m.vel[2]

    def _body_z_speed(self, m: Measurements) -> float:
        zn, ze, zd = body_z_ned(*m.q)
        un, ue, ud = self._air_velocity(m)
        return zn * un + ze * ue + zd * ud

    def _allocate(self, collective, torque, ratio, mode) -> Decision:
        positions, level = rotor_positions(self.vehicle, self.model, self.inverter, collective / 4.0, torque, ratio,
                                           mode)
        cmds = self.compensator.step(positions)
        if self.quantize_pwm:
            cmds = [self.inverter.quantize(c, i + 1) for i, c in enumerate(cmds)]
        elif not self.model.fixed_pitch:
            cmds = [min(self.inverter.cmd_hi, max(self.inverter.cmd_lo, c)) for c in cmds]
        self.last_commands = cmds
        return Decision(cmds, mode, False, mode == MissionMode.BRAKING, level)


def rotor_positions(vehicle, model: VehicleModel, inverter: ThrustInverter, per_rotor_n: float, torque, ratio: float,
                    mode: MissionMode) -> tuple[list[float], int]:
    """Torque (N m) and collective per rotor (N) -> actuator positions through the mixer and the
    static inversion, as the flight computer does in ``mode`` (before lag compensation and
    rounding); also the mixer's priority level. `zgtool tune` linearizes this same function."""
    af = vehicle.airframe
    plant = model.plant
    kq = inverter.yaw_effectiveness(per_rotor_n / ratio, plant.kq_nm_per_radps2 / max(plant.kt_n_per_radps2, 1e-12))
    yaw = torque[2] / (4.0 * kq) if abs(kq) > MIN_YAW_EFFECTIVENESS_M and mode != MissionMode.MICROGRAVITY else 0.0
    u_lo, u_hi = model.thrust_min_n * ratio, model.thrust_max_n * ratio
    if mode != MissionMode.MICROGRAVITY and per_rotor_n > 0.0:
        # Reaction torque is even in pitch: a rotor pushed through zero thrust reverses its
        # yaw effect (and the linearized yaw loop's sign). Outside the 0-g coast keep every
        # rotor on the positive branch.
        u_lo = max(u_lo, 0.0)
    *thrusts, level = mix(torque[0] / (4.0 * af.arm_y_m), torque[1] / (4.0 * af.arm_x_m), yaw, per_rotor_n, u_lo, u_hi)
    return [inverter.position(u / ratio) for u in thrusts], level
