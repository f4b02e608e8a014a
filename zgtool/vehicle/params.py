"""The vehicle as frozen, validated dataclasses (SPEC section 3 schema, units in the names).

Each section class checks its own ranges in ``__post_init__`` and raises ZgtoolError naming
the key. ``load.py`` turns a TOML file into these; nothing else reads TOML.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from zgtool.constants import FAA_CEILING_M, G0
from zgtool.errors import ZgtoolError
from zgtool.models.thrust_curve import ThrustCurveFit


def _check(section: str, name: str, ok: bool, why: str) -> None:
    if not ok:
        raise ZgtoolError(f"[{section}] {name}: {why}")


def _check_ceiling(section: str, ceiling_m: float, override: bool) -> None:
    """FAA Part 107 (14 CFR 107.51(b)): 400 ft above ground unless explicitly overridden."""
    _check(section, "ceiling_m", ceiling_m <= FAA_CEILING_M + 1e-6 or override,
           f"{ceiling_m} m is above the 400 ft ({FAA_CEILING_M} m) limit; set ceiling_override = true to allow it")


def _positive(section: str, **values: float) -> None:
    for name, value in values.items():
        _check(section, name, value > 0, f"must be > 0, got {value}")


def _non_negative(section: str, **values: float) -> None:
    for name, value in values.items():
        _check(section, name, value >= 0, f"must be >= 0, got {value}")


def _within(section: str, **ranges: tuple[float, float, float]) -> None:
    """``name=(value, lo, hi)``: lo <= value <= hi. The bounds are generous physical limits (far
    outside any multirotor that flies) whose job is to keep the arithmetic finite: a 1e200 m
    rotor or a 1e-300 s servo lag overflows or divides by zero deep in the models."""
    for name, (value, lo, hi) in ranges.items():
        _check(section, name, lo <= value <= hi, f"must be in [{lo:g}, {hi:g}], got {value:g}")


def _whole_microseconds(section: str, rate_hz: float) -> None:
    """A sensor period is a whole number of microseconds: ULog timestamps are integer us (SPEC
    4.2) and the flight computer steps on them; 333 Hz (3003.003 us) cannot be logged or flown."""
    period_us = 1e6 / rate_hz
    _check(section, "rate_hz", abs(period_us - round(period_us)) < 1e-6,
           f"{rate_hz:g} Hz has a period of {period_us:.4f} us, not a whole number of microseconds")


@dataclass(frozen=True)
class Airframe:
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    arm_x_m: float
    arm_y_m: float
    planform_area_m2: float
    drag_coefficient: float
    lateral_drag_area_m2: float
    air_brake_drag_coefficient: float

    def __post_init__(self):
        _positive("airframe", mass_kg=self.mass_kg, arm_x_m=self.arm_x_m, arm_y_m=self.arm_y_m,
                  planform_area_m2=self.planform_area_m2)
        _non_negative("airframe", drag_coefficient=self.drag_coefficient,
                      lateral_drag_area_m2=self.lateral_drag_area_m2,
                      air_brake_drag_coefficient=self.air_brake_drag_coefficient)
        _check("airframe", "inertia_kg_m2", len(self.inertia_kg_m2) == 3 and min(self.inertia_kg_m2) > 0,
               f"needs three values > 0, got {list(self.inertia_kg_m2)}")
        _within("airframe", mass_kg=(self.mass_kg, 1e-3, 1e4), arm_x_m=(self.arm_x_m, 1e-3, 100.0),
                arm_y_m=(self.arm_y_m, 1e-3, 100.0), planform_area_m2=(self.planform_area_m2, 1e-6, 1e4),
                drag_coefficient=(self.drag_coefficient, 0.0, 10.0),
                lateral_drag_area_m2=(self.lateral_drag_area_m2, 0.0, 1e4),
                air_brake_drag_coefficient=(self.air_brake_drag_coefficient, 0.0, 10.0),
                inertia_kg_m2=(max(self.inertia_kg_m2), 0.0, 1e6))
        ixx, iyy, izz = self.inertia_kg_m2
        # Triangle inequality of principal moments: any real rigid body satisfies it.
        _check("airframe", "inertia_kg_m2", ixx + iyy >= izz and iyy + izz >= ixx and ixx + izz >= iyy,
               "principal moments violate the triangle inequality (no rigid body has them)")


@dataclass(frozen=True)
class Rotor:
    diameter_m: float
    speed_rpm: float
    blades: int
    max_shaft_power_w: float
    thrust_efficiency_factor: float
    spin: tuple[int, int, int, int]

    def __post_init__(self):
        _positive("rotor", diameter_m=self.diameter_m, speed_rpm=self.speed_rpm,
                  max_shaft_power_w=self.max_shaft_power_w, blades=self.blades)
        _check("rotor", "thrust_efficiency_factor", 0 < self.thrust_efficiency_factor <= 1,
               f"must be in (0, 1], got {self.thrust_efficiency_factor}")
        _check("rotor", "spin", len(self.spin) == 4 and all(s in (1, -1) for s in self.spin),
               f"needs four values, each +1 or -1, got {list(self.spin)}")
        _check("rotor", "spin", sum(self.spin) == 0, "needs two rotors of each direction")
        _within("rotor", diameter_m=(self.diameter_m, 1e-3, 50.0), speed_rpm=(self.speed_rpm, 1.0, 1e6),
                blades=(self.blades, 1, 20), max_shaft_power_w=(self.max_shaft_power_w, 1e-3, 1e8))

    @property
    def disk_area_m2(self) -> float:
        return np.pi * self.diameter_m ** 2 / 4.0

    @property
    def speed_radps(self) -> float:
        return self.speed_rpm * 2.0 * np.pi / 60.0


@dataclass(frozen=True)
class Servo:
    time_constant_s: float
    deadband_us: float
    neutral_us: float
    us_per_rad: float
    max_deflection_rad: float
    pitch_per_deflection: float

    def __post_init__(self):
        _positive("servo", time_constant_s=self.time_constant_s, neutral_us=self.neutral_us,
                  us_per_rad=self.us_per_rad, max_deflection_rad=self.max_deflection_rad,
                  pitch_per_deflection=self.pitch_per_deflection)
        _non_negative("servo", deadband_us=self.deadband_us)
        # tau >= 0.1 ms: the plant integrates the lag at fixed steps of about a millisecond
        _within("servo", time_constant_s=(self.time_constant_s, 1e-4, 100.0),
                deadband_us=(self.deadband_us, 0.0, 1e4), neutral_us=(self.neutral_us, 1.0, 1e5),
                us_per_rad=(self.us_per_rad, 1e-3, 1e8), max_deflection_rad=(self.max_deflection_rad, 1e-6, 3.15),
                pitch_per_deflection=(self.pitch_per_deflection, 1e-6, 1e3))

    @property
    def max_deflection_us(self) -> float:
        return self.max_deflection_rad * self.us_per_rad

    @property
    def command_range_us(self) -> tuple[float, float]:
        return (self.neutral_us - self.max_deflection_us, self.neutral_us + self.max_deflection_us)


@dataclass(frozen=True, eq=False)
class ThrustCurveSpec:
    """Where the static thrust curve comes from (stand points, or a fit written by sysid) and the
    fitted curve itself, resolved once when the vehicle is loaded (``zgtool.vehicle.load``)."""

    stand_air_density_kg_m3: float
    stand_csv: Path | None = None
    fit_json: Path | None = None
    #: The fitted static curve (zgtool.models.thrust_curve.ThrustCurveFit); not a TOML key.
    curve: ThrustCurveFit | None = field(default=None, repr=False, metadata={"resolved": True})

    def __post_init__(self):
        _positive("thrust_curve", stand_air_density_kg_m3=self.stand_air_density_kg_m3)
        _within("thrust_curve", stand_air_density_kg_m3=(self.stand_air_density_kg_m3, 1e-3, 10.0))
        _check("thrust_curve", "stand_csv", (self.stand_csv is None) != (self.fit_json is None),
               "give exactly one of stand_csv and fit_json")


@dataclass(frozen=True)
class Imu:
    accel_noise_density_mps2_rthz: float
    gyro_noise_density_radps_rthz: float
    rate_hz: float

    def __post_init__(self):
        _non_negative("imu", accel_noise_density_mps2_rthz=self.accel_noise_density_mps2_rthz,
                      gyro_noise_density_radps_rthz=self.gyro_noise_density_radps_rthz)
        _positive("imu", rate_hz=self.rate_hz)
        _within("imu", accel_noise_density_mps2_rthz=(self.accel_noise_density_mps2_rthz, 0.0, 10.0),
                gyro_noise_density_radps_rthz=(self.gyro_noise_density_radps_rthz, 0.0, 10.0),
                rate_hz=(self.rate_hz, 1.0, 1e5))
        _whole_microseconds("imu", self.rate_hz)

    @property
    def accel_noise_sigma_mps2(self) -> float:
        """Per-sample white-noise sigma at the IMU rate: density * sqrt(rate/2) (Nyquist band)."""
        return self.accel_noise_density_mps2_rthz * np.sqrt(self.rate_hz / 2.0)

    @property
    def gyro_noise_sigma_radps(self) -> float:
        return self.gyro_noise_density_radps_rthz * np.sqrt(self.rate_hz / 2.0)


@dataclass(frozen=True)
class PayloadAccelerometer:
    """The payload-grade accelerometer a microgravity experiment flies with (SPEC 3), beside the
    flight controller's IMU; the report scores it when a log carries it."""

    accel_noise_density_mps2_rthz: float
    rate_hz: float

    def __post_init__(self):
        _non_negative("payload_accelerometer", accel_noise_density_mps2_rthz=self.accel_noise_density_mps2_rthz)
        _positive("payload_accelerometer", rate_hz=self.rate_hz)
        _within("payload_accelerometer", rate_hz=(self.rate_hz, 1.0, 1e5),
                accel_noise_density_mps2_rthz=(self.accel_noise_density_mps2_rthz, 0.0, 10.0))
        _whole_microseconds("payload_accelerometer", self.rate_hz)

    @property
    def accel_noise_sigma_mps2(self) -> float:
        """Per-sample white-noise sigma at its rate: density * sqrt(rate/2) (Nyquist band)."""
        return self.accel_noise_density_mps2_rthz * np.sqrt(self.rate_hz / 2.0)


