"""Actuator allocation: the seed's mixing algorithm (Alg. 1) with the priority it states.

Commands O = (R, P, Y, T) map to per-rotor commands U = K O with the matrix of Alg. 1 (rotor order
PX4 quad-X, SPEC section 1: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW)::

        R   P   Y   T
    1 [-1   1   1   1]     front-right  (x = +L_X, y = +L_Y)
    2 [ 1  -1   1   1]     rear-left    (x = -L_X, y = -L_Y)
    3 [ 1   1  -1   1]     front-left   (x = +L_X, y = -L_Y)
    4 [-1  -1  -1   1]     rear-right   (x = -L_X, y = +L_Y)

Sign conventions (FRD body axes; the rotor model in zgtool.dynamics must use the same ones):

* A rotor's thrust acts along -z (up). Its moment about the centre of mass is r x F with
  F = (0, 0, -T_i): M_x = -y_i T_i, M_y = +x_i T_i.
* Roll (column 1 = (-1, +1, +1, -1)): +R raises the LEFT rotors 2, 3 (y < 0), so M_x > 0, which
  is a right-wing-down roll about +x.
* Pitch (column 2 = (+1, -1, +1, -1)): +P raises the FRONT rotors 1, 3 (x > 0), so M_y > 0,
  a nose-up pitch about +y.
* Yaw (column 3 = (+1, +1, -1, -1) = the vehicle's ``rotor.spin``): a CCW rotor (seen from above)
  spins about -z; the air's drag torque on it points along +z, and the motor passes that torque
  on to the body, so each rotor puts ``spin_i * Q_i`` about +z on the airframe. +z in FRD turns the
  nose right (clockwise seen from above). +Y therefore loads the CCW rotors 1, 2 more, which gives
  a positive yaw moment as long as dQ/du > 0. Caution for variable pitch: the shaft torque Q is
  an even function of blade pitch (minimum near neutral, see reference/thrust_stand.csv), so with
  a negative collective dQ/du < 0 and the yaw column acts in reverse.

Priority roll = pitch > thrust > yaw (SPEC section 2 on Alg. 1), solved exactly and in closed form
as a lexicographic problem over the delivered (R', P', T', Y'):

1. U = K O fits: returned as it is (level NONE).
2. Roll and pitch are scaled together, R', P' = s (R, P), by the largest s in [0, 1] at which they
   fit with the collective at T_ref = (u_min + u_max)/2 and yaw 0 (s < 1: level ROLL_PITCH).
3. The collective: T' = T_ref + alpha (T - T_ref) with the largest alpha in [0, 1] for which some
   yaw Y' = beta Y, beta in [0, 1], fits (alpha < 1: level THRUST).
4. The yaw: Y' = beta Y with the largest beta in [0, 1] that fits at T' (beta < 1: level YAW).

Why T_ref is the centre of [u_min, u_max], not 0 as in the printed Alg. 1: the roll/pitch part
a_i = K_i1 R + K_i2 P of rotors 1, 2 is +-(P - R), of rotors 3, 4 +-(R + P); with yaw 0 the
collectives at which they fit form the band [u_min + m, u_max - m], m = |R| + |P|, centred on
(u_min + u_max)/2 for any R, P. Scaling about that centre reaches the band whenever roll and pitch
fit at all, and the largest alpha gives the smallest thrust change. Scaling about 0 (alpha T)
fails whenever 0 lies outside the band, e.g. for u_min >= 0 with any roll or pitch.

Where this departs from the printed Alg. 1 (on purpose): there, a saturated yaw gets the largest
alpha only among values that fit, then thrust is scaled *with yaw dropped to 0*. Because yaw adds
+w to rotors 1, 2 and -w to 3, 4, a yaw of the commanded sign can let a collective fit that yaw 0
cannot (e.g. R = P = 0.25, limits [0, 1]: T = 0.75 fits with Y' = 0.25 but not with Y' = 0), so
dropping it makes the delivered collective jump down as T rises past such a point. Keeping yaw
in [0, Y] as a free variable while the collective is placed removes the jump and never gives
less thrust; with a pure roll or pure pitch demand both rules give the same commands.

Closed form: with S = T' + Y' and D = T' - Y', rotors 1, 2 need S in [u_min + m1, u_max - m1],
m1 = |P - R|, and rotors 3, 4 need D in [u_min + m2, u_max - m2], m2 = |R + P|. Eliminating Y' in
[w_lo, w_hi] (Fourier-Motzkin) gives the collectives that fit:
T' in [max((S_lo + D_lo)/2, S_lo - w_hi, D_lo + w_lo), min((S_hi + D_hi)/2, D_hi + w_hi, S_hi - w_lo)],
so T' is T clamped to that interval, and Y' is the end of the remaining interval
[max(S_lo - T', T' - D_hi, w_lo), min(S_hi - T', T' - D_lo, w_hi)] on the side of Y. No search.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from zgtool.errors import ZgtoolError

#: Alg. 1 matrix, rows = rotors 1..4, columns = (roll, pitch, yaw, thrust).
K = ((-1.0, 1.0, 1.0, 1.0), (1.0, -1.0, 1.0, 1.0), (1.0, 1.0, -1.0, 1.0), (-1.0, -1.0, -1.0, 1.0))
K_ARRAY = np.array(K)
ROLL_COLUMN = (-1.0, 1.0, 1.0, -1.0)
PITCH_COLUMN = (1.0, -1.0, 1.0, -1.0)
YAW_COLUMN = (1.0, 1.0, -1.0, -1.0)


class MixLevel(IntEnum):
    """The highest priority level the mixer had to cut (for logging)."""

    NONE = 0        #: U = K O fitted as commanded
    YAW = 1         #: yaw scaled by beta in [0, 1); roll, pitch, thrust as commanded
    THRUST = 2      #: collective moved towards the band centre; yaw as large as then fits
    ROLL_PITCH = 3  #: roll and pitch scaled together; then collective and yaw as above


def mix(roll: float, pitch: float, yaw: float, thrust: float, u_min: float, u_max: float):
    """Per-rotor commands (u1, u2, u3, u4, level) from (R, P, Y, T), all inside [u_min, u_max].

    Plain floats in and out: this runs at the controller rate. ``level`` is a MixLevel.
    """
    if not u_min < u_max:
        raise ZgtoolError(f"mixer: needs u_min < u_max, got u_min={u_min}, u_max={u_max}")
    if not (math.isfinite(roll) and math.isfinite(pitch) and math.isfinite(yaw) and math.isfinite(thrust)):
        raise ZgtoolError(f"mixer: non-finite command (R, P, Y, T) = ({roll}, {pitch}, {yaw}, {thrust})")
    return mix_unchecked(roll, pitch, yaw, thrust, u_min, u_max)


def mix_unchecked(roll: float, pitch: float, yaw: float, thrust: float, u_min: float, u_max: float):
    """:func:`mix` without its checks (finite commands, u_min < u_max): the closed form alone, in
    plain float arithmetic, so the compiled closed loop (zgtool.sim.kernel) runs this source as is."""
    a1 = pitch - roll
    a3 = roll + pitch
    lo, hi = u_min, u_max
    u1, u2, u3, u4 = a1 + yaw + thrust, -a1 + yaw + thrust, a3 - yaw + thrust, -a3 - yaw + thrust
    if (lo <= u1 <= hi and lo <= u2 <= hi and lo <= u3 <= hi and lo <= u4 <= hi):
        return u1, u2, u3, u4, MixLevel.NONE
    level = MixLevel.YAW
    m1, m2 = abs(a1), abs(a3)
    half = 0.5 * (hi - lo)
    m = m1 if m1 > m2 else m2  # = |R| + |P|
    if m > half:
        s = half / m  # largest s with s * m <= half; 0 < s < 1
        a1, a3, m1, m2 = s * a1, s * a3, s * m1, s * m2
        level = MixLevel.ROLL_PITCH
    s_lo, s_hi, d_lo, d_hi = lo + m1, hi - m1, lo + m2, hi - m2
    w_lo, w_hi = (yaw, 0.0) if yaw < 0.0 else (0.0, yaw)
    t_min = max(0.5 * (s_lo + d_lo), s_lo - w_hi, d_lo + w_lo)
    t_max = min(0.5 * (s_hi + d_hi), d_hi + w_hi, s_hi - w_lo)
    if thrust < t_min or thrust > t_max:
        t = t_min if thrust < t_min else t_max
        if level == MixLevel.YAW:
            level = MixLevel.THRUST
    else:
        t = thrust
    if yaw > 0.0:
        w = min(s_hi - t, t - d_lo, w_hi)
    elif yaw < 0.0:
        w = max(s_lo - t, t - d_hi, w_lo)
    else:
        w = 0.0
    # The clamp only trims round-off (an ulp or two past a limit the closed form touches).
    v1, v2, v3, v4 = a1 + t + w, -a1 + t + w, a3 + t - w, -a3 + t - w
    return (lo if v1 < lo else (hi if v1 > hi else v1), lo if v2 < lo else (hi if v2 > hi else v2),
            lo if v3 < lo else (hi if v3 > hi else v3), lo if v4 < lo else (hi if v4 > hi else v4), level)


def unmix(u1: float, u2: float, u3: float, u4: float) -> tuple[float, float, float, float]:
    """(R, P, Y, T) achieved by per-rotor commands: K is orthogonal with K K^T = 4 I, so K^-1 = K^T / 4."""
    return ((-u1 + u2 + u3 - u4) * 0.25, (u1 - u2 + u3 - u4) * 0.25,
            (u1 + u2 - u3 - u4) * 0.25, (u1 + u2 + u3 + u4) * 0.25)


def mix_array(commands, u_min: float, u_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`mix` for logs and tests: commands (N, 4) as (R, P, Y, T) columns.

    Returns (U (N, 4), level (N,) int), with the same arithmetic, row for row, as the float version.
    """
    o = np.asarray(commands, dtype=float)
    if o.ndim != 2 or o.shape[1] != 4:
        raise ZgtoolError(f"mix_array: commands must have shape (N, 4), got {o.shape}")
    if not u_min < u_max:
        raise ZgtoolError(f"mixer: needs u_min < u_max, got u_min={u_min}, u_max={u_max}")
    finite = np.isfinite(o).all(axis=1)
    if not finite.all():
        raise ZgtoolError(f"mix_array: non-finite command in row {int(np.argmin(finite))}")
    lo, hi = float(u_min), float(u_max)
    r, p, y, t = o.T
    a1, a3 = p - r, r + p
    raw = np.stack([a1 + y + t, -a1 + y + t, a3 - y + t, -a3 - y + t], axis=1)
    fits = np.all((raw >= lo) & (raw <= hi), axis=1)
    m1, m2 = np.abs(a1), np.abs(a3)
    half = 0.5 * (hi - lo)
    m = np.maximum(m1, m2)
    scaled = m > half
    s = np.where(scaled, half / np.where(scaled, m, 1.0), 1.0)
    a1, a3 = np.where(scaled, s * a1, a1), np.where(scaled, s * a3, a3)
    m1, m2 = np.where(scaled, s * m1, m1), np.where(scaled, s * m2, m2)
    s_lo, s_hi, d_lo, d_hi = lo + m1, hi - m1, lo + m2, hi - m2
    w_lo, w_hi = np.where(y < 0, y, 0.0), np.where(y < 0, 0.0, y)
    t_min = np.maximum(np.maximum(0.5 * (s_lo + d_lo), s_lo - w_hi), d_lo + w_lo)
    t_max = np.minimum(np.minimum(0.5 * (s_hi + d_hi), d_hi + w_hi), s_hi - w_lo)
    cut = (t < t_min) | (t > t_max)
    tt = np.where(t < t_min, t_min, np.where(t > t_max, t_max, t))
    w = np.where(y > 0, np.minimum(np.minimum(s_hi - tt, tt - d_lo), w_hi),
                 np.where(y < 0, np.maximum(np.maximum(s_lo - tt, tt - d_hi), w_lo), 0.0))
    out = np.clip(np.stack([a1 + tt + w, -a1 + tt + w, a3 + tt - w, -a3 + tt - w], axis=1), lo, hi)
    out = np.where(fits[:, None], raw, out)
    level = np.where(fits, 0, np.where(scaled, 3, np.where(cut, 2, 1)))
    return out, level.astype(int)
