"""Flight control laws on floats, run at the controller rate: cascaded attitude PID (seed
"Attitude Control": rate loop inside the angle loop), lateral and vertical position holds, the
microgravity specific-force loop, and the torque -> per-rotor thrust allocation input.
"""

from __future__ import annotations

import math
from zgtool.constants import G0
from zgtool.control.gains import GainSet, Pid
from zgtool.control.pid import CascadePID, PidGains

#: Limits of the outer loops (not tuned by `zgtool tune`; fixed flight-envelope choices).
MAX_TILT_RAD = math.radians(12.0)
MAX_RATE_RADPS = 2.0
POS_KP_PER_S2 = 0.6          # lateral position -> acceleration (1/s^2)
POS_KD_PER_S = 1.6           # lateral velocity -> acceleration (1/s)
#: Lateral velocity gain of the boost's drift to the air mass (1/s). The wind is estimated in the
#: hover before the boost (FlightComputer), so the drift has the whole ~1.2 s boost to build: at
#: 3/s, with the angle loop's lag (rise time 0.32 s), the drift overshot its target by half
#: (1.8 against 1.2 m/s, Monte Carlo seed 1 run 7), carrying the vehicle out of the nominal cone
#: at the window's end; at 2/s it ends 0.3 m/s over (the lateral drag in the boost), at 1.5/s
#: 0.15 m/s over but reached later.
DRIFT_KD_PER_S = 2.0
#: Lead (s) of the drift's velocity by the thrust's lateral acceleration, the lag of the angle
#: loop and the thrust behind a lateral command (its rise time 0.32 s): flown in 1 and 2 m/s of
#: steady wind (no gusts, the hover held upwind) the coast drifts 0.25 and 0.29 m/s past the
#: target without it, -0.02 to +0.07 m/s off at 0.15 s (three noise seeds), 0.04-0.14 m/s short at
#: 0.25 s (0.25 s before the hover was held upwind and the window's plan widened). The nominal
#: Monte Carlo holding 4 s, seeds 1 / 2 / 3: 0.1 s 94 / 94 / 95 %, 0.15 s 96 / 92.5 / 94 %,
#: 0.25 s 94.5 / 92.5 / 93 %.
DRIFT_LEAD_S = 0.15
#: The 0-g coast turns the body's z axis onto the air-relative velocity (coast_tilt): at most this
#: far from the vertical,
COAST_TILT_MAX_RAD = math.radians(20.0)
#: and with its swing through the apex spread over vertical speeds of about +-this (m/s). The
#: swing's torques cost the vertical loop: over Monte Carlo seeds 1-3 (200 runs each) 2 m/s held
#: 4 s under 1e-3 g in 91.5, 84.5, 86 % of the runs, 3 m/s in 91, 89.5, 90.5 %, 4.5 m/s in 92,
#: 87.5, 90.5 % (a wider swing leaves more of the lateral drag about the apex).
COAST_TILT_SOFTENING_MPS = 3.0
ALT_KP_PER_S2 = 1.2
ALT_KD_PER_S = 2.2
ALT_KI_PER_S3 = 0.15
MAX_CLIMB_ACC_MPS2 = 4.0


def _pid_gains(g: Pid, cutoff_hz: float, limit: float) -> PidGains:
    return PidGains(kp=g.kp, ki=g.ki, kd=g.kd, derivative_cutoff_hz=cutoff_hz, integrator_limit=limit,
                    output_limit=limit)


class AttitudeController:
    """Roll, pitch and yaw cascades (angle loop -> rate setpoint -> rate PID -> torque, N m)."""

    def __init__(self, gains: GainSet, dt: float, max_torques_nm: tuple[float, float, float]):
        c = gains.derivative_cutoff_hz
        self.dt = dt
        self.axes = tuple(
            CascadePID(_pid_gains(axis.angle, c, MAX_RATE_RADPS), _pid_gains(axis.rate, c, limit), wrap=wrap)
            for axis, limit, wrap in zip((gains.roll, gains.pitch, gains.yaw), max_torques_nm, (False, False, True)))

    def step(self, sp_rpy, rpy, rates) -> tuple[float, float, float]:
        return tuple(self.axes[i].step(sp_rpy[i], rpy[i], rates[i], self.dt) for i in range(3))