@dataclass(frozen=True)
class Mission:
    ceiling_m: float
    apex_margin_m: float
    park_altitude_m: float
    launch_altitude_m: float
    launch_speed_mps: float
    countdown_s: float
    microgravity_threshold_g: float
    required_duration_s: float
    ceiling_override: bool = False

    def __post_init__(self):
        _positive("mission", ceiling_m=self.ceiling_m, microgravity_threshold_g=self.microgravity_threshold_g,
                  required_duration_s=self.required_duration_s)
        _non_negative("mission", apex_margin_m=self.apex_margin_m, park_altitude_m=self.park_altitude_m,
                      launch_altitude_m=self.launch_altitude_m, launch_speed_mps=self.launch_speed_mps,
                      countdown_s=self.countdown_s)
        _check_ceiling("mission", self.ceiling_m, self.ceiling_override)
        # 11 km: the top of the ISA troposphere, where zgtool.atmosphere's one law ends
        _within("mission", ceiling_m=(self.ceiling_m, 0.0, 11000.0),
                microgravity_threshold_g=(self.microgravity_threshold_g, 0.0, 10.0),
                required_duration_s=(self.required_duration_s, 0.0, 3600.0),
                launch_speed_mps=(self.launch_speed_mps, 0.0, 1000.0), countdown_s=(self.countdown_s, 0.0, 3600.0))
        _check("mission", "park_altitude_m", self.park_altitude_m < self.apex_m,
               f"park altitude {self.park_altitude_m} m must be below the apex {self.apex_m} m")
        _check("mission", "launch_altitude_m", self.launch_altitude_m < self.apex_m,
               "launch altitude must be below the apex")

    @property
    def apex_m(self) -> float:
        """Planned apex of the 0-g parabola: ceiling less margin."""
        return self.ceiling_m - self.apex_margin_m


