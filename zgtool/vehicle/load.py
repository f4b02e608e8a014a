"""Read a vehicle TOML file (SPEC section 3) into a validated ``Vehicle``, once."""

from __future__ import annotations

import dataclasses
import typing
from importlib import resources
from pathlib import Path

from zgtool.errors import ZgtoolError
from zgtool.io.structured import read_toml
from zgtool.models.thrust_curve import ThrustCurveFit
from zgtool.sysid.thrust import fit_stand_file_cached
from zgtool.vehicle.params import (Airframe, Geofence, Imu, Mission, PayloadAccelerometer, Rotor, Servo,
                                   ThrustCurveSpec, Vehicle)

_SECTIONS = {
    "airframe": Airframe, "rotor": Rotor, "servo": Servo, "thrust_curve": ThrustCurveSpec,
    "imu": Imu, "mission": Mission, "geofence": Geofence,
}
#: Sections a vehicle file may leave out (SPEC 3).
_OPTIONAL_SECTIONS = {"payload_accelerometer": PayloadAccelerometer}

#: Effect names of SPEC section 5 that a vehicle file may switch on.
KNOWN_EFFECTS = ("rotor_inflow", "ground_effect", "body_drag", "rotor_speed_droop", "servo_lag",
                 "servo_deadband", "actuator_delay", "accel_bias")

_PATH_KEYS = ("stand_csv", "fit_json")

#: [effects.NAME] parameter -> (lo, hi): generous physical bounds that keep the plant's arithmetic
#: finite (the parameters' meaning and defaults: zgtool.dynamics.effects.EFFECT_PARAMETERS).
EFFECT_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "rotor_inflow": {"climb_slope_n_per_mps": (-1e3, 1e3), "vortex_ring_loss": (0.0, 1.0)},
    "ground_effect": {"strength": (0.0, 10.0)},
    "body_drag": {"drag_coefficient_factor": (0.0, 100.0), "lateral_drag_factor": (0.0, 100.0)},
    "rotor_speed_droop": {"fraction_per_kj": (0.0, 1.0)},
    "servo_lag": {"time_constant_s": (1e-4, 100.0)},
    "servo_deadband": {"deadband_us": (0.0, 1e4)},
    "actuator_delay": {"delay_s": (0.0, 10.0)},
    "accel_bias": {f"bias_{axis}_mps2": (-1e3, 1e3) for axis in "xyz"},
}


def reference_vehicle_path() -> Path:
    """The TOML of the built-in reference vehicle, shipped inside the package."""
    return Path(str(resources.files("zgtool.vehicle") / "reference" / "vehicle.toml"))


def load_vehicle(path: str | Path | None = None) -> Vehicle:
    """Load and validate a vehicle file; ``None`` gives the built-in reference vehicle."""
    builtin = path is None
    path = reference_vehicle_path() if builtin else Path(path)
    doc = read_toml(path, "vehicle file")
    try:
        return vehicle_from_mapping(doc, base_dir=path.parent,
                                    source="<built-in reference vehicle>" if builtin else str(path))
    except ZgtoolError as exc:
        raise ZgtoolError(f"{path}: {exc}") from None


def vehicle_from_mapping(doc: dict, base_dir: Path, source: str) -> Vehicle:
    unknown = sorted(set(doc) - set(_SECTIONS) - set(_OPTIONAL_SECTIONS) - {"effects"})
    if unknown:
        known = ", ".join([*_SECTIONS, *_OPTIONAL_SECTIONS, "effects"])
        raise ZgtoolError(f"unknown section [{unknown[0]}]; known: {known}")
    sections = {}
    for name, cls in _SECTIONS.items():
        if name not in doc:
            raise ZgtoolError(f"missing section [{name}]")
        sections[name] = _build_section(name, cls, doc[name], base_dir)
    sections["thrust_curve"] = resolve_thrust_curve(sections["thrust_curve"])
    for name, cls in _OPTIONAL_SECTIONS.items():
        if name in doc:
            sections[name] = _build_section(name, cls, doc[name], base_dir)
    effects = _effects(doc.get("effects", {}))
    return Vehicle(**sections, effects=effects, source=source)