def tilt_for_acceleration(acc_n: float, acc_e: float, yaw: float, vertical_specific_mps2: float):
    """Roll and pitch setpoints (rad) that tilt the thrust to give a horizontal acceleration.

    Small-angle thrust vectoring: a_n = -f theta cos(psi) ..., scaled by the actual vertical
    specific force f so the loop gain is the same in hover and in the boost.
    """
    f = max(vertical_specific_mps2, 0.5 * G0)
    ax_body = math.cos(yaw) * acc_n + math.sin(yaw) * acc_e
    ay_body = -math.sin(yaw) * acc_n + math.cos(yaw) * acc_e
    pitch = max(-MAX_TILT_RAD, min(MAX_TILT_RAD, -ax_body / f))
    roll = max(-MAX_TILT_RAD, min(MAX_TILT_RAD, ay_body / f))
    return roll, pitch


def coast_tilt(air_n: float, air_e: float, air_d: float, yaw: float) -> tuple[float, float]:
    """Roll and pitch setpoints (rad) of the 0-g coast that turn the body z axis onto the
    air-relative velocity (NED, m/s). The airframe's drag acts on its body axes; along body z the
    0-g loop cancels it with thrust, but the lateral axes have no actuator: level in a 0.8 m/s
    crosswind their drag is 5e-4 g. With body z along the airspeed the lateral axes see none.
    At the apex the airspeed is horizontal, which no tilt reaches: the horizontal part of body z
    over its vertical part is u_h u_d / (u_d^2 + c^2) (c = COAST_TILT_SOFTENING_MPS), u_h / u_d
    once |u_d| >> c, and through the apex a smooth swing from one side to the other; the lateral
    airspeed left is u_h c^2 / (u_d^2 + c^2), for the ~2 c / g0 s the vertical speed takes to
    pass through +-c."""
    s = air_d / (air_d * air_d + COAST_TILT_SOFTENING_MPS * COAST_TILT_SOFTENING_MPS)
    zx = (math.cos(yaw) * air_n + math.sin(yaw) * air_e) * s     # heading frame
    zy = (-math.sin(yaw) * air_n + math.cos(yaw) * air_e) * s
    size = math.hypot(zx, zy)
    cap = math.tan(COAST_TILT_MAX_RAD)
    if size > cap:
        zx, zy = zx * cap / size, zy * cap / size
    # body z in the heading frame is (cos(roll) sin(pitch), -sin(roll), cos(roll) cos(pitch))
    return -math.atan(zy / math.sqrt(1.0 + zx * zx)), math.atan(zx)


def lateral_acceleration(pos_sp_ne, pos_ne, vel_ne) -> tuple[float, float]:
    an = POS_KP_PER_S2 * (pos_sp_ne[0] - pos_ne[0]) - POS_KD_PER_S * vel_ne[0]
    ae = POS_KP_PER_S2 * (pos_sp_ne[1] - pos_ne[1]) - POS_KD_PER_S * vel_ne[1]
    norm = math.hypot(an, ae)
    if norm > 3.0:
        an, ae = an * 3.0 / norm, ae * 3.0 / norm
    return an, ae


def drift_acceleration(vel_ne, target_ne, wind_ne, drag_per_m: float, accel_ne) -> tuple[float, float]:
    """Lateral acceleration (m/s^2, N, E) that takes the ground velocity to ``target_ne`` (the
    boost's drift with the air mass), limited as the position hold's. The velocity is led by
    DRIFT_LEAD_S of the present thrust's lateral acceleration ``accel_ne`` (minus body z's
    horizontal part times the body-z specific force): at the boost's 3 g a
    tilt the angle loop has not yet taken back is 0.5 m/s^2 a degree, and without the lead the
    drift ran on 0.35 s past its target (Monte Carlo seed 1, run 161: 1.68 against 1.23 m/s).
    Less the push the lateral drag gives, c |u| u with u = wind - velocity and
    c = rho (S C_d)_lat / (2 m) (1/m): the thrust then adds only what the air does not."""
    un, ue = wind_ne[0] - vel_ne[0], wind_ne[1] - vel_ne[1]
    speed = math.hypot(un, ue)
    an = DRIFT_KD_PER_S * (target_ne[0] - vel_ne[0] - DRIFT_LEAD_S * accel_ne[0]) - drag_per_m * speed * un
    ae = DRIFT_KD_PER_S * (target_ne[1] - vel_ne[1] - DRIFT_LEAD_S * accel_ne[1]) - drag_per_m * speed * ue
    norm = math.hypot(an, ae)
    if norm > 3.0:
        an, ae = an * 3.0 / norm, ae * 3.0 / norm
    return an, ae


