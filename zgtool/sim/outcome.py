"""What one simulated mission is configured with and what it gives back: the configuration,
the fault results, the true states the outcome reports, and the initial state. Shared by the
readable Python loop (zgtool.sim.simulator) and the compiled one (zgtool.sim.kernel)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zgtool.constants import G0
from zgtool.dynamics.integrators import INTEGRATORS
from zgtool.dynamics.plant import N_STATE, specific_force
from zgtool.errors import ParameterError, require_in_range
from zgtool.io.flightlog import ACC, GYRO, POS, QUAT, SERVO_CMD, SERVO_POS, VEL, FlightLog
from zgtool.sim.actuators import FaultKind, FaultSpec
from zgtool.sim.sensors import ned_velocity

TRUE_ACC = ("true_acc_x_mps2", "true_acc_y_mps2", "true_acc_z_mps2")
#: The simulated log's columns, one row per controller tick (then the payload accelerometer's).
LOG_NAMES = ACC + GYRO + QUAT + POS + VEL + SERVO_CMD + SERVO_POS + TRUE_ACC + ("mixer_level",)
#: Plant step bounds (s): the seed's 0.004 s is the default; below 1e-4 s a mission takes 40x
#: the default's run time for no visible change, above 0.02 s RK4 misses the servo lag.
DT_MIN_S, DT_MAX_S = 1e-4, 0.02
#: Simulated time limit bounds (s): the mission needs seconds; an hour of flight is ~6 min of CPU.
MAX_TIME_MIN_S, MAX_TIME_MAX_S = 1.0, 3600.0
#: Seeds are NumPy SeedSequence entropy, a non-negative integer; 32 bits as most tools take.
SEED_MAX = 2 ** 32 - 1
#: Newton steps that settle the vehicle on its ground contact at t = 0 (the first lands within
#: the ground effect's height dependence of the sag, the next two within rounding).
GROUND_SETTLE_ITERATIONS = 3
#: Largest mean wind or gust sigma accepted (m/s): far past what the vehicle could fly in.
WIND_MAX_MPS = 100.0


@dataclass(frozen=True)
class SimConfig:
    dt_s: float = 0.004                 # plant integration step (seed: 0.004 s)
    integrator: str = "rk4"             # "rk4" or "bs3"
    fixed_pitch: bool = False           # the seed's Fig. "fp" comparison vehicle
    faults: tuple[FaultSpec, ...] = ()
    max_time_s: float = 60.0
    sensor_noise: bool = True
    wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_sigma_mps: float = 0.0
    gust_correlation_s: float = 2.0
    linger_s: float = 1.0               # keep logging this long after the mission ends
    pwm_quantization: bool = True       # False: fractional-us commands (noise budget, zgtool.sim.budget)

    def __post_init__(self):
        if self.integrator not in INTEGRATORS:
            raise ParameterError({"integrator": self.integrator}, f"must be one of {', '.join(INTEGRATORS)}")
        require_in_range("dt_s", self.dt_s, DT_MIN_S, DT_MAX_S, "s")
        require_in_range("max_time_s", self.max_time_s, MAX_TIME_MIN_S, MAX_TIME_MAX_S, "s")
        for i, w in enumerate(self.wind_ned_mps):
            require_in_range(f"wind_ned_mps[{i}]", w, -WIND_MAX_MPS, WIND_MAX_MPS, "m/s")
        require_in_range("gust_sigma_mps", self.gust_sigma_mps, 0.0, WIND_MAX_MPS, "m/s")
        require_in_range("gust_correlation_s", self.gust_correlation_s, 0.0, MAX_TIME_MAX_S, "s", lo_open=True)
        require_in_range("linger_s", self.linger_s, 0.0, MAX_TIME_MAX_S, "s")


@dataclass(frozen=True)
class FaultResult:
    """One fault of a flight: an injected fault and when (if) the flight computer flagged it, or
    a detection with no injected fault behind it (``kind`` None: a false alarm)."""

    rotor: int
    kind: FaultKind | None
    injected_s: float | None
    detected_s: float | None

    @property
    def false_alarm(self) -> bool:
        return self.kind is None

    def to_dict(self) -> dict:
        return {"rotor": self.rotor, "kind": "false_alarm" if self.kind is None else str(self.kind),
                "injected_s": self.injected_s, "detected_s": self.detected_s}


@dataclass(frozen=True)
class StatePoint:
    """Where the (true) vehicle was at one instant: NED origin on the ground under the launch."""

    t_s: float
    north_m: float
    east_m: float
    altitude_m: float
    speed_mps: float

    @classmethod
    def of(cls, t_s: float, x) -> StatePoint:
        v = ned_velocity(x)
        return cls(float(t_s), float(x[0]), float(x[1]), float(-x[2]), float(np.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)))


@dataclass(frozen=True, eq=False)
class SimOutcome:
    log: FlightLog
    events: tuple[tuple[float, str], ...]
    faults: tuple[FaultResult, ...]
    exit_status: str
    geofence_events: tuple[tuple[float, str], ...] = field(default=())
    #: The true state when the flight computer first cut the motors (None: never cut).
    motors_cut: StatePoint | None = None
    #: The highest true state after the motors were cut (None: never cut).
    apex_after_cut: StatePoint | None = None
    #: The true state at the controller tick when the mission ended: the hand-back to the pilot
    #: (completed, aborted), the last tick above the ground before a cut vehicle hit it
    #: (terminated), or the last tick (timeout).
    ended: StatePoint | None = None


def initial_state(vehicle, model=None) -> list[float]:
    """The state at t = 0: level, at the launch altitude and speed, servos at neutral (rotors
    stopped for a fixed-pitch ``model``). Given the ``model``, a vehicle launched at rest from
    the ground starts in the ground contact's static equilibrium, sagged by what of its weight
    the rotors do not carry, so the accelerometer reads -g0 from the first sample."""
    x = [0.0] * N_STATE
    x[2] = -vehicle.mission.launch_altitude_m
    x[5] = -vehicle.mission.launch_speed_mps
    x[6] = 1.0
    for i in range(4):
        x[13 + i] = 0.0 if model is not None and model.fixed_pitch else vehicle.servo.neutral_us
    if model is not None and x[2] >= 0.0 and x[5] == 0.0:
        _rest_on_ground(x, model.plant)
    return x


def _rest_on_ground(x: list[float], plant) -> None:
    """Set the sag x[2] where the contact spring carries the weight less the rotors' thrust:
    body-z specific force -g0. Newton steps on sag with the spring's slope k / m (the contact is
    linear in the sag; ground effect makes the thrust depend on height by far less)."""
    k = plant.ground_k_n_per_m
    if k <= 0.0:
        return
    rest = (*x[13:17], 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    for _ in range(GROUND_SETTLE_ITERATIONS):
        x[2] += plant.mass_kg * (G0 + specific_force(0.0, x, rest, plant)[2]) / k


def fault_report(injected, detected) -> tuple[FaultResult, ...]:
    out = []
    for f in injected:
        hits = [t for rotor, t in detected if rotor == f.rotor and t >= f.t_s]
        out.append(FaultResult(f.rotor, f.kind, f.t_s, hits[0] if hits else None))
    for rotor, t in detected:
        if not any(f.rotor == rotor and t >= f.t_s for f in injected):
            out.append(FaultResult(rotor, None, None, t))
    return tuple(out)
