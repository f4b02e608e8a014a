"""Sensors and estimator outputs: what the flight computer sees, drawn from the true state.

IMU: white noise of the vehicle's noise densities sampled at the IMU rate, sigma = density *
sqrt(rate / 2) (one-sided density over the Nyquist band; e.g. IEEE Std 952-1997, Annex C), plus
the accelerometer bias of the ``accel_bias`` effect. Attitude, position and velocity "as an
estimator would give them": the truth plus first-order Gauss-Markov errors of the sigmas and
correlation time below (an EKF's output error is smooth: it integrates the IMU between
GNSS-RTK fixes), the level of an RTK-aided EKF (a choice, stated in the README).

Payload accelerometer (SPEC 3, when the vehicle has one): its own white noise at its density,
read once per control step as the mean of its samples over the step (as flight stacks integrate
a fast accelerometer over the control interval), so its per-reading sigma is density *
sqrt(f_read / 2) with f_read = min(rate, control rate): averaging n white samples divides sigma
by sqrt(n). The mean's half-step lag (0.5 ms at 1 kHz) is not modelled. A sensor slower than the
control rate holds its last sample. The ``accel_bias`` effect is the flight controller IMU's
offset (the ``acc_*`` channels, what ``zgtool diagnose`` fits), not the payload sensor's: the
payload sensor's own offset is removed by the same ground calibration either way. Its noise comes
from a child stream of the run's generator (``Generator.spawn``), so adding the sensor leaves
the IMU's noise draws as they were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zgtool.dynamics.quaternion import normalize, rotation_matrix
from zgtool.dynamics.model import SERVO_READBACK_SIGMA_US
from zgtool.flight.flight_computer import Measurements

POSITION_SIGMA_M = 0.02
VELOCITY_SIGMA_MPS = 0.02
ATTITUDE_SIGMA_RAD = 0.001
ESTIMATOR_CORRELATION_S = 1.0


@dataclass
class SensorModel:
    accel_sigma: float
    gyro_sigma: float
    accel_bias: tuple[float, float, float]
    rng: np.random.Generator
    noisy: bool = True
    dt: float = 0.004
    payload: "PayloadSensor | None" = None

    def __post_init__(self):
        self.a = math.exp(-self.dt / ESTIMATOR_CORRELATION_S)
        self.b = math.sqrt(1.0 - self.a * self.a)
        self.est = [0.0] * 9
        if self.noisy:
            self.est = self.rng.standard_normal(9).tolist()

    @classmethod
    def for_vehicle(cls, vehicle, bias, rng, noisy=True) -> "SensorModel":
        dt = 1.0 / vehicle.imu.rate_hz
        payload = None
        if vehicle.payload_accelerometer is not None:
            payload = PayloadSensor(vehicle.payload_accelerometer, dt, rng.spawn(1)[0], noisy)
        return cls(vehicle.imu.accel_noise_sigma_mps2, vehicle.imu.gyro_noise_sigma_radps, bias, rng, noisy, dt,
                   payload)

    def measure(self, x, specific_force) -> Measurements:
        n = self.rng.standard_normal(19).tolist() if self.noisy else [0.0] * 19
        a, b, est = self.a, self.b, self.est
        for i in range(9):   # unit-variance Gauss-Markov states of the estimator errors
            est[i] = a * est[i] + b * n[6 + i]
        n[6:15] = est
        b = self.accel_bias
        acc = tuple(specific_force[i] + b[i] + self.accel_sigma * n[i] for i in range(3))
        gyro = tuple(x[10 + i] + self.gyro_sigma * n[3 + i] for i in range(3))
        half = 0.5 * ATTITUDE_SIGMA_RAD
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        ex, ey, ez = half * n[6], half * n[7], half * n[8]
        # small-angle error quaternion [1, e] applied in the body frame
        q = normalize(qw - qx * ex - qy * ey - qz * ez, qx + qw * ex + qy * ez - qz * ey,
                      qy + qw * ey + qz * ex - qx * ez, qz + qw * ez + qx * ey - qy * ex)
        pos = tuple(x[i] + POSITION_SIGMA_M * n[9 + i] for i in range(3))
        vel_true = ned_velocity(x)
        vel = tuple(vel_true[i] + VELOCITY_SIGMA_MPS * n[12 + i] for i in range(3))
        servo = tuple(x[13 + i] + SERVO_READBACK_SIGMA_US * n[15 + i] for i in range(4))
        payload = None if self.payload is None else self.payload.read(specific_force)
        return Measurements(gyro, acc, q, pos, vel, servo, payload)


class PayloadSensor:
    """The payload accelerometer read once per control step (module docstring)."""

    def __init__(self, spec, control_dt_s: float, rng: np.random.Generator, noisy: bool = True):
        read_hz = min(spec.rate_hz, 1.0 / control_dt_s)
        self.sigma_mps2 = spec.accel_noise_density_mps2_rthz * math.sqrt(read_hz / 2.0)
        self.hold_s = 1.0 / spec.rate_hz
        self.control_dt_s = control_dt_s
        self.rng = rng
        self.noisy = noisy
        self.since_s = math.inf
        self.last: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def read(self, specific_force) -> tuple[float, float, float]:
        self.since_s += self.control_dt_s
        if self.since_s + 1e-12 >= self.hold_s:
            self.since_s = 0.0
            n = self.rng.standard_normal(3) * self.sigma_mps2 if self.noisy else np.zeros(3)
            self.last = tuple(float(specific_force[i] + n[i]) for i in range(3))
        return self.last


def ned_velocity(x) -> tuple[float, float, float]:
    r = rotation_matrix(x[6], x[7], x[8], x[9])
    u, v, w = x[3], x[4], x[5]
    return (r[0] * u + r[1] * v + r[2] * w, r[3] * u + r[4] * v + r[5] * w, r[6] * u + r[7] * v + r[8] * w)


class GustModel:
    """Horizontal and vertical gusts as first-order Gauss-Markov processes (a Dryden-like
    spectrum with one pole; MIL-F-8785C gives the full forms) around a mean wind."""

    def __init__(self, mean_ned, sigma_mps: float, correlation_s: float, dt: float, rng):
        self.mean = tuple(mean_ned)
        self.a = math.exp(-dt / correlation_s) if correlation_s > 0 else 0.0
        self.s = sigma_mps * math.sqrt(1.0 - self.a * self.a)
        self.g = [0.0, 0.0, 0.0]
        self.rng = rng
        self.sigma = sigma_mps

    def step(self) -> tuple[float, float, float]:
        if self.sigma > 0.0:
            n = self.rng.standard_normal(3)
            self.g = [self.a * self.g[i] + self.s * float(n[i]) for i in range(3)]
        return tuple(self.mean[i] + self.g[i] for i in range(3))
