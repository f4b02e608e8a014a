"""Rotor thrust monitor: the seed's model-residual idea ("Online Fault Detection") applied to
the rotors, for faults the servo residual cannot see (a healthy servo on a rotor that lost half
its thrust). The onboard model predicts the body-z force and the roll and pitch torques from the
measured servo positions through the static curve; the residuals against the accelerometer and
the gyro-derived angular acceleration, low-passed, flag a rotor when they exceed thresholds for
a persistence time. The rotor is named by the sign pattern of the torque residual: a thrust
deficit dT at hub (x_i, y_i) gives dM_x = +y_i dT, dM_y = -x_i dT (r x F with F = (0, 0, -T)).
A loss scales a rotor's thrust, so on a rotor pushing down (negative pitch, the descent's coast)
the deficit changes sign, and the force and the pattern are read with each thrust's sign.

The measured torques are the rigid body's: M = I dw/dt + w x (I w) (Euler's equations, e.g.
Goldstein, Classical Mechanics, 3rd ed., sec. 5.6); without the gyroscopic term a vehicle that
tumbles after a servo fault (5-8 rad/s) shows a torque residual of several N m on no rotor.
"""

from __future__ import annotations

import math

from zgtool.dynamics.plant import ROTOR_SIGNS, curve_lookup


class ThrustMonitor:
    FILTER_HZ = 2.0
    #: thresholds: 15 % of the hover thrust per rotor as force, and its torque at the arm
    FORCE_FRACTION = 0.15
    PERSISTENCE_S = 0.15

    def __init__(self, vehicle, model, dt: float):
        af = vehicle.airframe
        self.plant = model.plant
        self.dt = dt
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * self.FILTER_HZ * dt)
        self.inertia = af.inertia_kg_m2
        self.mass = af.mass_kg
        hover = vehicle.weight_n / 4.0
        self.force_threshold = self.FORCE_FRACTION * hover
        self.torque_threshold = self.FORCE_FRACTION * hover * min(af.arm_x_m, af.arm_y_m)
        self.arms = (af.arm_x_m, af.arm_y_m)
        self.residual = [0.0, 0.0, 0.0]
        self.prev_gyro = None
        self.exceed_s = 0.0
        self.flagged = False

    def step(self, density_ratio: float, servo_pos_us, accel_z: float, gyro, drag_z_n: float) -> int | None:
        """Feed one controller tick; returns the rotor (1-4) once when a thrust fault is flagged.
        ``density_ratio``: air density at the vehicle's altitude over the stand's (the flight
        computer's, zgtool.atmosphere.density_ratio)."""
        if self.prev_gyro is None:
            self.prev_gyro = tuple(gyro)
            return None
        thrusts = [curve_lookup(self.plant, s)[0] * density_ratio for s in servo_pos_us]
        total = sum(thrusts)
        fz_pred = drag_z_n - total
        mx_pred = sum(-ROTOR_SIGNS[i][1] * self.arms[1] * thrusts[i] for i in range(4))
        my_pred = sum(ROTOR_SIGNS[i][0] * self.arms[0] * thrusts[i] for i in range(4))
        ix, iy, iz = self.inertia
        p, q, r = gyro
        mx = ix * (p - self.prev_gyro[0]) / self.dt - (iy - iz) * q * r
        my = iy * (q - self.prev_gyro[1]) / self.dt - (iz - ix) * r * p
        self.prev_gyro = tuple(gyro)
        raw = (mx - mx_pred, my - my_pred, self.mass * accel_z - fz_pred)
        for k in range(3):
            self.residual[k] += self.alpha * (raw[k] - self.residual[k])
        dmx, dmy, dfz = self.residual
        if math.copysign(1.0, total) * dfz < self.force_threshold or math.hypot(dmx, dmy) < self.torque_threshold:
            self.exceed_s = 0.0
            return None
        self.exceed_s += self.dt
        if self.flagged or self.exceed_s < self.PERSISTENCE_S:
            return None
        self.flagged = True
        # deficit dT at rotor i (of its thrust's sign): dMx = +sy*ay*dT, dMy = -sx*ax*dT
        return 1 + max(range(4), key=lambda i: math.copysign(1.0, thrusts[i])
                       * (ROTOR_SIGNS[i][1] * dmx - ROTOR_SIGNS[i][0] * dmy))
