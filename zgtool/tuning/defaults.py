"""Which gains the simulator flies: a `zgtool tune` JSON when given, else what `zgtool tune`
gives for the vehicle in use (computed once per vehicle and process)."""

from __future__ import annotations

from pathlib import Path

from zgtool.control.gains import GainSet, load_gains

#: Tuned gains per vehicle, keyed by the vehicle's full repr (its numbers and file paths), so a
#: different vehicle never gets another's gains (an id() key could be reused after collection).
_CACHE: dict[str, GainSet] = {}


def resolve_gains(vehicle, gains_path: Path | None = None) -> GainSet:
    if gains_path is not None:
        return load_gains(gains_path)
    key = repr(vehicle)
    if key not in _CACHE:
        _CACHE[key] = _tuned(vehicle)
    return _CACHE[key]


def _tuned(vehicle) -> GainSet:
    from zgtool.tuning.tune import tune_gains   # python-control is imported only when tuning

    return tune_gains(vehicle)