class AltitudeHold:
    """Altitude PID with a climb-rate limit -> vertical acceleration command (m/s^2, up +)."""

    def __init__(self, dt: float):
        self.dt = dt
        self.integral = 0.0

    def step(self, alt_sp: float, alt: float, climb: float, max_speed: float = 4.0) -> float:
        err = alt_sp - alt
        speed_sp = max(-max_speed, min(max_speed, ALT_KP_PER_S2 / ALT_KD_PER_S * err))
        self.integral = max(-2.0, min(2.0, self.integral + ALT_KI_PER_S3 * err * self.dt))
        acc = ALT_KD_PER_S * (speed_sp - climb) + self.integral
        return max(-MAX_CLIMB_ACC_MPS2, min(MAX_CLIMB_ACC_MPS2, acc))

    def reset(self) -> None:
        self.integral = 0.0


class SpecificForceLoop:
    """Microgravity phase (seed "Automation"): holds the filtered body-z specific force at 0.

    Collective thrust = drag feed-forward + observed disturbance + m (kp e + ki int e), e the
    first-order low-passed accelerometer z reading (m/s^2, FRD, so positive e means the net force
    pushes down: more thrust). The integrator starts from zero at the phase entry; the
    feed-forward carries the drag as the flight computer's model estimator has learnt it
    (zgtool.flight.estimator), the observer what that model cannot know as soon as the vehicle
    feels it, the loop the rest (rounding, deadband, what the observer's filter holds back).

    The disturbance observer (Ohnishi's, zgtool.tuning.zero_g): the thrust the onboard servo
    model says the rotors give now, plus m times the unfiltered reading, is the drag the vehicle
    feels now (its body-z force balance); less the feed-forward, low-passed at ``observer_hz``,
    it is the drag error of the gusts and of the drag model, which the PI alone would meet only
    at its integral rate (a gust's drag change that ramps at r m/s^3 leaves it r / ki). With an
    exact servo model the observer closes no loop through the servos, so the PI keeps its
    margins. The reading is the payload accelerometer's when the vehicle has one, less the
    estimator's bias; the gains, the filters and the observer's bandwidth are those whose
    predicted g-level is lowest for that sensor's noise, the servo lag, the PWM rounding and a
    calm day's gusts (zgtool.tuning.zero_g).
    """

    def __init__(self, gains: Pid, filter_hz: float, dt: float, mass_kg: float, servo_tau_s: float,
                 observer_hz: float = 0.0):
        self.g = gains
        self.engage_ticks = int(math.ceil(self.ENGAGE_SERVO_TAUS * servo_tau_s / dt))
        self.ticks = 0
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * filter_hz * dt)
        self.beta = 1.0 - math.exp(-2.0 * math.pi * observer_hz * dt) if observer_hz > 0.0 else 0.0
        self.dt = dt
        self.mass = mass_kg
        self.filtered = 0.0
        self.integral = 0.0
        self.previous = 0.0
        self.disturbance_n = 0.0
        self.engaged = False

    def reset(self, accel_z: float) -> None:
        self.filtered = accel_z
        self.previous = accel_z
        self.integral = 0.0
        self.disturbance_n = 0.0
        self.engaged = False
        self.ticks = 0

    #: Feedback engages once the filtered error first falls this low (m/s^2), or at the latest
    #: ENGAGE_SERVO_TAUS servo time constants after the entry: until then the error is the servos
    #: still slewing from full thrust, which feedback cannot speed up and would only wind up on
    #: (conditional integration, Astrom & Murray 2nd ed., sec. 11.3). Once engaged it stays
    #: engaged: later errors (gusts, a feed-forward that cannot see the wind) are its job.
    ENGAGE_MPS2 = 0.5
    ENGAGE_SERVO_TAUS = 4.0

    def step(self, accel_z: float, drag_feedforward_n: float, thrust_now_n: float | None = None) -> float:
        """Collective thrust (N); ``thrust_now_n`` the onboard servo model's thrust at this
        instant (N, None: no servo model, no observer)."""
        self.filtered += self.alpha * (accel_z - self.filtered)
        e = self.filtered
        de = (e - self.previous) / self.dt
        self.previous = e
        if self.beta > 0.0 and thrust_now_n is not None:
            felt = thrust_now_n + self.mass * accel_z
            self.disturbance_n += self.beta * (felt - drag_feedforward_n - self.disturbance_n)
        self.ticks += 1
        self.engaged = self.engaged or abs(e) <= self.ENGAGE_MPS2 or self.ticks >= self.engage_ticks
        if not self.engaged:
            return drag_feedforward_n + self.mass * self.integral
        self.integral = max(-3.0, min(3.0, self.integral + self.g.ki * e * self.dt))
        return drag_feedforward_n + self.disturbance_n + self.mass * (self.g.kp * e + self.integral + self.g.kd * de)
