"""A flight's microgravity assessment: the score plus what a report adds around it (the vehicle's
noise floor, one-third-octave bands of the longest window), from any log zgtool reads.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from zgtool.report.microgravity import (DEFAULT_LOWPASS_HZ, DEFAULT_MAX_GAP_S, MicrogravityScore,
                                          noise_floor_from_density, score_flight, validate_samples)
from zgtool.report.sanity import (ACC_NAME_UNITS, ACC_UNIT_TO_MPS2, TIME_NAME_UNITS, TIME_UNIT_TO_S,
                                  accelerometer_problem, resolve_acc_unit, resolve_time_unit, stated_unit)
from zgtool.report.spectra import BandSpectrum, band_rms
from zgtool.report.transients import window_slice
from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import ACC, PAYLOAD_ACC, FlightLog


#: The channels a report reads from a log (the payload accelerometer is scored when present).
REPORT_CHANNELS = ACC + PAYLOAD_ACC


@dataclass(frozen=True, eq=False)
class FlightAssessment:
    source: str
    score: MicrogravityScore
    bands: BandSpectrum | None
    noise_floor_vehicle_g: float | None
    vehicle_source: str | None
    log_format: str
    notes: tuple[str, ...] = ()     # warnings on units and the sensor, printed after the result
    accelerometer: str = "imu"      # which sensor was scored: "payload" (payload_acc_*) or "imu" (acc_*)

    def to_dict(self) -> dict:
        return {**self.score.to_dict(), "source": self.source, "log_format": self.log_format,
                "accelerometer": self.accelerometer,
                "warnings": list(self.notes),
                "noise_floor_vehicle_g": self.noise_floor_vehicle_g, "vehicle": self.vehicle_source,
                "one_third_octave": None if self.bands is None else self.bands.to_dict()}

    def to_pandas(self):
        """The conditioned signals behind the score: time, level (g) and the filtered axes."""
        import pandas as pd

        sig = self.score.signals
        return pd.DataFrame({"t_s": sig.t_s, "level_g": sig.level_g})

    def plot(self):
        """The level against time with the windows and the threshold, as a matplotlib Figure
        (built without pyplot); every figure of the report page: ``report.plots.flight_figures``."""
        from zgtool.report.plots import level_figure

        return level_figure(self)


def load_flight(path: str | Path, time_col: str | None = None, acc_cols: Sequence[str] | str | None = None,
                acc_unit: str | None = None, time_unit: str | None = None) -> FlightLog:
    """A SPEC 4.1 CSV or ULog through ``zgtool.io.read_log``, or a foreign accelerometer table
    when any of ``time_col``, ``acc_cols``, ``acc_unit``, ``time_unit`` is given; units checked
    against the data (:mod:`zgtool.report.sanity`), what was found in ``meta['unit_notes']``."""
    from zgtool.io import read_log

    path = Path(path)
    if any(x is not None for x in (time_col, acc_cols, acc_unit, time_unit)):
        return _load_foreign(path, time_col, acc_cols, acc_unit, time_unit)
    try:
        log = read_log(path, columns=REPORT_CHANNELS)
    except ZgtoolError as exc:
        if path.suffix.lower() == ".ulg" or not path.is_file():
            raise
        raise ZgtoolError(f"{exc} (for a foreign accelerometer table give --time-col, --acc-cols "
                          "and --acc-unit)") from None
    log.require("report")
    try:
        acc = log.stack(ACC)
        validate_samples(log.t_s, acc)
        who = "named t_s" if log.meta.get("format") == "csv" else "the log's timestamps"
        notes = [resolve_time_unit(log.t_s, "s", who, "t_s")[1],
                 resolve_acc_unit(log.t_s, acc, "mps2", "the SI channel names", ACC[0])[1]]
    except ZgtoolError as exc:
        raise ZgtoolError(f"{log.source}: {exc}") from None
    return _with_notes(log, notes)


def _load_foreign(path: Path, time_col, acc_cols, acc_unit, time_unit) -> FlightLog:
    """Read the table in its own numbers, then settle both units against names and data."""
    from zgtool.io.foreign_accel import read_foreign_accel

    raw = read_foreign_accel(path, time_col, acc_cols, "mps2")
    tcol = str(raw.meta.get("time_col", time_col or "1"))
    acols = [str(c) for c in raw.meta.get("acc_cols", ACC)]
    try:
        validate_samples(raw.t_s, raw.stack(ACC), max_abs=np.inf)    # in file units: range checked once scaled
        t_stated = stated_unit(time_unit, "--time-unit", [tcol], TIME_NAME_UNITS)
        t_unit, t_note = resolve_time_unit(raw.t_s, *t_stated, tcol)
        acc_raw = raw.stack(ACC)
        a_unit, a_note = resolve_acc_unit(raw.t_s * TIME_UNIT_TO_S[t_unit], acc_raw,
                                          *stated_unit(acc_unit, "--acc-unit", acols, ACC_NAME_UNITS), acols[0])
    except ZgtoolError as exc:
        raise ZgtoolError(f"{path}: {exc}") from None
    scale = ACC_UNIT_TO_MPS2[a_unit]
    log = FlightLog(raw.t_s * TIME_UNIT_TO_S[t_unit], {n: raw[n] * scale for n in ACC}, None, source=raw.source,
                    meta={**raw.meta, "acc_unit": a_unit, "time_unit": t_unit})
    return _with_notes(log, [t_note, a_note])


def _with_notes(log: FlightLog, notes) -> FlightLog:
    notes = tuple(n for n in notes if n)
    if not notes:
        return log
    return FlightLog(log.t_s, dict(log.channels), log.mode, log.source,     # read-only already: shared
                     {**log.meta, "unit_notes": tuple(log.meta.get("unit_notes", ())) + notes}, copy=False)


def assess_log(log: FlightLog, vehicle=None, threshold_g: float | None = None,
               lowpass_hz: float = DEFAULT_LOWPASS_HZ, required_s: float | None = None,
               noise_floor_g: float | None = None, max_gap_s: float = DEFAULT_MAX_GAP_S,
               start_s: float | None = None, end_s: float | None = None) -> FlightAssessment:
    """Score ``log`` (between ``start_s`` and ``end_s`` when given); thresholds and durations
    default to the vehicle's mission (reference vehicle). The accelerometer is checked first
    (:func:`accelerometer_problem`): one that cannot verify a level makes the verdict NOT VERIFIABLE."""
    if vehicle is None:
        from zgtool.vehicle import load_vehicle

        vehicle = load_vehicle(None)
    threshold_g = vehicle.mission.microgravity_threshold_g if threshold_g is None else threshold_g
    required_s = vehicle.mission.required_duration_s if required_s is None else required_s
    channels, density = scored_accelerometer(log, vehicle)
    whole = log.stack(channels)
    validate_samples(log.t_s, whole)
    # The sensor is judged on the whole log: a slice inside a coast holds no rest to check it by.
    problem = accelerometer_problem(log.t_s, whole, channels)
    sliced = _time_slice(log, start_s, end_s)
    acc, log = (whole, log) if sliced is log else (sliced.stack(channels), sliced)
    score = score_flight(log.t_s, acc, threshold_g=threshold_g, lowpass_hz=lowpass_hz,
                         required_s=required_s, noise_floor_g=noise_floor_g, mode=log.mode,
                         max_gap_s=max_gap_s, unverifiable=problem)
    notes = tuple(log.meta.get("unit_notes", ())) + ((f"accelerometer: {problem}",) if problem else ())
    return FlightAssessment(source=log.source, score=score, bands=_bands(score),
                            noise_floor_vehicle_g=None if density is None else noise_floor_from_density(
                                density, score.lowpass_hz, score.sample_rate_hz),
                            accelerometer="payload" if channels == PAYLOAD_ACC else "imu",
                            vehicle_source=str(getattr(vehicle, "source", "reference")),
                            log_format=str(log.meta.get("format", "unknown")), notes=notes)


def scored_accelerometer(log: FlightLog, vehicle) -> tuple[tuple[str, ...], float | None]:
    """The channels the report scores and their sensor's noise density (m/s^2/rtHz): the payload
    accelerometer when the log carries it (SPEC 4.1: it is the sensor an experiment flies with),
    else the IMU's ``acc_*``. The density is None when the vehicle does not describe the sensor."""
    if all(c in log for c in PAYLOAD_ACC) and any(np.isfinite(log[c]).any() for c in PAYLOAD_ACC):
        payload = getattr(vehicle, "payload_accelerometer", None)
        return PAYLOAD_ACC, None if payload is None else payload.accel_noise_density_mps2_rthz
    return ACC, vehicle.imu.accel_noise_density_mps2_rthz