@dataclass(frozen=True)
class Geofence:
    radius_m: float
    ceiling_m: float
    floor_m: float
    nominal_cone_half_angle_deg: float
    nominal_cone_base_radius_m: float
    ceiling_override: bool = False

    def __post_init__(self):
        _positive("geofence", radius_m=self.radius_m, ceiling_m=self.ceiling_m,
                  nominal_cone_base_radius_m=self.nominal_cone_base_radius_m)
        _non_negative("geofence", floor_m=self.floor_m)
        _check_ceiling("geofence", self.ceiling_m, self.ceiling_override)
        _within("geofence", ceiling_m=(self.ceiling_m, 0.0, 11000.0), radius_m=(self.radius_m, 0.0, 1e5),
                nominal_cone_base_radius_m=(self.nominal_cone_base_radius_m, 0.0, 1e5))
        _check("geofence", "floor_m", self.floor_m < self.ceiling_m, "must be below ceiling_m")
        _check("geofence", "nominal_cone_half_angle_deg", 0 <= self.nominal_cone_half_angle_deg < 45,
               f"must be in [0, 45) deg, got {self.nominal_cone_half_angle_deg}")


@dataclass(frozen=True)
class Vehicle:
    airframe: Airframe
    rotor: Rotor
    servo: Servo
    thrust_curve: ThrustCurveSpec
    imu: Imu
    mission: Mission
    geofence: Geofence
    #: Modelled extra effects, SPEC section 5 names -> {parameter: value}; empty for the reference.
    #: (A plain dict so vehicles pickle into Monte Carlo worker processes; treat it as read-only.)
    effects: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    #: Optional (SPEC 3): vehicles without one fly and report on the IMU alone.
    payload_accelerometer: PayloadAccelerometer | None = None
    source: str = "<built-in reference vehicle>"

    def __post_init__(self):
        _check("geofence", "ceiling_m", self.geofence.ceiling_m >= self.mission.ceiling_m - 1e-9,
               "geofence ceiling must not be below the mission ceiling")

    @property
    def weight_n(self) -> float:
        return self.airframe.mass_kg * G0
