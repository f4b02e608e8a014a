"""The 6-DOF plant: rigid body, rotors, actuators, aerodynamics, ground contact. Pure functions.

State x (18 floats):
  0-2  position NED (m)                 3-5  velocity in body axes u, v, w (m/s)
  6-9  quaternion [w, x, y, z] body->NED  10-12 body rates p, q, r (rad/s)
  13-16 actuator state per rotor: servo position (us) for variable pitch, rotor speed (rad/s)
        for the fixed-pitch variant       17   shaft energy drawn (J)
Input u (16 floats, constant over one step):
  0-3  actuator target per rotor (servo: command after the backlash operator, us; fixed pitch:
       rotor-speed command, rad/s)        4-7  1/time constant per rotor (0: stuck actuator)
  8-11 thrust scale per rotor (1 healthy, 0.5 loss, 0 power cut)
  12   body-z drag coefficient in use (air brake while braking)   13-15 wind NED (m/s)

Equations: the seed's body-axis Newton-Euler equations (Eqs. "linkin", "angkin"): u_dot = v r -
w q + g_x + F_x/m etc. with gravity g_b = R(q)^T [0, 0, g0] (equal to the seed's -g sin(theta),
g sin(phi) cos(theta), g cos(phi) cos(theta)); p_dot = q r (Iyy - Izz)/Ixx + M_x/Ixx etc.;
quaternion kinematics and flat-Earth position p_dot = R(q) v_b (seed "Physical modeling").
The actuator states follow the first-order lag x_dot = (target - x) / tau of the servo model,
``zgtool.models.servo`` (there discretised exactly, ``lag_step``), here integrated with the rigid
body by the same Runge-Kutta step; the target is that model's play output, ``play_step``, applied
by the simulator's servo chain (``zgtool.sim.actuators.ServoChain``).

The physics is written once, as numba kernels over float arrays (``_*_k``); the Python functions
below (``derivative``, ``forces_moments``, ``specific_force``, ``curve_lookup``) are thin
wrappers for callers that hold a ``PlantParams`` and lists, and ``rk4_steps``/``bs3_steps`` run
the simulator's inner loop inside compiled code (measured: benchmarks/bench_simulate.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np
from numba import njit

from zgtool.atmosphere import NEAR_STEP_M, isa_density, isa_density_near, isa_formula
from zgtool.constants import G0
from zgtool.jit import step_kernel

N_STATE = 18
N_INPUT = 16

#: Rotor hub positions (x, y) in units of (arm_x, arm_y), PX4 quad-X order (SPEC section 1).
ROTOR_SIGNS = ((1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0))
_SX = np.array([s[0] for s in ROTOR_SIGNS])
_SY = np.array([s[1] for s in ROTOR_SIGNS])
#: Height of the rotor plane above the ground at rest (skids on the ground, m), from which the
#: ground effect's height is measured (SPEC section 3: 0.12 m).
HUB_HEIGHT_M = 0.12
#: Rotational damping of the skids on the ground, per unit of the contact damping (m^2).
SKID_ROTATION_DAMPING_M2 = 0.05


@dataclass(frozen=True)
class PlantParams:
    mass_kg: float
    ixx: float
    iyy: float
    izz: float
    arm_x_m: float
    arm_y_m: float
    drag_area_z_m2: float          # planform area S (C_d comes in through the input)
    lateral_cda_m2: float
    drag_factor: float
    spin: tuple[float, float, float, float]
    stand_density: float
    rotor_radius_m: float
    # static curve lookup on a uniform grid of servo position
    table_lo_us: float
    table_step_us: float
    thrust_table: tuple[float, ...]
    torque_table: tuple[float, ...]
    rotor_speed_radps: float
    # fixed-pitch variant: T = kT w^2, Q = kQ w^2 (rotor speed is the actuator state)
    fixed_pitch: bool = False
    kt_n_per_radps2: float = 0.0
    kq_nm_per_radps2: float = 0.0
    # effects (neutral values: off)
    inflow_slope_n_per_mps: float = 0.0
    vortex_ring_loss: float = 0.0
    hover_induced_mps: float = 1.0
    ground_effect_strength: float = 0.0
    droop_per_j: float = 0.0
    # ground contact: spring-damper under the skids
    ground_k_n_per_m: float = 0.0
    ground_c_n_s_per_m: float = 0.0

    #: Axial C_d is scaled by ``drag_factor``; the lateral drag area by ``lateral_drag_factor``
    #: (SPEC 5 body_drag: either may be wrong alone).
    lateral_drag_factor: float = 1.0

    @cached_property
    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(parameter vector, thrust table, torque table) in the kernels' layout (``_LAYOUT``)."""
        values = []
        for name in _LAYOUT:
            v = getattr(self, name)
            values.extend(v if name == "spin" else [float(v)])
        pv = np.array(values, dtype=np.float64)
        return pv, np.asarray(self.thrust_table, dtype=np.float64), np.asarray(self.torque_table, dtype=np.float64)