def resolve_thrust_curve(spec: ThrustCurveSpec) -> ThrustCurveSpec:
    """The spec with its fitted curve: read from ``fit_json``, or the stand CSV fitted (once per
    file content, zgtool.sysid.thrust.fit_stand_file_cached)."""
    if spec.curve is not None:
        return spec
    if spec.fit_json is not None:
        try:
            curve = ThrustCurveFit.from_json(spec.fit_json)
        except (UnicodeDecodeError, RecursionError, ValueError, TypeError, KeyError, AttributeError) as exc:
            raise ZgtoolError(f"[thrust_curve] fit_json: {spec.fit_json}: not a fit file written by "
                              f"`zgtool sysid thrust --fit-out` ({type(exc).__name__})") from None
    else:
        curve = fit_stand_file_cached(spec.stand_csv)
    return dataclasses.replace(spec, curve=curve)


def _build_section(section: str, cls, table, base_dir: Path):
    if not isinstance(table, dict):
        raise ZgtoolError(f"[{section}] must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("resolved")}
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ZgtoolError(f"[{section}] {unknown[0]}: unknown key; known: {', '.join(fields)}")
    kwargs = {}
    for name, fld in fields.items():
        if name not in table:
            if fld.default is dataclasses.MISSING and fld.default_factory is dataclasses.MISSING:
                raise ZgtoolError(f"[{section}] {name}: missing key")
            continue
        kwargs[name] = _coerce(section, name, hints[name], table[name], base_dir)
    return cls(**kwargs)


def _coerce(section: str, name: str, hint, value, base_dir: Path):
    where = f"[{section}] {name}"
    if name in _PATH_KEYS:
        if not isinstance(value, str):
            raise ZgtoolError(f"{where}: must be a path string, got {type(value).__name__}")
        if "\x00" in value:
            raise ZgtoolError(f"{where}: the path holds a NUL character")
        path = (base_dir / value).resolve()
        if not path.is_file():
            raise ZgtoolError(f"{where}: file {path} does not exist")
        return path
    if hint is bool:
        if not isinstance(value, bool):
            raise ZgtoolError(f"{where}: must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ZgtoolError(f"{where}: must be an integer, got {value!r}")
        return value
    if hint is float:
        return _number(where, value)
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list) or len(value) != len(args):
            raise ZgtoolError(f"{where}: must be a list of {len(args)} numbers, got {value!r}")
        if args[0] is int:
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
                raise ZgtoolError(f"{where}: must be integers, got {value!r}")
            return tuple(value)
        return tuple(_number(where, v) for v in value)
    raise ZgtoolError(f"{where}: unsupported type")  # schema bug, not user input


def _number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ZgtoolError(f"{where}: must be a number, got {value!r}")
    value = float(value)
    if value != value or value in (float("inf"), float("-inf")):
        raise ZgtoolError(f"{where}: must be finite, got {value}")
    return value


def _effects(table) -> dict:
    if not isinstance(table, dict):
        raise ZgtoolError("[effects] must be a table of tables")
    out = {}
    for name, params in table.items():
        if name not in KNOWN_EFFECTS:
            raise ZgtoolError(f"[effects.{name}]: unknown effect; known: {', '.join(KNOWN_EFFECTS)}")
        if not isinstance(params, dict):
            raise ZgtoolError(f"[effects.{name}] must be a table of parameters")
        out[name] = {k: _effect_number(name, k, v) for k, v in params.items()}
    return out


def _effect_number(effect: str, key: str, value) -> float:
    where = f"[effects.{effect}] {key}"
    ranges = EFFECT_RANGES[effect]
    if key not in ranges:
        raise ZgtoolError(f"{where}: unknown parameter; known: {', '.join(ranges)}")
    value = _number(where, value)
    lo, hi = ranges[key]
    if not lo <= value <= hi:
        raise ZgtoolError(f"{where}: must be in [{lo:g}, {hi:g}], got {value:g}")
    return value
