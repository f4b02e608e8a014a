"""``build_report``: the one library call behind ``zgtool report`` (everything but the HTML)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from zgtool.report.assess import FlightAssessment, assess_log, load_flight
from zgtool.report.microgravity import DEFAULT_LOWPASS_HZ, DEFAULT_MAX_GAP_S
from zgtool.errors import ZgtoolError
from zgtool.report.compare import Comparison


@dataclass(frozen=True, eq=False)
class ReportResult:
    flights: tuple[FlightAssessment, ...]

    @property
    def comparison(self) -> Comparison | None:
        return Comparison(self.flights) if len(self.flights) > 1 else None

    def to_dict(self) -> dict:
        """One flight: its SPEC section 5 keys at the top; several: ``flights`` and ``repeatability``."""
        if len(self.flights) == 1:
            return self.flights[0].to_dict()
        return self.comparison.to_dict()


def build_report(paths: Sequence[str | Path], vehicle=None, threshold_g: float | None = None,
                 lowpass_hz: float = DEFAULT_LOWPASS_HZ, required_s: float | None = None,
                 time_col: str | None = None, acc_cols: str | Sequence[str] | None = None,
                 acc_unit: str | None = None, time_unit: str | None = None,
                 max_gap_s: float = DEFAULT_MAX_GAP_S, start_s: float | None = None,
                 end_s: float | None = None) -> ReportResult:
    """Read and score every log in ``paths`` with the same options."""
    if not paths:
        raise ZgtoolError("report: no log given")
    flights = []
    for p in paths:
        log = load_flight(p, time_col=time_col, acc_cols=acc_cols, acc_unit=acc_unit, time_unit=time_unit)
        try:
            flights.append(assess_log(log, vehicle=vehicle, threshold_g=threshold_g, lowpass_hz=lowpass_hz,
                                      required_s=required_s, max_gap_s=max_gap_s, start_s=start_s, end_s=end_s))
        except ZgtoolError as exc:
            # score_flight works on arrays and names fields only; say which file it was.
            raise ZgtoolError(f"{p}: {exc}") from None
    return ReportResult(tuple(flights))
