"""Sensors and estimator outputs: what the flight computer sees, drawn from the true state.

IMU: white noise of the vehicle's noise densities sampled at the IMU rate, sigma = density *
sqrt(rate / 2) (one-sided density over the Nyquist band; e.g. IEEE Std 952-1997, Annex C), plus
the accelerometer bias of the ``accel_bias`` effect. Attitude, position and velocity "as an
estimator would give them": the truth plus first-order Gauss-Markov errors of the sigmas and
correlation time below (an EKF's output error is smooth: it integrates the IMU between
GNSS-RTK fixes), the level of an RTK-aided EKF (a choice, stated in the README).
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

    def __post_init__(self):
        self.a = math.exp(-self.dt / ESTIMATOR_CORRELATION_S)
        self.b = math.sqrt(1.0 - self.a * self.a)
        self.est = [0.0] * 9
        if self.noisy:
            self.est = self.rng.standard_normal(9).tolist()

    @classmethod
    def for_vehicle(cls, vehicle, bias, rng, noisy=True) -> "SensorModel":
        return cls(vehicle.imu.accel_noise_sigma_mps2, vehicle.imu.gyro_noise_sigma_radps, bias, rng, noisy,
                   1.0 / vehicle.imu.rate_hz)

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
        return Measurements(gyro, acc, q, pos, vel, servo)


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
