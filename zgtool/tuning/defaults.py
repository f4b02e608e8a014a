"""Which gains the simulator flies: a `zgtool tune` JSON when given, else what `zgtool tune`
gives for the vehicle in use. Tuning is deterministic, so its gains are kept per vehicle content
in this process and on disk (zgtool.io.cache): a run without --gains does not re-tune, nor
import python-control, once the vehicle has been tuned."""

from __future__ import annotations

import json
from pathlib import Path

from zgtool.control.gains import GainSet, gains_from_mapping, load_gains
from zgtool.io.cache import cached_json, content_key
from zgtool.tuning.revision import DESIGN_REVISION
from zgtool.version import __version__

#: Tuned gains per vehicle, keyed by the vehicle's content (its numbers, file paths and fitted
#: thrust curve), so a different vehicle never gets another's gains.
_CACHE: dict[str, GainSet] = {}


def resolve_gains(vehicle, gains_path: Path | None = None) -> GainSet:
    if gains_path is not None:
        return load_gains(gains_path)
    key = vehicle_key(vehicle)
    if key not in _CACHE:
        d = cached_json("gains", key, lambda: _tuned_dict(vehicle))
        _CACHE[key] = gains_from_mapping(d["gains"], d["source"])
    return _CACHE[key]


def vehicle_key(vehicle) -> str:
    """Content hash of everything tuning reads: the vehicle's numbers and its fitted curve."""
    curve = vehicle.thrust_curve.curve
    curve_text = "" if curve is None else json.dumps(curve.to_dict(), sort_keys=True, default=str)
    return content_key("gains", __version__, DESIGN_REVISION, repr(vehicle), curve_text)


def _tuned_dict(vehicle) -> dict:
    from zgtool.tuning.tune import tune_gains   # python-control is imported only when tuning

    gains = tune_gains(vehicle)
    return {"gains": gains.to_dict(), "source": gains.source}
