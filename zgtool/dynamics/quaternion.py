"""Unit quaternions on plain floats. Order [w, x, y, z]; q rotates body (FRD) vectors into NED.

Conventions (SPEC section 1): v_ned = R(q) v_body, with R the Hamilton-convention rotation
matrix (e.g. Sola, "Quaternion kinematics for the error-state Kalman filter", 2017, eq. 115).
Kinematics q_dot = 1/2 q (x) [0, omega_body] (Sola 2017, eq. 199).
"""

from __future__ import annotations

import math


def rotation_matrix(qw, qx, qy, qz):
    """Rows of R(q) (body -> NED) as a 9-tuple, row-major."""
    return (
        1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy),
        2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx),
        2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy),
    )


def body_z_ned(qw, qx, qy, qz):
    """The body z axis in NED: R(q)'s third column (the third row of R^T)."""
    return 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)


def body_to_ned(r, x, y, z):
    return (r[0] * x + r[1] * y + r[2] * z, r[3] * x + r[4] * y + r[5] * z, r[6] * x + r[7] * y + r[8] * z)


def ned_to_body(r, n, e, d):
    return (r[0] * n + r[3] * e + r[6] * d, r[1] * n + r[4] * e + r[7] * d, r[2] * n + r[5] * e + r[8] * d)


def quat_derivative(qw, qx, qy, qz, p, q, r):
    return (
        0.5 * (-qx * p - qy * q - qz * r),
        0.5 * (qw * p + qy * r - qz * q),
        0.5 * (qw * q - qx * r + qz * p),
        0.5 * (qw * r + qx * q - qy * p),
    )


def normalize(qw, qx, qy, qz):
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return qw / n, qx / n, qy / n, qz / n


def from_euler(roll, pitch, yaw):
    """ZYX (yaw, pitch, roll) Euler angles in rad to a quaternion."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def to_euler(qw, qx, qy, qz):
    """ZYX Euler angles (roll, pitch, yaw) in rad."""
    roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    s = 2 * (qw * qy - qz * qx)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return roll, pitch, yaw
