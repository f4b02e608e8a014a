"""Mission state machine (seed Fig. "stateflow", "Automation"): manual -> countdown -> ascent
-> microgravity -> braking -> hold -> manual, with abort (re-centre and hold) and terminate (cut).

Transitions are computed from the model, not fixed times:
- ascent -> microgravity when the 0-g parabola from the current state, with the extra speed the
  thrust still gives while the servos settle to the coast command, reaches the planned apex;
- microgravity -> braking when the stopping distance under full thrust and the air-brake drag
  (closed form for constant deceleration plus quadratic drag) plus the servo settling distance
  reaches the park altitude;
- braking -> hold once the descent has stopped; hold -> manual once settled at the park altitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from zgtool.constants import G0
from zgtool.modes import MissionMode  # noqa: F401  (re-exported: the flight software's modes)


#: Modes the mission can be aborted from (re-centre and hold); the ground modes and the cut cannot.
ABORTABLE = frozenset({MissionMode.COUNTDOWN, MissionMode.ASCENT, MissionMode.MICROGRAVITY, MissionMode.BRAKING,
                       MissionMode.HOLD})

#: Fraction of the full collective counted on for braking (the rest is attitude headroom).
BRAKE_THRUST_FRACTION = 0.85
BRAKE_MARGIN_M = 1.0
#: The braking's thrust rises from the coast's to full over this long (s), on a smoothstep: a step
#: (through the servo lag) crossed 1e-3 g 0.43 s before the braking under the score's 5 Hz
#: zero-phase filter, a 0.3 s smoothstep 0.22 s before. The stopping distance counts its half.
BRAKE_RAMP_S = 0.3
SETTLE_TIME_S = 2.0


@dataclass(frozen=True)
class MissionPlan:
    manual_s: float
    countdown_s: float
    apex_m: float
    park_altitude_m: float
    #: servo time constant the transitions are planned for: the slowest healthy servo's
    #: (FlightComputer), so a slow one neither carries the coast over the apex nor brakes late
    servo_tau_s: float
    mass_kg: float
    max_total_thrust_n: float      # at the stand's density
    stand_density_kg_m3: float
    brake_drag_area_m2: float      # S * C_d while braking


def apex_prediction(alt_m: float, climb_mps: float, coast_speed_gain_mps: float) -> float:
    """Apex of the vacuum parabola entered after the servos settle: the climb speed plus what the
    decaying excess thrust still adds (computed by the flight computer from the servo model)."""
    v = climb_mps + max(coast_speed_gain_mps, 0.0)
    return alt_m + v * abs(v) / (2.0 * G0)


def brake_ramp(elapsed_s: float) -> float:
    """Share (0 to 1) of the braking's thrust step taken ``elapsed_s`` into it: the smoothstep
    3 x^2 - 2 x^3 of x = elapsed / BRAKE_RAMP_S, whose slope is zero at both ends."""
    x = min(max(elapsed_s / BRAKE_RAMP_S, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def stopping_distance(descent_mps: float, decel_mps2: float, drag_k_per_m: float) -> float:
    """Distance to stop a descent at speed v under constant net deceleration a0 plus drag k v^2.

    v dv/dx = -(a0 + k v^2)  =>  x = ln(1 + k v^2 / a0) / (2 k)   (k -> 0: v^2 / (2 a0)).
    """
    v2 = descent_mps * descent_mps
    if decel_mps2 <= 0.0:
        return math.inf
    if drag_k_per_m < 1e-9:
        return v2 / (2.0 * decel_mps2)
    return math.log1p(drag_k_per_m * v2 / decel_mps2) / (2.0 * drag_k_per_m)


class MissionLogic:
    def __init__(self, plan: MissionPlan):
        self.plan = plan
        self.mode = MissionMode.MANUAL
        self.entered_s = 0.0
        self.settled_since: float | None = None
        self.completed = False
        self.events: list[tuple[float, str]] = [(0.0, MissionMode.MANUAL)]

    def _enter(self, t: float, mode: MissionMode) -> None:
        self.mode = mode
        self.entered_s = t
        self.settled_since = None
        self.events.append((t, mode))

    def abort(self, t: float, reason: str) -> None:
        if self.mode in ABORTABLE:
            self._enter(t, MissionMode.ABORT)
            self.events[-1] = (t, f"abort: {reason}")

    def brake(self, t: float) -> None:
        """End the coast now (the flight computer's call: its drift would leave the nominal cone)."""
        if self.mode == MissionMode.MICROGRAVITY:
            self._enter(t, MissionMode.BRAKING)

    def terminate(self, t: float, reason: str) -> None:
        if self.mode != MissionMode.TERMINATE:
            self._enter(t, MissionMode.TERMINATE)
            self.events[-1] = (t, f"terminate: {reason}")

    def step(self, t: float, alt: float, climb: float, coast_gain: float, density: float) -> MissionMode:
        p = self.plan
        m = self.mode
        if m == MissionMode.MANUAL and not self.completed and t - self.entered_s >= p.manual_s:
            self._enter(t, MissionMode.COUNTDOWN)
        elif m == MissionMode.COUNTDOWN and t - self.entered_s >= p.countdown_s:
            self._enter(t, MissionMode.ASCENT)
        elif m == MissionMode.ASCENT and apex_prediction(alt, climb, coast_gain) >= p.apex_m:
            self._enter(t, MissionMode.MICROGRAVITY)
        elif m == MissionMode.MICROGRAVITY and climb < 0.0 and self._must_brake(alt, climb, density):
            self._enter(t, MissionMode.BRAKING)
        elif m == MissionMode.BRAKING and climb >= -0.3:
            self._enter(t, MissionMode.HOLD)
        elif m in (MissionMode.HOLD, MissionMode.ABORT):
            self._settle(t, alt, climb)
        return self.mode

    def _must_brake(self, alt: float, climb: float, density: float) -> bool:
        p = self.plan
        ratio = density / p.stand_density_kg_m3
        decel = BRAKE_THRUST_FRACTION * p.max_total_thrust_n * ratio / p.mass_kg - G0
        k = 0.5 * density * p.brake_drag_area_m2 / p.mass_kg
        dist = stopping_distance(-climb, decel, k) + (-climb) * (p.servo_tau_s + 0.5 * BRAKE_RAMP_S) + BRAKE_MARGIN_M
        return alt - dist <= p.park_altitude_m

    def _settle(self, t: float, alt: float, climb: float) -> None:
        near = abs(alt - self.plan.park_altitude_m) < 0.5 and abs(climb) < 0.3
        if not near:
            self.settled_since = None
            return
        if self.settled_since is None:
            self.settled_since = t
        elif t - self.settled_since >= SETTLE_TIME_S:
            self.completed = True
            self._enter(t, MissionMode.MANUAL)
