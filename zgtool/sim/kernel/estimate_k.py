"""Compiled estimators of the flight computer, the same arithmetic as their Python references:
the ground accelerometer-bias calibration (zgtool.flight.flight_computer.GroundBiasEstimator),
the boost's wind estimate and the 0-g model's Kalman filter (zgtool.flight.estimator)."""

from __future__ import annotations

import math


from zgtool.constants import G0
from zgtool.jit import step_kernel
from zgtool.sim.kernel.layout import FP, FS


@step_kernel
def bias_observe(fs, n_slot, sum_slot, accel, q):
    """GroundBiasEstimator.observe: at rest the reading less R(q)^T [0, 0, -g0] is the bias."""
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    e0 = -G0 * 2 * (qx * qz - qw * qy)
    e1 = -G0 * 2 * (qy * qz + qw * qx)
    e2 = -G0 * (1 - 2 * (qx * qx + qy * qy))
    fs[n_slot] += 1.0
    fs[sum_slot] += accel[0] - e0
    fs[sum_slot + 1] += accel[1] - e1
    fs[sum_slot + 2] += accel[2] - e2


@step_kernel
def wind_update(fp, fs, accel_x, accel_y, r, vel, density, average):
    """WindEstimator.update: lateral drag -> air-relative velocity -> wind (N, E), low-passed;
    the readings summed where ``average`` (the hover's mean wind)."""
    cda = fp[FP.W_CDA]
    if cda <= 0.0:
        return
    first = fs[FS.W_SAMPLES] == 0.0
    a = 1.0 if first else fp[FP.W_ALPHA_F]
    fs[FS.W_FX] = fs[FS.W_FX] + a * (accel_x - fs[FS.W_FX])
    fs[FS.W_FY] = fs[FS.W_FY] + a * (accel_y - fs[FS.W_FY])
    w_body = r[2] * vel[0] + r[5] * vel[1] + r[8] * vel[2]
    mass = fp[FP.MASS]
    fx, fy = fs[FS.W_FX], fs[FS.W_FY]
    ua = -math.copysign(math.sqrt(2.0 * mass * abs(fx) / (density * cda)), fx)
    va = -math.copysign(math.sqrt(2.0 * mass * abs(fy) / (density * cda)), fy)
    wind_n = vel[0] - (r[0] * ua + r[1] * va + r[2] * w_body)
    wind_e = vel[1] - (r[3] * ua + r[4] * va + r[5] * w_body)
    a = 1.0 if first else fp[FP.W_ALPHA]
    fs[FS.W_N] = fs[FS.W_N] + a * (wind_n - fs[FS.W_N])
    fs[FS.W_E] = fs[FS.W_E] + a * (wind_e - fs[FS.W_E])
    fs[FS.W_SAMPLES] += 1.0
    if average:
        fs[FS.W_SUM] = fs[FS.W_SUM] + wind_n
        fs[FS.W_SUM + 1] = fs[FS.W_SUM + 1] + wind_e
        fs[FS.W_AVERAGED] += 1.0


@step_kernel
def model_update(fp, fs, accel_z, drag_n, thrust_n):
    """ZeroGModelEstimator.update: one Kalman predict and Joseph-form update, scalar loops in
    the order zgtool.flight.estimator.kalman_update writes them."""
    m = fp[FP.MASS]
    x, p = FS.E_X, FS.E_P
    for i in range(3):
        fs[p + 4 * i] += fp[FP.E_Q + i]
    h0, h1, h2 = drag_n / m, -thrust_n / m, 1.0
    y = accel_z - (drag_n - thrust_n) / m - (h0 * fs[x] + h1 * fs[x + 1] + h2 * fs[x + 2])
    r = fp[FP.E_RACC] + (fp[FP.E_THRUST_SIGMA] / m) ** 2
    ph0 = fs[p] * h0 + fs[p + 1] * h1 + fs[p + 2] * h2
    ph1 = fs[p + 3] * h0 + fs[p + 4] * h1 + fs[p + 5] * h2
    ph2 = fs[p + 6] * h0 + fs[p + 7] * h1 + fs[p + 8] * h2
    s = h0 * ph0 + h1 * ph1 + h2 * ph2 + r
    k = (ph0 / s, ph1 / s, ph2 / s)
    for i in range(3):
        fs[x + i] += k[i] * y
    k0, k1, k2 = k
    a = ((1.0 - k0 * h0, 0.0 - k0 * h1, 0.0 - k0 * h2),
         (0.0 - k1 * h0, 1.0 - k1 * h1, 0.0 - k1 * h2),
         (0.0 - k2 * h0, 0.0 - k2 * h1, 1.0 - k2 * h2))
    b0 = _row_times(a[0], fs, p)
    b1 = _row_times(a[1], fs, p)
    b2 = _row_times(a[2], fs, p)
    b = (b0, b1, b2)
    for i in range(3):
        for j in range(3):
            fs[p + 3 * i + j] = b[i][0] * a[j][0] + b[i][1] * a[j][1] + b[i][2] * a[j][2] + r * k[i] * k[j]


@step_kernel
def _row_times(ai, fs, p):
    """Row i of A P for the flat 3x3 P at fs[p:p+9]."""
    return (ai[0] * fs[p] + ai[1] * fs[p + 3] + ai[2] * fs[p + 6],
            ai[0] * fs[p + 1] + ai[1] * fs[p + 4] + ai[2] * fs[p + 7],
            ai[0] * fs[p + 2] + ai[1] * fs[p + 5] + ai[2] * fs[p + 8])


@step_kernel
def feedforward_n(fs, drag_n):
    """ZeroGModelEstimator.feedforward_n: the thrust that cancels the drag as the filter sees it."""
    return drag_n * (1.0 + fs[FS.E_X]) / max(1.0 + fs[FS.E_X + 1], 0.5)
