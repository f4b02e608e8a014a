"""The drift's plan: how far and how long the coast may drift with the air mass inside the
nominal cone (zgtool.safety.geofence), what the flight computer's boost caps its drift by and
its early braking checks against (zgtool.flight.flight_computer)."""

from __future__ import annotations

import math

from zgtool.constants import G0

#: Kept inside the nominal cone by the drift's plan and its early braking (m): the early
#: braking already looks BRAKE_RESPONSE_S ahead. 1 m (the critical test's margin, which it was)
#: braked gusty runs whose drift ran a few cm/s over the plan 0.3-0.7 s before the window's end:
#: 96 / 92.5 / 94 % of the nominal Monte Carlo held 4 s (seeds 1-3), 97 / 95 / 95.5 % at 0.5 m,
#: with no nominal run aborted (a nominal-volume breach) at either.
CONE_MARGIN_M = 0.5
#: Time (s) an early braking takes to start steering back: the angle loop's rise time (0.32 s,
#: `zgtool tune`) and the lateral loop's first step, counted in the drift's room.
BRAKE_RESPONSE_S = 0.5
#: The drift's plan and its early braking keep the required window this much longer at each end
#: (s): the report's 5 Hz zero-phase low-pass spreads a braking's onset back into the coast (a
#: 3 g step through the servo lag crosses 1e-3 g 0.43 s early under the score's filter), so a
#: braking 0.4 s past the window's end cut the scored window to 3.8-3.95 s (measured).
WINDOW_MARGIN_S = 0.6
#: Share of the nominal cone's room at the hover altitude (cone_room_m) the hover moves upwind
#: by, times the drift's fraction. The whole room gave 96.5 / 94 / 97 % of the nominal Monte
#: Carlo's runs 4 s under 1e-3 g (seeds 1-3, before the 0.15 s lead and the 0.5 m cone margin;
#: half: 94.5 / 92.5 / 93), and one faulted run of 600 left the geofence (seed 2, run 43, 27 m: a
#: servo stuck in the hold after an early braking, 8 m downwind at 83 m, cut, and the tumbling
#: body glided past what the critical volume's ballistic fall allows). That glide takes about
#: one faulted run in a thousand out in every configuration, this session's start included
#: (seeds 1-9), so one exit does not tell the shares apart; half is kept as the cautious one.
HOVER_UPWIND_SHARE = 0.5


def window_edge_mps(vehicle) -> float:
    """Speed (m/s) at the ends of the required window centred on the apex, WINDOW_MARGIN_S
    wider on each side: g0 (t_req / 2 + margin)."""
    return G0 * (vehicle.mission.required_duration_s / 2.0 + WINDOW_MARGIN_S)


def cone_room_m(fence, altitude_m: float) -> float:
    """The nominal cone's radius at an altitude less CONE_MARGIN_M (m)."""
    return cone_room_at_m(fence.cone_base_radius_m, fence.cone_slope, altitude_m)


def cone_room_at_m(base_radius_m: float, slope: float, altitude_m: float) -> float:
    """cone_room_m from the cone's numbers (the compiled flight computer holds them, not a fence)."""
    return base_radius_m + slope * altitude_m - CONE_MARGIN_M


def drift_room_m(vehicle, fence) -> float:
    """Room of the coast's drift with the air mass (m): the cone at the altitude where the
    required window ends, edge^2 / (2 g0) under the planned apex (past it the drift is stopped
    by an early braking, FlightComputer._drift_leaves_cone)."""
    edge = window_edge_mps(vehicle)
    return cone_room_m(fence, vehicle.mission.apex_m - edge * edge / (2.0 * G0))


def time_to_window_end_s(alt_m: float, climb_mps: float, apex_m: float, edge_mps: float,
                         boost_mps2: float) -> float:
    """Time (s) from a state of the boost to the end of the required window, plus
    BRAKE_RESPONSE_S (an early braking's tilt takes that to bite): the rest of the boost at a
    constant net acceleration a up to the coast's entry speed v_c, (v_c - w) / a, then the coast
    to the window's end, (v_c + edge) / g0. The boost from climb w at altitude h and the vacuum
    coast meet at the apex H when (v_c^2 - w^2) / (2 a) + v_c^2 / (2 g0) = H - h, so
    v_c^2 = (2 a (H - h) + w^2) g0 / (a + g0); with a the full thrust's, drag left out, v_c and
    the time come out long (the real boost is slower and enters lower), so the drift's cap is
    safe; at the coast's entry v_c is the climb and the time the coast's alone."""
    w = max(climb_mps, 0.0)
    a = max(boost_mps2, 1.0)
    v_c = max(w, math.sqrt((2.0 * a * max(apex_m - alt_m, 0.0) + w * w) * G0 / (a + G0)))
    return (v_c - w) / a + (v_c + edge_mps) / G0 + BRAKE_RESPONSE_S
