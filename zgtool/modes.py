"""The mission phases (SPEC 4.1 ``mode`` column): one enum for the flight software, the logs and
the report, on the bottom floor so the log readers can name it too."""

from enum import StrEnum


class MissionMode(StrEnum):
    """The mission phases. Members equal their strings, which are what logs (the CSV ``mode``
    column, zgtool's ULog topic) and JSON carry."""

    MANUAL = "manual"
    COUNTDOWN = "countdown"
    ASCENT = "ascent"
    MICROGRAVITY = "microgravity"
    BRAKING = "braking"
    HOLD = "hold"
    ABORT = "abort"
    TERMINATE = "terminate"
