"""Controller gains: the file `zgtool tune` writes and `zgtool simulate --gains` reads.

Units: rate loops map rate error (rad/s) to body torque (N m): kp in N m s/rad, ki in N m/rad,
kd in N m s^2/rad. Angle loops map angle error (rad) to a rate setpoint (rad/s): kp in 1/s, ki in
1/s^2, kd dimensionless. The vertical-acceleration loop maps specific-force error (m/s^2) to a
collective thrust correction per unit mass (m/s^2): kp dimensionless, ki in 1/s, kd in s.
Position loops (hold and re-centering) are fixed in ``zgtool.flight.controller``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from zgtool.errors import ZgtoolError


@dataclass(frozen=True)
class Pid:
    kp: float
    ki: float = 0.0
    kd: float = 0.0

    def __post_init__(self):
        for name in ("kp", "ki", "kd"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or value != value or value < 0:
                raise ZgtoolError(f"gain {name}: must be a number >= 0, got {value!r}")


@dataclass(frozen=True)
class AxisGains:
    rate: Pid
    angle: Pid


@dataclass(frozen=True)
class GainSet:
    roll: AxisGains
    pitch: AxisGains
    yaw: AxisGains
    vertical_accel: Pid
    #: derivative filter cutoff of the rate loops and the accelerometer filter of the 0-g loop
    derivative_cutoff_hz: float = 20.0
    accel_filter_hz: float = 5.0
    source: str = field(default="built-in", compare=False)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("source")
        return d


def gains_from_mapping(doc: dict, source: str) -> GainSet:
    """Read the gain keys of a `zgtool tune` JSON (other keys, e.g. margins, are ignored)."""
    def pid(where: str, obj) -> Pid:
        if not isinstance(obj, dict):
            raise ZgtoolError(f"{source}: field '{where}': must be an object with kp, ki, kd")
        try:
            return Pid(**{k: obj[k] for k in ("kp", "ki", "kd") if k in obj})
        except TypeError:
            raise ZgtoolError(f"{source}: field '{where}': needs kp (and optionally ki, kd)") from None
        except ZgtoolError as exc:
            raise ZgtoolError(f"{source}: field '{where}': {exc}") from None

    axes = {}
    for axis in ("roll", "pitch", "yaw"):
        if axis not in doc:
            raise ZgtoolError(f"{source}: field '{axis}': missing")
        axes[axis] = AxisGains(rate=pid(f"{axis}.rate", doc[axis].get("rate")),
                               angle=pid(f"{axis}.angle", doc[axis].get("angle")))
    if "vertical_accel" not in doc:
        raise ZgtoolError(f"{source}: field 'vertical_accel': missing")
    extra = {k: float(doc[k]) for k in ("derivative_cutoff_hz", "accel_filter_hz") if k in doc}
    return GainSet(**axes, vertical_accel=pid("vertical_accel", doc["vertical_accel"]), source=source, **extra)


def load_gains(path: str | Path) -> GainSet:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ZgtoolError(f"{path}: no such gains file") from None
    except json.JSONDecodeError as exc:
        raise ZgtoolError(f"{path}: not valid JSON: {exc.msg} (line {exc.lineno})") from None
    return gains_from_mapping(doc, str(path))


def loop_shaping_gains(vehicle) -> GainSet:
    """Starting gains from loop shaping on the rigid body and servo lag (used by `zgtool tune`
    as its initial guess). Rate loop: plant 1/(I s) behind the servo lag 1/(tau s + 1);
    crossover at w_c = 0.5/tau, where the lag costs 27 deg, kp = I w_c sqrt(1 + (w_c tau)^2)
    puts |L(j w_c)| = 1, the PI zero a fifth of a decade below. Angle loop: crossover at a
    quarter of the rate crossover (the usual separation of cascaded loops, e.g. Astrom & Murray,
    Feedback Systems, 2nd ed., sec. 12.5)."""
    tau = vehicle.servo.time_constant_s
    wc = 0.5 / tau
    axes = {}
    for axis, inertia in zip(("roll", "pitch", "yaw"), vehicle.airframe.inertia_kg_m2):
        kp = inertia * wc * (1.0 + (wc * tau) ** 2) ** 0.5
        axes[axis] = AxisGains(rate=Pid(kp=kp, ki=kp * wc / 5.0, kd=0.0), angle=Pid(kp=wc / 4.0))
    # 0-g loop: integral action at 4 rad/s, under the servo pole 1/tau = 13 rad/s
    return GainSet(**axes, vertical_accel=Pid(kp=0.3, ki=4.0, kd=0.0), source="loop-shaping")
