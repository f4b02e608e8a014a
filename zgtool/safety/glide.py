"""The unpowered fall at the attitude the vehicle has when the motors are cut: the glide.

The critical volume's closed form (zgtool.safety.geofence) has the vehicle fall level, with the
vertical drag on the vertical airspeed. A cut vehicle keeps the attitude it had (nothing rights
it: the airframe's drag acts through its centre of mass), and its drag acts on the body axes: the
planform's C_d S along body z, the small lateral drag area (S C_d)_lat along body x and y. Tilted
by theta, the planform's drag, about the weight once falling, pushes sideways by about its sin
theta, and the lateral drag that would stop the sideways motion is a fifth of it: the fall
glides. Measured on the reference airframe (fixed tilt, from rest at 120 m): 2 m at 1 deg, 7.5 m
at 4 deg, 15.5 m at 10 deg; a faulted Monte Carlo run cut at 38 deg of tilt landed 31 m from
where the level model put it (40 m from the launch point, fence 25 m).

So the critical test also flies the fall as the plant's body-axis drag has it, from the measured
state at the measured attitude, held, in the wind estimate. The
ODE (NED, per unit mass; u = R^T (v - W) the body airspeed, R = R(q) body -> NED):

    dv/dt = g e_d + R (-c u_x |u_x|, -c u_y |u_y|, -k u_z |u_z|),

with k = rho C_d S / (2 m) at the fall's (high) end and c = rho (S C_d)_lat / (2 m) at its low end,
so the glide's push is the larger and its brake the smaller. Classical fixed-step Runge-Kutta of
order 4 (Press et al., Numerical Recipes, 3rd ed., 2007, sec. 17.1) with GLIDE_STEP_S: the fall's
time constant is V_t / g = 2.2 s, so a 0.2 s step leaves an error near (0.2/2.2)^4, 1e-4 of the
excursion (tests/test_geofence.py holds it to 2 cm against scipy's DOP853). The largest radius is
taken at the step ends and at the ground, found by linear interpolation in the last step. Plain
floats in and out, compiled, with no array: the compiled closed loop calls it every tick.

The body rates are left out (the attitude held): carried over the fall at the gyro's rate, the
attitude loop's 0.1-0.2 rad/s in a healthy windy boost turned into 60-100 deg of tilt and a
24 m glide, and the test cut that flight at the coast's entry (measured, 1.5 m/s of wind, seed 0).
Held, the attitude over-predicts a vehicle that wobbles as it is cut (a lost rotor: a glide of
27 m predicted, 5.8 m flown, Monte Carlo seed 1 run 54), so the flight computer cuts on the glide
only once it has left the fence for a while (flight_computer.GLIDE_PERSIST_S).
"""

from __future__ import annotations

import math

from numba import njit

#: Runge-Kutta step of the glide (s); see the module doc for its error.
GLIDE_STEP_S = 0.2
#: A fall longer than this is not followed further (s): from the 122 m ceiling it takes 9 s.
MAX_FALL_S = 60.0


@njit(cache=True, error_model="numpy")
def _accel(rot, vn, ve, vd, wn, we, k, c, g):
    """dv/dt (NED) of the unpowered airframe at the attitude ``rot`` (R, body -> NED, row-major)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = rot
    un, ue = vn - wn, ve - we
    ub = r0 * un + r3 * ue + r6 * vd
    vb = r1 * un + r4 * ue + r7 * vd
    wb = r2 * un + r5 * ue + r8 * vd
    fx, fy, fz = -c * ub * abs(ub), -c * vb * abs(vb), -k * wb * abs(wb)
    return r0 * fx + r1 * fy + r2 * fz, r3 * fx + r4 * fy + r5 * fz, r6 * fx + r7 * fy + r8 * fz + g


@njit(cache=True, error_model="numpy")
def glide_radius(pn, pe, pd, vn, ve, vd, wn, we, qw, qx, qy, qz, k, c, g):
    """Largest distance (m) from the launch point's vertical of the unpowered fall from a NED
    state at the attitude q (w, x, y, z; body -> NED), held, in the wind (wn, we) m/s, to the
    ground (pd = 0)."""
    rot = (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy),
           2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx),
           2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy))
    h = GLIDE_STEP_S
    r_max = math.hypot(pn, pe)
    t = 0.0
    while pd < 0.0 and t < MAX_FALL_S:
        a1 = _accel(rot, vn, ve, vd, wn, we, k, c, g)
        v2 = (vn + 0.5 * h * a1[0], ve + 0.5 * h * a1[1], vd + 0.5 * h * a1[2])
        a2 = _accel(rot, v2[0], v2[1], v2[2], wn, we, k, c, g)
        v3 = (vn + 0.5 * h * a2[0], ve + 0.5 * h * a2[1], vd + 0.5 * h * a2[2])
        a3 = _accel(rot, v3[0], v3[1], v3[2], wn, we, k, c, g)
        v4 = (vn + h * a3[0], ve + h * a3[1], vd + h * a3[2])
        a4 = _accel(rot, v4[0], v4[1], v4[2], wn, we, k, c, g)
        n1 = pn + h / 6.0 * (vn + 2.0 * v2[0] + 2.0 * v3[0] + v4[0])
        e1 = pe + h / 6.0 * (ve + 2.0 * v2[1] + 2.0 * v3[1] + v4[1])
        d1 = pd + h / 6.0 * (vd + 2.0 * v2[2] + 2.0 * v3[2] + v4[2])
        if d1 >= 0.0:   # the ground within this step
            f = -pd / (d1 - pd)
            return max(r_max, math.hypot(pn + f * (n1 - pn), pe + f * (e1 - pe)))
        vn += h / 6.0 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
        ve += h / 6.0 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
        vd += h / 6.0 * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2])
        pn, pe, pd = n1, e1, d1
        r_max = max(r_max, math.hypot(pn, pe))
        t += h
    return r_max
