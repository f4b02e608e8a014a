"""``zgtool diagnose --write-vehicle FILE``: the vehicle file with the fitted [effects.NAME] table.

The source file is re-read as TOML (the built-in reference when no ``--vehicle`` was given), the
fitted effect is merged into its ``[effects]``, paths inside it (``stand_csv``, ``fit_json``)
are made absolute so the new file works from anywhere, and the result is written atomically and
read back through ``load_vehicle`` before it is kept.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from zgtool.errors import ZgtoolError
from zgtool.io.atomic import write_text
from zgtool.io.structured import read_toml
from zgtool.vehicle.load import load_vehicle, reference_vehicle_path

_PATH_KEYS = ("stand_csv", "fit_json")


def _source_path(vehicle) -> Path:
    src = str(vehicle.source)
    return reference_vehicle_path() if src.startswith("<") else Path(src)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if not math.isfinite(float(v)):
            raise ZgtoolError(f"--write-vehicle: cannot write non-finite value {v}")
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise ZgtoolError(f"--write-vehicle: cannot write a {type(v).__name__} value")


def vehicle_toml_text(vehicle, effects: dict, note: str = "") -> str:
    """TOML text of ``vehicle``'s file with ``effects`` ({name: {param: value}}) merged in."""
    path = _source_path(vehicle)
    doc = read_toml(path, "vehicle file")
    merged = {k: dict(v) for k, v in doc.get("effects", {}).items()}
    for name, params in effects.items():
        merged.setdefault(name, {}).update({k: float(v) for k, v in params.items()})
    lines = [f"# Vehicle file written by zgtool diagnose from {path}", *(f"# {n}" for n in note.splitlines() if n)]
    for section, table in doc.items():
        if section == "effects":
            continue
        lines += ["", f"[{section}]"]
        for key, value in table.items():
            if key in _PATH_KEYS and isinstance(value, str):
                value = str((path.parent / value).resolve())
            lines.append(f"{key} = {_value(value)}")
    for name, params in merged.items():
        lines += ["", f"[effects.{name}]"] + [f"{k} = {_value(float(v))}" for k, v in params.items()]
    return "\n".join(lines) + "\n"


def write_vehicle(vehicle, effects: dict, out: Path, note: str = "") -> Path:
    text = vehicle_toml_text(vehicle, effects, note)
    doc = tomllib.loads(text)          # refuse to write what would not read back
    del doc
    write_text(Path(out), text)
    load_vehicle(out)
    return Path(out)