def _kernel_layout() -> dict[str, int]:
    """Index of every scalar field in the packed parameter vector, in field order (the curve
    tables travel as their own arrays; ``spin`` takes four slots). One field list, so the
    dataclass and the kernels' indices cannot drift apart."""
    out, i = {}, 0
    for f in fields(PlantParams):
        if f.name in ("thrust_table", "torque_table"):
            continue
        out[f.name] = i
        i += 4 if f.name == "spin" else 1
    return out


_LAYOUT = _kernel_layout()
_P_MASS, _P_IXX, _P_IYY, _P_IZZ = (_LAYOUT[k] for k in ("mass_kg", "ixx", "iyy", "izz"))
_P_AX, _P_AY, _P_SZ, _P_CDA_LAT = (_LAYOUT[k] for k in ("arm_x_m", "arm_y_m", "drag_area_z_m2", "lateral_cda_m2"))
_P_DRAGF, _P_DRAGF_LAT, _P_SPIN = (_LAYOUT[k] for k in ("drag_factor", "lateral_drag_factor", "spin"))
_P_RHO_STAND, _P_RADIUS, _P_LO, _P_STEP = (_LAYOUT[k] for k in ("stand_density", "rotor_radius_m", "table_lo_us",
                                                                  "table_step_us"))
_P_OMEGA, _P_FIXED, _P_KT, _P_KQ = (_LAYOUT[k] for k in ("rotor_speed_radps", "fixed_pitch", "kt_n_per_radps2",
                                                          "kq_nm_per_radps2"))
_P_INFLOW, _P_VRS, _P_VH, _P_GROUND = (_LAYOUT[k] for k in ("inflow_slope_n_per_mps", "vortex_ring_loss",
                                                             "hover_induced_mps", "ground_effect_strength"))
_P_DROOP, _P_GK, _P_GC = (_LAYOUT[k] for k in ("droop_per_j", "ground_k_n_per_m", "ground_c_n_s_per_m"))


#: The ISA law (zgtool.atmosphere.isa_formula) compiled for the kernels.
air_density_k = step_kernel(isa_formula)
_density_near_k = step_kernel(isa_density_near)


@step_kernel
def _stage_density_k(density, altitude_m, stage_altitude_m):
    """The ISA density at a Runge-Kutta stage from the step's (zgtool.atmosphere.isa_density_near;
    the law itself if the stage is over NEAR_STEP_M away)."""
    if abs(stage_altitude_m - altitude_m) > NEAR_STEP_M:
        return air_density_k(stage_altitude_m)
    return _density_near_k(density, altitude_m, stage_altitude_m)


def air_density(altitude_m: float) -> float:
    """ISA troposphere density on floats (zgtool.atmosphere.isa_density)."""
    return isa_density(altitude_m)


@step_kernel
def _lookup_k(table, lo, step, position):
    last = table.shape[0] - 1
    s = (position - lo) / step
    if s <= 0.0:
        return table[0]
    if s >= last:
        return table[last]
    i = int(s)
    f = s - i
    return table[i] + f * (table[i + 1] - table[i])


def curve_lookup(p: PlantParams, position_us: float) -> tuple[float, float]:
    """Static thrust (N) and torque (N m) at the stand density, linear in the dense table."""
    pv, tt, qt = p.packed
    return _lookup_k(tt, pv[_P_LO], pv[_P_STEP], position_us), _lookup_k(qt, pv[_P_LO], pv[_P_STEP], position_us)