def _time_slice(log: FlightLog, start_s: float | None, end_s: float | None) -> FlightLog:
    if start_s is None and end_s is None:
        return log
    lo = -np.inf if start_s is None else float(start_s)
    hi = np.inf if end_s is None else float(end_s)
    if not (np.isfinite(lo) or start_s is None) or not (np.isfinite(hi) or end_s is None) or not lo < hi:
        raise ZgtoolError(f"start_s, end_s: need finite start_s < end_s, got {start_s} and {end_s}")
    keep = (log.t_s >= lo) & (log.t_s <= hi)
    if keep.sum() < 2:
        raise ZgtoolError(f"{log.source}: field 't_s': fewer than two samples between {start_s} and {end_s} s "
                          f"(the log runs {log.t_s[0]:.6g} .. {log.t_s[-1]:.6g} s)")
    return log.slice_time(lo, hi)


def _bands(score: MicrogravityScore) -> BandSpectrum | None:
    """One-third-octave bands of the longest window."""
    if score.longest_window is None:
        return None
    sig = score.signals
    t = sig.t_s
    i0, i1 = (int(np.searchsorted(t, w)) for w in score.longest_window)
    sl = window_slice(sig.level_g, score.threshold_g, i0, i1)
    # The floor is the level white noise reads over the filter's noise bandwidth: as a density
    # (RSS of the three axes) it is floor / sqrt(ENBW).
    density = score.noise_floor_g / np.sqrt(score.filter_enbw_hz)
    return band_rms(sig.raw_mps2[sl], score.sample_rate_hz, noise_density_rss_g_rthz=density)
