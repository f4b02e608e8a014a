"""Trade studies: the microgravity time against one vehicle or mission number.

A spec is ``NAME=LO:HI:N`` with NAME ``section.field`` (``airframe.mass_kg``) or, when only one
section has it, the bare field (``mass_kg``). Each point is the vehicle with that one number
replaced through ``dataclasses.replace``, so every point is validated like a loaded file.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from dataclasses import dataclass

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.sizing.result import MASS_LIMIT_KG, SizingResult, size_vehicle
from zgtool.sizing.solve import InfeasibleMission

_FORM = "expected NAME=LO:HI:N, e.g. airframe.mass_kg=5:20:16"
#: Per-point figures written to the trade-study table.
_COLUMNS = ("microgravity_time_s", "boost_end_s", "brake_start_s", "boost_end_altitude_m", "max_speed_mps",
            "static_thrust_to_weight", "coast_thrust_ok", "microgravity_time_thrust_limited_s",
            "meets_4s", "meets_5s", "mass_ok")


@dataclass(frozen=True)
class SweepSpec:
    section: str
    field: str
    values: tuple[float, ...]

    @property
    def name(self) -> str:
        return f"{self.section}.{self.field}"


def _float_fields(vehicle) -> dict[str, list[str]]:
    """section -> names of its plain float fields (the numbers that can be swept)."""
    out = {}
    for f in dataclasses.fields(vehicle):
        section = getattr(vehicle, f.name)
        if not dataclasses.is_dataclass(section):
            continue
        hints = typing.get_type_hints(type(section))
        out[f.name] = [g.name for g in dataclasses.fields(section) if hints.get(g.name) is float]
    return out


def resolve_name(vehicle, name: str) -> tuple[str, str]:
    """``section.field`` or an unambiguous bare field name -> (section, field)."""
    fields = _float_fields(vehicle)
    known = sorted(f"{s}.{f}" for s, names in fields.items() for f in names)
    close = difflib.get_close_matches(name, known + sorted({f for names in fields.values() for f in names}), n=3)
    hint = f"did you mean {' or '.join(close)}?" if close else f"known: {', '.join(known)}"
    if "." in name:
        section, _, fld = name.partition(".")
        if fld in fields.get(section, []):
            return section, fld
        raise ZgtoolError(f"--sweep: unknown number '{name}'; {hint}")
    owners = [s for s, names in fields.items() if name in names]
    if len(owners) == 1:
        return owners[0], name
    if owners:
        raise ZgtoolError(f"--sweep: '{name}' is ambiguous; use one of "
                          f"{', '.join(f'{s}.{name}' for s in owners)}")
    raise ZgtoolError(f"--sweep: unknown number '{name}'; {hint}")


def parse_sweep(spec: str, vehicle) -> SweepSpec:
    """Parse ``NAME=LO:HI:N`` (N >= 2 evenly spaced values from LO to HI inclusive)."""
    name, eq, rng = spec.partition("=")
    parts = rng.split(":")
    if not eq or not name.strip() or len(parts) != 3:
        raise ZgtoolError(f"--sweep '{spec}': {_FORM}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
        count = int(parts[2])
    except ValueError:
        raise ZgtoolError(f"--sweep '{spec}': LO and HI must be numbers and N an integer; {_FORM}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo == hi:
        raise ZgtoolError(f"--sweep '{spec}': LO and HI must be finite and different")
    if count < 2:
        raise ZgtoolError(f"--sweep '{spec}': N must be at least 2, got {count}")
    section, fld = resolve_name(vehicle, name.strip())
    return SweepSpec(section, fld, tuple(float(x) for x in np.linspace(lo, hi, count)))


def vary(vehicle, section: str, fld: str, value: float):
    """The vehicle with one number replaced; validated (ZgtoolError names the point)."""
    try:
        part = dataclasses.replace(getattr(vehicle, section), **{fld: value})
        return dataclasses.replace(vehicle, **{section: part})
    except ZgtoolError as exc:
        raise ZgtoolError(f"--sweep point {section}.{fld} = {value:g}: {exc}") from None


@dataclass(frozen=True, eq=False)
class SweepResult:
    spec: SweepSpec
    rows: tuple[dict, ...]   # one per value: the figures, or feasible False with the reason

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame([{self.spec.name: r["value"], "feasible": r["feasible"],
                              **{c: r.get(c) for c in _COLUMNS}, "reason": r.get("reason", "")}
                             for r in self.rows])

    def to_dict(self) -> dict:
        return {"name": self.spec.name, "values": list(self.spec.values), "points": list(self.rows)}

    def best(self) -> dict | None:
        ok = [r for r in self.rows if r["feasible"]]
        return max(ok, key=lambda r: r["microgravity_time_s"]) if ok else None


def run_sweep(vehicle, spec: SweepSpec, *, step_s: float = 0.01) -> SweepResult:
    """Size every point; points the vehicle cannot fly are kept, marked infeasible with the reason."""
    points = [vary(vehicle, spec.section, spec.field, value) for value in spec.values]
    rows = []
    for value, veh in zip(spec.values, points):
        try:
            figures = size_vehicle(veh, step_s=step_s).to_dict()
        except InfeasibleMission as exc:
            rows.append({"value": value, "feasible": False, "reason": str(exc),
                         **{c: None for c in _COLUMNS}, "mass_ok": veh.airframe.mass_kg <= MASS_LIMIT_KG})
            continue
        rows.append({"value": value, "feasible": True, **{c: figures[c] for c in _COLUMNS}})
    return SweepResult(spec=spec, rows=tuple(rows))


@dataclass(frozen=True, eq=False)
class SizingReport:
    """What ``zgtool size`` computes: the vehicle's sizing and, optionally, one trade study."""

    result: SizingResult
    sweep: SweepResult | None = None

    def to_dict(self) -> dict:
        out = self.result.to_dict()
        if self.sweep is not None:
            out["sweep"] = self.sweep.to_dict()
        return out

    def to_pandas(self):
        """The optimal trajectory as a table (t_s, altitude_m, speed_mps, thrust_n, phase)."""
        return self.result.to_pandas()

    def plot(self):
        """The trajectory figure (altitude, speed, thrust; phases shaded) as a matplotlib Figure;
        the sweep's figure is ``zgtool.sizing.plot.sweep_figure(report.sweep)``."""
        from zgtool.sizing.plot import trajectory_figure

        return trajectory_figure(self.result)


def size(vehicle, *, sweep: str | None = None, step_s: float = 0.01) -> SizingReport:
    """Size the vehicle; with ``sweep`` (``NAME=LO:HI:N``) also run that trade study.

    The sweep spec is checked before anything is computed, so bad input fails fast.
    """
    spec = parse_sweep(sweep, vehicle) if sweep is not None else None
    result = size_vehicle(vehicle, step_s=step_s)
    return SizingReport(result=result, sweep=run_sweep(vehicle, spec, step_s=step_s) if spec else None)
