"""Controller gains: the file `zgtool tune` writes and `zgtool simulate --gains` reads.

Units: rate loops map rate error (rad/s) to body torque (N m): kp in N m s/rad, ki in N m/rad,
kd in N m s^2/rad. Angle loops map angle error (rad) to a rate setpoint (rad/s): kp in 1/s, ki in
1/s^2, kd dimensionless. The vertical-acceleration loop maps specific-force error (m/s^2) to a
collective thrust correction per unit mass (m/s^2): kp dimensionless, ki in 1/s, kd in s.
Position loops (hold and re-centering) are fixed in ``zgtool.flight.controller``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from zgtool.errors import ZgtoolError

#: Largest gain accepted: the biggest tuned gain of the reference vehicle is ~15; 1e6 leaves room
#: for any vehicle while keeping the controller's products finite (a 1e308 gain overflows).
MAX_GAIN = 1e6
#: Filter cutoffs (Hz): above zero and, so the discrete filters stay stable at any IMU rate
#: zgtool accepts, at most this (the vehicle's Nyquist limit is checked where the rate is known).
MAX_CUTOFF_HZ = 1e4

#: The keys of the file `zgtool tune --json` writes (SPEC 5); those not read here are reports.
_TOP_KEYS = ("roll", "pitch", "yaw", "vertical_accel", "derivative_cutoff_hz", "accel_filter_hz",
             "servo_lead_hz", "observer_hz", "servo_limit_hz", "operating_points", "coast_yaw_note", "spec", "zero_g_trade")
_AXIS_KEYS = ("rate", "angle", "phase_margin_deg", "gain_margin_db", "crossover_hz", "disk_margin",
              "rise_time_s", "overshoot_pct", "settling_time_s", "loops")
_VERTICAL_KEYS = ("kp", "ki", "kd", "loop", "ramp_error_per_mps3_s")
_PID_KEYS = ("kp", "ki", "kd")


def _shown(value) -> str:
    """A number as it is; anything else by its JSON type only (messages never quote file content)."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return f"{value:g}"
    return {str: "a string", list: "a list", dict: "an object", bool: "true/false"}.get(type(value), "null")


@dataclass(frozen=True)
class Pid:
    kp: float
    ki: float = 0.0
    kd: float = 0.0

    def __post_init__(self):
        for name in ("kp", "ki", "kd"):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value)
                    or not 0 <= value <= MAX_GAIN):
                raise ZgtoolError(f"gain {name}: must be a number in [0, {MAX_GAIN:g}], got {_shown(value)}")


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
    #: filter of the servo-lag compensator's lead (zgtool.flight.inversion.ServoCompensator)
    servo_lead_hz: float = 8.0
    #: bandwidth of the 0-g loop's disturbance observer; 0: no observer
    #: (zgtool.flight.controller.SpecificForceLoop)
    observer_hz: float = 0.0
    source: str = field(default="built-in", compare=False)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("source")
        return d


def _refuse_unknown(source: str, where: str, obj: dict, known) -> None:
    unknown = sorted(set(obj) - set(known))
    if unknown:
        prefix = f"{where}.{unknown[0]}" if where else unknown[0]
        raise ZgtoolError(f"{source}: field '{prefix}': unknown key; known: {', '.join(known)}")


def _pid(source: str, where: str, obj, known=_PID_KEYS) -> Pid:
    if not isinstance(obj, dict):
        raise ZgtoolError(f"{source}: field '{where}': must be an object with kp, ki, kd")
    _refuse_unknown(source, where, obj, known)
    if "kp" not in obj:
        raise ZgtoolError(f"{source}: field '{where}': needs kp (and optionally ki, kd)")
    try:
        return Pid(**{k: obj[k] for k in _PID_KEYS if k in obj})
    except ZgtoolError as exc:
        raise ZgtoolError(f"{source}: field '{where}': {exc}") from None


def _cutoff(source: str, doc: dict, key: str, zero_allowed: bool = False) -> dict:
    if key not in doc:
        return {}
    value = doc[key]
    if (isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value)
            or not (0 <= value if zero_allowed else 0 < value) or value > MAX_CUTOFF_HZ):
        low = "[0" if zero_allowed else "(0"
        raise ZgtoolError(f"{source}: field '{key}': must be a number in {low}, {MAX_CUTOFF_HZ:g}] Hz, "
                          f"got {_shown(value)}")
    return {key: float(value)}


def gains_from_mapping(doc, source: str) -> GainSet:
    """Read the gain keys of a `zgtool tune` JSON; its report keys (margins, ...) are known and
    skipped, any other key is refused (a typo must not leave a gain at its default)."""
    if not isinstance(doc, dict):
        raise ZgtoolError(f"{source}: must be a JSON object (the file `zgtool tune --json` writes), "
                          f"got {type(doc).__name__}")
    _refuse_unknown(source, "", doc, _TOP_KEYS)
    axes = {}
    for axis in ("roll", "pitch", "yaw"):
        if axis not in doc:
            raise ZgtoolError(f"{source}: field '{axis}': missing")
        table = doc[axis]
        if not isinstance(table, dict):
            raise ZgtoolError(f"{source}: field '{axis}': must be an object with rate and angle")
        _refuse_unknown(source, axis, table, _AXIS_KEYS)
        axes[axis] = AxisGains(rate=_pid(source, f"{axis}.rate", table.get("rate")),
                               angle=_pid(source, f"{axis}.angle", table.get("angle")))
    if "vertical_accel" not in doc:
        raise ZgtoolError(f"{source}: field 'vertical_accel': missing")
    vertical = _pid(source, "vertical_accel", doc["vertical_accel"], _VERTICAL_KEYS)
    extra = {**_cutoff(source, doc, "derivative_cutoff_hz"), **_cutoff(source, doc, "accel_filter_hz"),
             **_cutoff(source, doc, "servo_lead_hz"), **_cutoff(source, doc, "observer_hz", zero_allowed=True)}
    return GainSet(**axes, vertical_accel=vertical, source=source, **extra)


def load_gains(path: str | Path) -> GainSet:
    from zgtool.io.structured import read_json

    path = Path(path)
    return gains_from_mapping(read_json(path, "gains file"), str(path))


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