@step_kernel
def _rotation_k(qw, qx, qy, qz, r):
    # body -> NED rotation matrix, row-major (zgtool.dynamics.quaternion.rotation_matrix)
    r[0] = 1 - 2 * (qy * qy + qz * qz)
    r[1] = 2 * (qx * qy - qw * qz)
    r[2] = 2 * (qx * qz + qw * qy)
    r[3] = 2 * (qx * qy + qw * qz)
    r[4] = 1 - 2 * (qx * qx + qz * qz)
    r[5] = 2 * (qy * qz - qw * qx)
    r[6] = 2 * (qx * qz - qw * qy)
    r[7] = 2 * (qy * qz + qw * qx)
    r[8] = 1 - 2 * (qx * qx + qy * qy)


@step_kernel
def _rotor_loads_k(x, u, pv, tt, qt, density, climb_mps, height_m, thrusts, torques):
    """Thrust (N, along body -z) and reaction-torque magnitude (N m) per rotor; returns power (W)."""
    ratio = density / pv[_P_RHO_STAND]
    speed = 1.0 - pv[_P_DROOP] * x[17]
    speed_factor = speed * speed if speed > 0.0 else 0.0
    ground = 1.0
    if pv[_P_GROUND] > 0.0:
        z = max(height_m + HUB_HEIGHT_M, 0.5 * pv[_P_RADIUS])
        ground = 1.0 / (1.0 - pv[_P_GROUND] * (pv[_P_RADIUS] / (4.0 * z)) ** 2)
    power = 0.0
    for i in range(4):
        if pv[_P_FIXED] > 0.5:
            w = x[13 + i] if x[13 + i] > 0.0 else 0.0
            t_stat, q_stat, omega = pv[_P_KT] * w * w, pv[_P_KQ] * w * w, w
        else:
            t_stat = _lookup_k(tt, pv[_P_LO], pv[_P_STEP], x[13 + i])
            q_stat = _lookup_k(qt, pv[_P_LO], pv[_P_STEP], x[13 + i])
            omega = pv[_P_OMEGA]
        scale = u[8 + i] * ratio * speed_factor
        thrust = t_stat * scale * ground
        if pv[_P_INFLOW] != 0.0:
            thrust -= pv[_P_INFLOW] * climb_mps * ratio * u[8 + i]
        if pv[_P_VRS] != 0.0 and climb_mps < 0.0:
            dev = (-climb_mps - pv[_P_VH]) / (0.5 * pv[_P_VH])
            thrust -= pv[_P_VRS] * thrust * math.exp(-dev * dev)
        thrusts[i] = thrust
        torques[i] = q_stat * scale
        if u[8 + i] > 0.0:
            power += q_stat * scale * omega
    return power


@step_kernel
def _forces_k(x, u, pv, tt, qt, density, r, fm, thrusts, torques):
    """Fill fm = (fx, fy, fz, mx, my, mz): non-gravitational body force and moment; returns power.
    ``density``: the air density at x's altitude, air_density_k(-x[2]), from the caller (the closed
    loop's step has it once for the specific force and the first Runge-Kutta stage)."""
    _rotation_k(x[6], x[7], x[8], x[9], r)
    altitude = -x[2]
    # wind into body axes (R^T w)
    wbx = r[0] * u[13] + r[3] * u[14] + r[6] * u[15]
    wby = r[1] * u[13] + r[4] * u[14] + r[7] * u[15]
    wbz = r[2] * u[13] + r[5] * u[14] + r[8] * u[15]
    ua, va, wa = x[3] - wbx, x[4] - wby, x[5] - wbz
    power = _rotor_loads_k(x, u, pv, tt, qt, density, -wa, altitude, thrusts, torques)
    half_rho = 0.5 * density * pv[_P_DRAGF]
    half_rho_lat = 0.5 * density * pv[_P_DRAGF_LAT]
    fx = -half_rho_lat * pv[_P_CDA_LAT] * ua * abs(ua)
    fy = -half_rho_lat * pv[_P_CDA_LAT] * va * abs(va)
    fz = -half_rho * pv[_P_SZ] * u[12] * wa * abs(wa) - (thrusts[0] + thrusts[1] + thrusts[2] + thrusts[3])
    mx = my = mz = 0.0
    for i in range(4):
        # r x F with F = (0, 0, -T) at (x_i, y_i, 0): (-y_i T, x_i T, 0); yaw: spin * Q
        mx -= _SY[i] * pv[_P_AY] * thrusts[i]
        my += _SX[i] * pv[_P_AX] * thrusts[i]
        mz += pv[_P_SPIN + i] * torques[i]
    pen = x[2]  # skids at the origin's height: positive pd is below ground
    if pen > 0.0 and pv[_P_GK] > 0.0:
        c = pv[_P_GC]
        vn = r[0] * x[3] + r[1] * x[4] + r[2] * x[5]
        ve = r[3] * x[3] + r[4] * x[4] + r[5] * x[5]
        vd = r[6] * x[3] + r[7] * x[4] + r[8] * x[5]
        push = pv[_P_GK] * pen + c * vd
        if push > 0.0:
            gn, ge, gd = -c * vn, -c * ve, -push
            fx += r[0] * gn + r[3] * ge + r[6] * gd
            fy += r[1] * gn + r[4] * ge + r[7] * gd
            fz += r[2] * gn + r[5] * ge + r[8] * gd
            mx -= c * SKID_ROTATION_DAMPING_M2 * x[10]
            my -= c * SKID_ROTATION_DAMPING_M2 * x[11]
            mz -= c * SKID_ROTATION_DAMPING_M2 * x[12]
    fm[0], fm[1], fm[2], fm[3], fm[4], fm[5] = fx, fy, fz, mx, my, mz
    return power


