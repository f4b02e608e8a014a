"""A flight's microgravity assessment: the score plus what a report adds around it (the vehicle's
noise floor, one-third-octave bands of the longest window), from any log zgtool reads.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from zgtool.report.microgravity import (DEFAULT_LOWPASS_HZ, MicrogravityScore, noise_floor_from_density,
                                          score_flight)
from zgtool.report.spectra import BandSpectrum, band_rms
from zgtool.report.transients import window_slice
from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import ACC, FlightLog


@dataclass(frozen=True, eq=False)
class FlightAssessment:
    source: str
    score: MicrogravityScore
    bands: BandSpectrum | None
    noise_floor_vehicle_g: float | None
    vehicle_source: str | None
    log_format: str

    def to_dict(self) -> dict:
        return {**self.score.to_dict(), "source": self.source, "log_format": self.log_format,
                "noise_floor_vehicle_g": self.noise_floor_vehicle_g, "vehicle": self.vehicle_source,
                "one_third_octave": None if self.bands is None else self.bands.to_dict()}


def load_flight(path: str | Path, time_col: str | None = None, acc_cols: Sequence[str] | str | None = None,
                acc_unit: str | None = None) -> FlightLog:
    """A SPEC 4.1 CSV or ULog through ``zgtool.io.read_log``, or a foreign accelerometer table
    when any of ``time_col``, ``acc_cols``, ``acc_unit`` is given."""
    from zgtool.io import read_log
    from zgtool.io.foreign_accel import read_foreign_accel

    path = Path(path)
    if time_col is not None or acc_cols is not None or acc_unit is not None:
        return read_foreign_accel(path, time_col, acc_cols, acc_unit or "mps2")
    try:
        log = read_log(path)
    except ZgtoolError as exc:
        if path.suffix.lower() == ".ulg" or not path.is_file():
            raise
        raise ZgtoolError(f"{exc} (for a foreign accelerometer table give --time-col, --acc-cols "
                          "and --acc-unit)") from None
    log.require("report")
    return log


def assess_log(log: FlightLog, vehicle=None, threshold_g: float | None = None,
               lowpass_hz: float = DEFAULT_LOWPASS_HZ, required_s: float | None = None,
               noise_floor_g: float | None = None) -> FlightAssessment:
    """Score ``log``; thresholds and durations default to the vehicle's mission (reference vehicle)."""
    if vehicle is None:
        from zgtool.vehicle import load_vehicle

        vehicle = load_vehicle(None)
    threshold_g = vehicle.mission.microgravity_threshold_g if threshold_g is None else threshold_g
    required_s = vehicle.mission.required_duration_s if required_s is None else required_s
    score = score_flight(log.t_s, log.stack(ACC), threshold_g=threshold_g, lowpass_hz=lowpass_hz,
                         required_s=required_s, noise_floor_g=noise_floor_g, mode=log.mode)
    bands = None
    if score.longest_window is not None:
        sig = score.signals
        t = sig.t_s
        i0, i1 = (int(np.searchsorted(t, w)) for w in score.longest_window)
        sl = window_slice(sig.level_g, score.threshold_g, i0, i1)
        # The floor is the level white noise reads over the filter's noise bandwidth: as a density
        # (RSS of the three axes) it is floor / sqrt(ENBW).
        density = score.noise_floor_g / np.sqrt(score.filter_enbw_hz)
        bands = band_rms(sig.raw_mps2[sl], score.sample_rate_hz, noise_density_rss_g_rthz=density)
    floor_v = noise_floor_from_density(vehicle.imu.accel_noise_density_mps2_rthz, score.lowpass_hz,
                                       score.sample_rate_hz)
    return FlightAssessment(source=log.source, score=score, bands=bands, noise_floor_vehicle_g=floor_v,
                            vehicle_source=str(getattr(vehicle, "source", "reference")),
                            log_format=str(log.meta.get("format", "unknown")))
