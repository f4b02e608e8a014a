"""Plant-side actuators: fault specifications and the servo chain (delay, backlash, lag target,
faults). The flight computer's side of the wire is ``zgtool.flight.inversion``."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


from zgtool.errors import ParameterError, require_in_range
from zgtool.dynamics.model import VehicleModel, actuator_params
from zgtool.models.servo import play_step


class FaultKind(StrEnum):
    """What an injected servo fault does from its time on (members equal their strings)."""

    STUCK = "stuck"         #: the servo stops where it is
    RUNAWAY = "runaway"     #: the servo drives to the end of its travel
    SLOW = "slow"           #: the servo's lag is 5 times slower
    LOSS = "loss"           #: the rotor gives half its thrust


FAULT_KINDS = tuple(FaultKind)
#: Latest fault time accepted (s): a day, far past any mission's ``max_time_s``.
FAULT_TIME_MAX_S = 86400.0


@dataclass(frozen=True)
class FaultSpec:
    rotor: int      # 1..4, PX4 quad-X numbering
    kind: FaultKind
    t_s: float

    def __post_init__(self):
        if self.rotor not in (1, 2, 3, 4):
            raise ParameterError("rotor", f"must be 1..4, got {self.rotor}")
        if self.kind not in FAULT_KINDS:
            raise ParameterError({"kind": str(self.kind)}, f"must be one of {', '.join(FAULT_KINDS)}")
        object.__setattr__(self, "kind", FaultKind(self.kind))
        require_in_range("t_s", self.t_s, 0.0, FAULT_TIME_MAX_S, "s")

    def __str__(self) -> str:
        """``ROTOR:KIND@T_S``, what parse_fault reads."""
        return f"{self.rotor}:{self.kind}@{self.t_s:g}"


def parse_fault(text: str) -> FaultSpec:
    """``ROTOR:KIND@T_S``, e.g. ``2:stuck@12.5``. Refusals name the parameter ``fault``."""
    try:
        rotor, rest = text.split(":", 1)
        kind, t = rest.split("@", 1)
        return FaultSpec(int(rotor), kind.strip(), float(t))
    except ValueError:
        raise ParameterError({"fault": text}, "expected ROTOR:KIND@T_S, e.g. 2:stuck@12.5") from None
    except ParameterError as exc:
        raise ParameterError({"fault": text}, exc.render()) from None


class ServoChain:
    """Plant side: optional pure delay, backlash (play operator) of the deadband width, then the
    first-order lag (in the plant state); faults change the chain from their injection time.

    The backlash is ``zgtool.models.servo.play_step``, the servo model's play, fed one command
    at a time; the actuator's parameters are ``actuator_params`` (vehicle, effects, variant)."""

    def __init__(self, vehicle, model: VehicleModel, dt: float, faults=(), initial_us=None):
        actuator = actuator_params(vehicle, model)
        self.fixed_pitch = model.fixed_pitch
        self.inv_tau = 1.0 / actuator.time_constant_s
        self.width = actuator.deadband_us
        self.delay_steps = int(round(actuator.delay_s / dt))
        self.hi = model.max_rotor_speed_radps if model.fixed_pitch else model.command_hi_us
        start = list(initial_us) if initial_us is not None else [vehicle.servo.neutral_us] * 4
        self.backlash = start[:]
        self.queue = [tuple(start)] * self.delay_steps
        self.faults = sorted(faults, key=lambda f: f.t_s)
        self.cut = False

    def inputs(self, t: float, commands) -> tuple[list[float], list[float], list[float]]:
        """(lag targets, 1/tau, thrust scales) for the plant over the next step."""
        if self.delay_steps:
            self.queue.append(tuple(commands))
            commands = self.queue.pop(0)
        half = 0.5 * self.width
        targets, inv_tau, scale = [], [], []
        for i in range(4):
            b = self.backlash[i] = play_step(commands[i], self.backlash[i], half)
            targets.append(b)
            inv_tau.append(self.inv_tau)
            scale.append(0.0 if self.cut else 1.0)
        for f in self.faults:
            if t >= f.t_s:
                i = f.rotor - 1
                if f.kind == "stuck":
                    inv_tau[i] = 0.0
                elif f.kind == "runaway":
                    targets[i] = self.hi
                elif f.kind == "slow":
                    inv_tau[i] = self.inv_tau / 5.0
                elif f.kind == "loss":
                    scale[i] *= 0.5
        return targets, inv_tau, scale