#: Work rows of one fixed step (four stages, a trial state, the derivative's scratch: rotation,
#: forces and moments, rotor thrusts and torques), N_STATE floats each.
STEP_WORK_ROWS = 9


@njit(cache=True, error_model="numpy")
def _derivative_k(x, u, pv, tt, qt, out):
    _derivative_into_k(x, u, pv, tt, qt, air_density_k(-x[2]), out, np.empty(9), np.empty(6), np.empty(4),
                       np.empty(4))


@step_kernel
def _derivative_into_k(x, u, pv, tt, qt, density, out, r, fm, thrusts, torques):
    """dx/dt into out, with the caller's scratch arrays (no allocation in the compiled loop) and
    the air density at x's altitude."""
    power = _forces_k(x, u, pv, tt, qt, density, r, fm, thrusts, torques)
    bu, bv, bw = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    pr, qr, rr = x[10], x[11], x[12]
    m = pv[_P_MASS]
    ixx, iyy, izz = pv[_P_IXX], pv[_P_IYY], pv[_P_IZZ]
    out[0] = r[0] * bu + r[1] * bv + r[2] * bw
    out[1] = r[3] * bu + r[4] * bv + r[5] * bw
    out[2] = r[6] * bu + r[7] * bv + r[8] * bw
    out[3] = bv * rr - bw * qr + r[6] * G0 + fm[0] / m     # R^T [0, 0, g0] = g0 * third row
    out[4] = bw * pr - bu * rr + r[7] * G0 + fm[1] / m
    out[5] = bu * qr - bv * pr + r[8] * G0 + fm[2] / m
    # q_dot = 1/2 q (x) [0, omega] (zgtool.dynamics.quaternion.quat_derivative)
    out[6] = 0.5 * (-qx * pr - qy * qr - qz * rr)
    out[7] = 0.5 * (qw * pr + qy * rr - qz * qr)
    out[8] = 0.5 * (qw * qr - qx * rr + qz * pr)
    out[9] = 0.5 * (qw * rr + qx * qr - qy * pr)
    out[10] = qr * rr * (iyy - izz) / ixx + fm[3] / ixx
    out[11] = pr * rr * (izz - ixx) / iyy + fm[4] / iyy
    out[12] = pr * qr * (ixx - iyy) / izz + fm[5] / izz
    for i in range(4):
        out[13 + i] = (u[i] - x[13 + i]) * u[4 + i]
    out[17] = power


@njit(cache=True, error_model="numpy")
def rk4_steps(x, u, pv, tt, qt, h, n):
    """n classic RK4 steps of size h (tableau as zgtool.dynamics.integrators.rk4_step)."""
    rk4_steps_into(x, u, pv, tt, qt, h, n, np.empty((STEP_WORK_ROWS, N_STATE)), air_density_k(-x[2]))
    return x


