"""Layered geofence (seed, "Geofencing"): the geofence, its critical volume, the nominal volume.

* Geofence: the cylinder of ``radius_m`` around the launch point (NED origin), between
  ``floor_m`` and ``ceiling_m``. A floor of 0 is the ground itself, which cannot be left
  downwards: only a floor above 0 is checked.
* Critical volume (seed: "the biggest subset of the geofence such that cutting power to the
  motors while in that critical volume ensures that the vehicle stays into the geofence"): the
  states (position and velocity, in the flight computer's wind estimate) from which the unpowered
  vehicle, a point mass under gravity and drag, stays inside the geofence until it reaches the
  ground. Leaving it: cut the motors (action "terminate").
* Nominal volume: a cone around the vertical nominal path, radius
  ``nominal_cone_base_radius_m + altitude tan(nominal_cone_half_angle_deg)``. Leaving it: abort
  the mission and re-centre (action "abort").

The unpowered path in closed form (no integration). Drag as the brief's model: vertical
1/2 rho C_d S w|w| from the vertical speed w (airframe.drag_coefficient, planform_area_m2),
horizontal 1/2 rho (C_d S)_lat |u_h| u_h from the horizontal airspeed u_h = v_h - W
(lateral_drag_area_m2). In calm air the horizontal path is a straight line along the initial v_h
(the wind's path below), and with k = rho C_d S/(2m),
c = rho (C_d S)_lat/(2m), q = sqrt(g k), V_t = sqrt(g/k) (J. R. Taylor, Classical Mechanics, 2005,
sec. 2.4, quadratic air resistance; each solves dv/dt = -g -+ k v|v| or -c v^2 exactly):

* climbing at w0: apex gain ln(1 + k w0^2/g)/(2k), reached after atan(w0 sqrt(k/g))/q;
* falling a height H from a downward speed w0 < V_t: w = V_t tanh(q t + phi), phi = atanh(w0/V_t),
  distance ln(cosh(q t + phi)/cosh phi)/k, so t = (acosh(cosh(phi) e^(kH)) - phi)/q;
  for w0 > V_t, w = V_t coth(q t + psi) and t = (asinh(sinh(psi) e^(kH)) - psi)/q;
* horizontally, relative to the air: distance ln(1 + c u0 t)/c after t from the air-relative
  speed u0 (dv/dt = -c v^2 for the speed relative to the air, which the drag acts on).

Wind: the air mass moves at a constant horizontal W (the flight computer's estimate), so the
air-relative velocity u = v - W obeys the same ODE (dW/dt = 0) and keeps its direction e; the ground
path is r(t) = r0 + W t + s(t) e with s(t) = ln(1 + c u0 t)/c, u0 = |v0 - W|. That is a curve, not a
line: in the coordinates (t, s) it is the graph of a concave function, which lies inside the
triangle of its chord and its tangents at both ends (slopes u0 at 0, u_T = u0/(1 + c u0 T) at the
ground). The linear map (a, b) -> r0 + a W + b e carries it to a triangle in the plane with
vertices r0, r0 + W T + s(T) e and r0 + a* v0, a* = T ((1 + x) ln(1 + x) - x)/x^2, x = c u0 T
(where the tangents meet); the distance to the origin is convex, so its maximum over the path is
at most the largest of the three (the third vertex adds at most c u0^2 T^2 / 8 or so beyond the
path). Without wind the path is the old straight line and its ends bound it exactly.

Density changes by 1.2 % over the 122 m ceiling (ISA). The prediction is made a bound over any
density in [rho_min, rho_max] (ISA at the ceiling and at the ground, the ground at sea level as in
zgtool.vehicle.derived): the apex gain, the climb time and the horizontal distance all fall with
density, the fall time rises with it, so rho_min is used for the climb and the horizontal drag and
rho_max for the fall (by comparison of the ODEs, each is then an over-estimate of the excursion).
Vertical and horizontal drag are independent here, as the brief models them; drag on the total
speed would slow the vehicle more in both directions. Gusts about the wind, the wind estimate's
error and rotor drag are not modelled: ``margin_m`` shrinks the fence for the critical test to
cover them. Nor is the attitude, which no margin of a metre covers: the simulator's plant puts
its drag on the body axes, so a vehicle cut while tilted falls gliding (the planform's drag
pushes sideways, and the lateral drag area that would stop it is 0.4 of it): from rest at 120 m
at a held tilt, 2 m at 1 deg, 7.5 m at 4 deg, 15.5 m at 10 deg (RK4 of the body-axis ODE). A
test of that glide at the held attitude, cutting once it had left the fence for 0.15 s, was
flown in the faulted Monte Carlo of seeds 1-3 and dropped: as many runs stayed inside as with
this fall alone (599 of 600), at 23-27 more cuts of aborting vehicles per 200 (a wobble is not a
held tilt: a lost rotor's 40 deg swing, cut at its end, predicted 27 m and flew 5.8 m)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from zgtool.atmosphere import isa_density
from zgtool.constants import G0
from zgtool.errors import ZgtoolError

_TINY = 1e-12  # k H or k w^2/g below this: the drag correction is below round-off, use vacuum forms
_LN2 = math.log(2.0)
_SLACK = 1.0 + 1e-9  # surely_critical's bounds: above the closed forms' rounding


@njit(cache=True, error_model="numpy")
def climb(w0: float, k: float, g: float = G0) -> tuple[float, float]:
    """(height gained, time) of an unpowered climb at w0 >= 0 m/s with drag k (1/m) to the apex."""
    x = k * w0 * w0 / g
    if x < _TINY:
        return w0 * w0 / (2.0 * g), w0 / g
    z = math.sqrt(x)  # = w0 sqrt(k/g)
    return math.log1p(x) / (2.0 * k), math.atan(z) / math.sqrt(g * k)


@njit(cache=True, error_model="numpy")
def fall_time(height_m: float, w0: float, k: float, g: float = G0) -> float:
    """Time to fall ``height_m`` >= 0 starting at downward speed w0 >= 0 with drag k (1/m)."""
    if height_m <= 0.0:
        return 0.0
    if k * height_m < _TINY and k * w0 * w0 / g < _TINY:
        # Vacuum: the positive root of h = w0 t + g t^2/2, in the form without cancellation.
        return 2.0 * height_m / (w0 + math.sqrt(w0 * w0 + 2.0 * g * height_m))
    q = math.sqrt(g * k)
    r = w0 * math.sqrt(k / g)  # w0 / V_t
    if r < 1.0:
        phi = math.atanh(r)
        # acosh(1 + y), y = cosh(phi) e^(kH) - 1, written to keep digits for small phi and kH.
        y = 2.0 * math.sinh(0.5 * phi) ** 2 * math.exp(k * height_m) + math.expm1(k * height_m)
        return (math.log1p(y + math.sqrt(y * (y + 2.0))) - phi) / q
    if r > 1.0:
        psi = math.atanh(1.0 / r)
        return (math.asinh(math.sinh(psi) * math.exp(k * height_m)) - psi) / q
    return height_m / w0  # exactly at terminal speed


@njit(cache=True, error_model="numpy")
def drift(speed_mps: float, time_s: float, c: float) -> float:
    """Horizontal distance after ``time_s`` from ``speed_mps`` with quadratic drag c (1/m)."""
    x = c * speed_mps * time_s
    return speed_mps * time_s if x < _TINY else math.log1p(x) / c


@njit(cache=True, error_model="numpy")
def tangent_meet(time_s: float, x: float) -> float:
    """a* = T ((1 + x) ln(1 + x) - x) / x^2 (module doc), x = c u0 T >= 0: where the drift's
    tangents at 0 and T meet. Below x = 1e-3 the series T (1/2 - x/6 + x^2/12) (error x^3/20,
    below 1e-10 relative) avoids the cancellation."""
    if x < 1e-3:
        return time_s * (0.5 - x / 6.0 + x * x / 12.0)
    return time_s * ((1.0 + x) * math.log1p(x) - x) / (x * x)


@njit(cache=True, error_model="numpy")
def predict_path(pos_n: float, pos_e: float, altitude_m: float, vel_n: float, vel_e: float, climb_mps: float,
                 k_climb: float, k_fall: float, c_horizontal: float, g: float, wind_n: float = 0.0,
                 wind_e: float = 0.0) -> tuple[float, float, float]:
    """(apex_m, max_radius_m, fall_time_s) of the unpowered path from a state, in a horizontal wind
    (wind_n, wind_e) m/s (module doc)."""
    h = altitude_m if altitude_m > 0.0 else 0.0
    if climb_mps > 0.0:
        gain, t_up = climb(climb_mps, k_climb, g)
        apex = h + gain
        t = t_up + fall_time(apex, 0.0, k_fall, g)
    else:
        apex = h
        t = fall_time(h, -climb_mps, k_fall, g)
    r0 = math.hypot(pos_n, pos_e)
    if wind_n == 0.0 and wind_e == 0.0:
        speed = math.hypot(vel_n, vel_e)
        if speed == 0.0:
            return apex, r0, t
        # Straight line from p0 along v_h; distance to the origin is convex along it, so the
        # farthest point is one of the two ends.
        d = drift(speed, t, c_horizontal) / speed
        r1 = math.hypot(pos_n + d * vel_n, pos_e + d * vel_e)
        return apex, (r0 if r0 > r1 else r1), t
    un, ue = vel_n - wind_n, vel_e - wind_e
    speed = math.hypot(un, ue)
    d = drift(speed, t, c_horizontal) / speed if speed > 0.0 else 0.0
    r1 = math.hypot(pos_n + wind_n * t + d * un, pos_e + wind_e * t + d * ue)
    a = tangent_meet(t, c_horizontal * speed * t)
    r2 = math.hypot(pos_n + a * vel_n, pos_e + a * vel_e)
    return apex, max(r0, r1, r2), t


@njit(cache=True, error_model="numpy")
def _inside(fence: tuple, radius_m: float, altitude_m: float) -> bool:
    """Inside the geofence: within the cylinder, under the ceiling, above a floor over 0."""
    return radius_m <= fence[0] and altitude_m <= fence[1] and (fence[2] <= 0.0 or altitude_m >= fence[2])


@njit(cache=True, error_model="numpy")
def _within_nominal(fence: tuple, radius_m: float, altitude_m: float) -> bool:
    """Within the nominal cone (the geofence itself tested apart)."""
    return radius_m <= fence[4] + (altitude_m if altitude_m > 0.0 else 0.0) * fence[5]


@njit(cache=True, error_model="numpy")
def _within_critical(fence: tuple, apex_m: float, max_radius_m: float) -> bool:
    """An unpowered path of this apex and largest radius stays inside the fence less its margin."""
    return apex_m <= fence[1] - fence[3] and max_radius_m <= fence[0] - fence[3]


@njit(cache=True, error_model="numpy")
def classify(fence: tuple, pn: float, pe: float, pd: float, vn: float, ve: float, vd: float,
             wn: float = 0.0, we: float = 0.0):
    """(inside, inside_critical, inside_nominal, radius, altitude, apex, max radius, fall time) of
    one NED state in a horizontal wind (wn, we) m/s; ``fence`` is ``Geofence.constants``. Plain
    floats in and out, compiled (as are the path functions above), so one source serves ``check``,
    the track check and the compiled closed loop (zgtool.sim.kernel)."""
    g, k_climb, k_fall, c_h = fence[6:10]
    alt = -pd
    rad = math.hypot(pn, pe)
    inside = _inside(fence, rad, alt)
    apex, r_max, t_fall = predict_path(pn, pe, alt, vn, ve, -vd, k_climb, k_fall, c_h, g, wn, we)
    critical = inside and _within_critical(fence, apex, r_max)
    nominal = inside and _within_nominal(fence, rad, alt)
    return inside, critical, nominal, rad, alt, apex, r_max, t_fall


@njit(cache=True, error_model="numpy")
def surely_critical(fence: tuple, radius_m: float, altitude_m: float, vn: float, ve: float, vd: float,
                    wn: float = 0.0, we: float = 0.0) -> bool:
    """True if bounds that need no transcendental function show the unpowered path from this
    state (inside the geofence) within the critical volume's margins; False: undecided, make the
    prediction. Each bound over-estimates ``predict_path`` (module doc's closed forms):

    * apex: h + w0^2/(2g), since ln(1 + x) <= x (drag only lowers the apex);
    * time to the ground: w0/g for the climb (atan z <= z), and for a fall of H from rest
      sqrt(k/g) (H + ln 2/k): the distance fallen is ln(cosh(q t))/k >= (q t - ln 2)/k; a
      downward start never lands later (the ODEs' solutions stay ordered);
    * radius: r0 + T max(|W| + |u|, |v|), since the air-relative drift ln(1 + c u0 T)/c <= u0 T
      and the tangents' meeting point a* <= T/2; L1 norms bound the speeds.
    A relative 1e-9 (and 1 nm) above each covers the closed forms' rounding."""
    g, k_fall = fence[6], fence[8]
    if k_fall <= 0.0:
        return False
    h = altitude_m if altitude_m > 0.0 else 0.0
    w0 = -vd if vd < 0.0 else 0.0
    apex = h + w0 * w0 / (2.0 * g)
    time_s = w0 / g + math.sqrt(k_fall / g) * (apex + _LN2 / k_fall)
    wind = abs(wn) + abs(we)
    speed = max(wind + abs(vn - wn) + abs(ve - we), abs(vn) + abs(ve))
    r_max = radius_m + time_s * speed
    return _within_critical(fence, apex * _SLACK + 1e-9, r_max * _SLACK + 1e-9)


@njit(cache=True, error_model="numpy")
def critical_and_nominal(fence: tuple, pn: float, pe: float, pd: float, vn: float, ve: float, vd: float,
                         wn: float = 0.0, we: float = 0.0) -> tuple[bool, bool]:
    """``classify``'s (inside_critical, inside_nominal), the path predicted only where
    ``surely_critical`` cannot decide: the compiled loop's test at every step (tested equal)."""
    g, k_climb, k_fall, c_h = fence[6:10]
    alt = -pd
    rad = math.hypot(pn, pe)
    inside = _inside(fence, rad, alt)
    nominal = inside and _within_nominal(fence, rad, alt)
    if not inside or surely_critical(fence, rad, alt, vn, ve, vd, wn, we):
        return inside, nominal
    apex, r_max, _ = predict_path(pn, pe, alt, vn, ve, -vd, k_climb, k_fall, c_h, g, wn, we)
    return _within_critical(fence, apex, r_max), nominal


@dataclass(frozen=True, slots=True)
class GeofenceStatus:
    inside_geofence: bool
    inside_critical: bool     #: cutting power now keeps the vehicle inside the geofence
    inside_nominal: bool
    action: str               #: "none", "abort" (nominal breach) or "terminate" (critical breach)
    radius_m: float
    altitude_m: float
    predicted_apex_m: float          #: of the unpowered path from here
    predicted_max_radius_m: float    #: of the unpowered path from here, to the ground
    predicted_fall_time_s: float     #: until the unpowered path reaches the ground

    def to_dict(self) -> dict:
        return {f: getattr(self, f) for f in self.__slots__}


@dataclass(frozen=True)
class GeofenceTrack:
    """A whole flight against the fence (SPEC ``geofence`` keys: inside, max_radius_m, max_altitude_m)."""

    inside: bool
    max_radius_m: float
    max_altitude_m: float
    first_geofence_breach_s: float | None
    first_critical_breach_s: float | None
    first_nominal_breach_s: float | None

    def to_dict(self) -> dict:
        return {"inside": self.inside, "max_radius_m": self.max_radius_m, "max_altitude_m": self.max_altitude_m,
                "first_geofence_breach_s": self.first_geofence_breach_s,
                "first_critical_breach_s": self.first_critical_breach_s,
                "first_nominal_breach_s": self.first_nominal_breach_s}


class Geofence:
    """The vehicle's layered geofence; ``check`` runs at the controller rate on plain floats."""

    def __init__(self, vehicle, *, margin_m: float = 0.0,
                 density_range_kg_m3: tuple[float, float] | None = None, g: float = G0,
                 drag_uncertainty: float = 0.0):
        fence, air = vehicle.geofence, vehicle.airframe
        if not margin_m >= 0.0 or margin_m >= fence.radius_m:
            raise ZgtoolError(f"geofence: margin_m must be in [0, radius_m), got {margin_m}")
        if density_range_kg_m3 is None:
            density_range_kg_m3 = (float(isa_density(fence.ceiling_m)), float(isa_density(0.0)))
        rho_min, rho_max = density_range_kg_m3
        if not 0.0 <= rho_min <= rho_max:
            raise ZgtoolError(f"geofence: density range needs 0 <= min <= max, got {density_range_kg_m3}")
        self.radius_m, self.ceiling_m, self.floor_m = fence.radius_m, fence.ceiling_m, fence.floor_m
        self.margin_m = float(margin_m)
        self.cone_base_radius_m = fence.nominal_cone_base_radius_m
        self.cone_slope = math.tan(math.radians(fence.nominal_cone_half_angle_deg))
        self.g = g
        if not 0.0 <= drag_uncertainty < 1.0:
            raise ZgtoolError(f"geofence: drag_uncertainty must be in [0, 1), got {drag_uncertainty}")
        # A drag coefficient known to +-u is bounded the same way as the density: the low end for
        # the climb and the horizontal drag, the high end for the fall (each over-estimates).
        lo, hi = 1.0 - drag_uncertainty, 1.0 + drag_uncertainty
        per_mass = 0.5 / air.mass_kg
        self.k_climb = lo * rho_min * air.drag_coefficient * air.planform_area_m2 * per_mass   # 1/m
        self.k_fall = hi * rho_max * air.drag_coefficient * air.planform_area_m2 * per_mass
        self.c_horizontal = lo * rho_min * air.lateral_drag_area_m2 * per_mass

    @property
    def constants(self) -> tuple:
        """The fence's floats in ``classify``'s order."""
        return (self.radius_m, self.ceiling_m, self.floor_m, self.margin_m, self.cone_base_radius_m, self.cone_slope,
                self.g, self.k_climb, self.k_fall, self.c_horizontal)

    def predict(self, pos_n: float, pos_e: float, altitude_m: float, vel_n: float, vel_e: float,
                climb_mps: float, wind_ne_mps: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float, float]:
        """(apex_m, max_radius_m, fall_time_s) of the unpowered path from this state in a wind (N, E)."""
        return predict_path(pos_n, pos_e, altitude_m, vel_n, vel_e, climb_mps, self.k_climb, self.k_fall,
                            self.c_horizontal, self.g, float(wind_ne_mps[0]), float(wind_ne_mps[1]))

    def check(self, pos_ned, vel_ned, wind_ne_mps: tuple[float, float] = (0.0, 0.0)) -> GeofenceStatus:
        """Classify one state (NED position in m and velocity in m/s, origin under the launch point)
        in a horizontal wind (N, E) m/s: the flight computer gives its estimate."""
        inside, critical, nominal, r, alt, apex, r_max, t_fall = classify(
            self.constants, float(pos_ned[0]), float(pos_ned[1]), float(pos_ned[2]),  # numpy in, plain bools out
            float(vel_ned[0]), float(vel_ned[1]), float(vel_ned[2]), float(wind_ne_mps[0]), float(wind_ne_mps[1]))
        action = "terminate" if not critical else ("abort" if not nominal else "none")
        return GeofenceStatus(inside, critical, nominal, action, r, alt, apex, r_max, t_fall)

    def evaluate_track(self, t_s, pos_ned, vel_ned, wind_ne_mps: tuple[float, float] = (0.0, 0.0)) -> GeofenceTrack:
        """Check every sample of a flight: t_s (N,), positions and velocities (N, 3), in one
        horizontal wind (N, E) m/s over the whole flight (default calm: a log does not carry the
        flight computer's estimate, which also changes while it is made in the hover)."""
        t = np.asarray(t_s, dtype=float)
        pos = np.asarray(pos_ned, dtype=float)
        vel = np.asarray(vel_ned, dtype=float)
        if t.ndim != 1 or pos.shape != (t.size, 3) or vel.shape != (t.size, 3) or t.size == 0:
            raise ZgtoolError(f"geofence: needs t_s (N,), pos_ned and vel_ned (N, 3); got {t.shape}, "
                              f"{pos.shape}, {vel.shape}")
        bad = ~(np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1))
        if bad.any():
            raise ZgtoolError(f"geofence: non-finite position or velocity in row {int(np.argmax(bad))}")
        wn, we = float(wind_ne_mps[0]), float(wind_ne_mps[1])
        if not (math.isfinite(wn) and math.isfinite(we)):
            raise ZgtoolError(f"geofence: non-finite wind {wind_ne_mps}")
        first = _first_breaches_k(self.constants, pos, vel, wn, we)
        when = [None if i < 0 else float(t[i]) for i in first]
        return GeofenceTrack(when[0] is None, *_extent(pos), when[0], when[1], when[2])

    def track_extent(self, pos_ned) -> tuple[bool, float, float]:
        """(inside the geofence throughout, max radius m, max altitude m) of a track of NED
        positions: evaluate_track's first answers without its critical and nominal predictions
        (all a Monte Carlo row keeps, at a fifth of the cost)."""
        pos = np.asarray(pos_ned, dtype=float)
        return _first_exit_k(self.constants, pos) < 0, *_extent(pos)


def _extent(pos: np.ndarray) -> tuple[float, float]:
    return float(np.hypot(pos[:, 0], pos[:, 1]).max()), float((-pos[:, 2]).max())


@njit(cache=True, error_model="numpy")
def _first_exit_k(fence, pos):
    """Index of the first position outside the geofence (-1: none)."""
    for i in range(pos.shape[0]):
        if not _inside(fence, math.hypot(pos[i, 0], pos[i, 1]), -pos[i, 2]):
            return i
    return -1


@njit(cache=True, error_model="numpy")
def _first_breaches_k(fence, pos, vel, wn, we):
    """Index of the first sample outside the geofence, the critical and the nominal volume (-1: none)."""
    first = np.full(3, -1)
    for i in range(pos.shape[0]):
        inside, critical, nominal = classify(fence, pos[i, 0], pos[i, 1], pos[i, 2], vel[i, 0], vel[i, 1],
                                             vel[i, 2], wn, we)[:3]
        for j, ok in enumerate((inside, critical, nominal)):
            if not ok and first[j] < 0:
                first[j] = i
    return first