@step_kernel
def rk4_steps_into(x, u, pv, tt, qt, h, n, work, density):
    """rk4_steps with the caller's work array (STEP_WORK_ROWS x N_STATE) and the air density at
    x's altitude: the compiled loop's form (a step kernel, zgtool.jit). The stages' densities are
    stepped from it (_stage_density_k: the ISA law to rounding)."""
    k1, k2, k3, k4, xt = work[0], work[1], work[2], work[3], work[4]
    r, fm, thrusts, torques = work[5], work[6], work[7], work[8]
    for i in range(n):
        rho = density if i == 0 else air_density_k(-x[2])
        _derivative_into_k(x, u, pv, tt, qt, rho, k1, r, fm, thrusts, torques)
        for j in range(N_STATE):
            xt[j] = x[j] + 0.5 * h * k1[j]
        _derivative_into_k(xt, u, pv, tt, qt, _stage_density_k(rho, -x[2], -xt[2]), k2, r, fm, thrusts, torques)
        for j in range(N_STATE):
            xt[j] = x[j] + 0.5 * h * k2[j]
        _derivative_into_k(xt, u, pv, tt, qt, _stage_density_k(rho, -x[2], -xt[2]), k3, r, fm, thrusts, torques)
        for j in range(N_STATE):
            xt[j] = x[j] + h * k3[j]
        _derivative_into_k(xt, u, pv, tt, qt, _stage_density_k(rho, -x[2], -xt[2]), k4, r, fm, thrusts, torques)
        for j in range(N_STATE):
            x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@njit(cache=True, error_model="numpy")
def bs3_steps(x, u, pv, tt, qt, h, n):
    """n Bogacki-Shampine 3 steps (tableau as zgtool.dynamics.integrators.bs3_step)."""
    bs3_steps_into(x, u, pv, tt, qt, h, n, np.empty((STEP_WORK_ROWS, N_STATE)), air_density_k(-x[2]))
    return x


@step_kernel
def bs3_steps_into(x, u, pv, tt, qt, h, n, work, density):
    """bs3_steps with the caller's work array (STEP_WORK_ROWS x N_STATE) and the air density at
    x's altitude (a step kernel; the stages' densities as in rk4_steps_into)."""
    k1, k2, k3, xt = work[0], work[1], work[2], work[4]
    r, fm, thrusts, torques = work[5], work[6], work[7], work[8]
    for i in range(n):
        rho = density if i == 0 else air_density_k(-x[2])
        _derivative_into_k(x, u, pv, tt, qt, rho, k1, r, fm, thrusts, torques)
        for j in range(N_STATE):
            xt[j] = x[j] + 0.5 * h * k1[j]
        _derivative_into_k(xt, u, pv, tt, qt, _stage_density_k(rho, -x[2], -xt[2]), k2, r, fm, thrusts, torques)
        for j in range(N_STATE):
            xt[j] = x[j] + 0.75 * h * k2[j]
        _derivative_into_k(xt, u, pv, tt, qt, _stage_density_k(rho, -x[2], -xt[2]), k3, r, fm, thrusts, torques)
        for j in range(N_STATE):
            x[j] += h * (2.0 / 9.0 * k1[j] + 1.0 / 3.0 * k2[j] + 4.0 / 9.0 * k3[j])


STEPPERS = {"rk4": rk4_steps, "bs3": bs3_steps}


def _arrays(x, u):
    return np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64)


def forces_moments(t, x, u, p: PlantParams):
    """Non-gravitational body force (N), body moment (N m), rotation matrix, thrusts, power."""
    pv, tt, qt = p.packed
    xa, ua = _arrays(x, u)
    r, fm, thrusts, torques = np.empty(9), np.empty(6), np.empty(4), np.empty(4)
    power = _forces_k(xa, ua, pv, tt, qt, air_density_k(-xa[2]), r, fm, thrusts, torques)
    return (fm[0], fm[1], fm[2]), (fm[3], fm[4], fm[5]), tuple(r), list(thrusts), power


def derivative(t, x, u, p: PlantParams) -> np.ndarray:
    """dx/dt of the plant: a pure function (t, x, u, params)."""
    pv, tt, qt = p.packed
    xa, ua = _arrays(x, u)
    out = np.empty(N_STATE)
    _derivative_k(xa, ua, pv, tt, qt, out)
    return out


def specific_force(t, x, u, p: PlantParams) -> tuple[float, float, float]:
    """What an ideal accelerometer at the centre of mass reads (body axes, m/s^2)."""
    (fx, fy, fz), _, _, _, _ = forces_moments(t, x, u, p)
    return fx / p.mass_kg, fy / p.mass_kg, fz / p.mass_kg
