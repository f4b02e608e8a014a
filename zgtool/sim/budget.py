"""The 0-g noise budget: fly the mission once as it is and once with each contributor switched
off in turn, and give each one's share of the coast's residual specific force.

Residual: the true specific force's level (|f| / g0 after the score's 5 Hz zero-phase filter,
zgtool.report.microgravity) over the coast (the microgravity phase less COAST_MARGIN_S at each
end, where the servos slew between full thrust and the coast command). Per contributor the
budget gives the coast's rms level and the best level held for the required duration without
it, and its share of the residual variance, 1 - rms_without^2 / rms_all^2: for independent
contributors the shares add up to one; what they leave (or overshoot) is their interaction. A
negative share means the mission is worse without the contributor: the gains stay the nominal
flight's, tuned around it (the 0-g loop's PI and lead are designed for the 75 ms servo, and
with a 4 ms one the same gains ring), so read it as "not a floor at these gains".

Switches (each removes one thing and nothing else; gains stay the nominal flight's):
- sensor_noise: IMU, payload accelerometer, navigation-estimate and servo read-back noise off;
- pwm_quantization: the flight computer emits fractional microseconds;
- deadband: no servo backlash in the plant and none compensated;
- servo_lag: the servo time constant becomes one plant step (the fastest lag the fixed-step
  integrator resolves; 0 would make it stiff), in the plant and in the flight computer;
- drag_model_error: the plant's drag is the vehicle file's (no body_drag effect, no dispersion);
- mean_wind: no mean wind (the gusts stay);
- gusts: no gusts (the mean wind stays);
- integration_step: a four times finer plant step.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from zgtool.sim.run import score_simulated
from zgtool.sim.simulator import SimConfig, simulate_mission

CONTRIBUTORS = ("sensor_noise", "pwm_quantization", "deadband", "servo_lag", "drag_model_error", "mean_wind",
                "gusts", "integration_step")
COAST_MARGIN_S = 0.5
_SERVO_EFFECTS = {"deadband": "servo_deadband", "servo_lag": "servo_lag", "drag_model_error": "body_drag"}


def _without_effect(vehicle, name: str):
    return dataclasses.replace(vehicle, effects={k: v for k, v in vehicle.effects.items() if k != name})


def switched_off(name: str, vehicle, truth, config: SimConfig):
    """(vehicle file, truth, configuration) of the mission with contributor ``name`` off."""
    if name == "sensor_noise":
        return vehicle, truth, dataclasses.replace(config, sensor_noise=False)
    if name == "pwm_quantization":
        return vehicle, truth, dataclasses.replace(config, pwm_quantization=False)
    if name == "mean_wind":
        return vehicle, truth, dataclasses.replace(config, wind_ned_mps=(0.0, 0.0, 0.0))
    if name == "gusts":
        return vehicle, truth, dataclasses.replace(config, gust_sigma_mps=0.0)
    if name == "integration_step":
        return vehicle, truth, dataclasses.replace(config, dt_s=config.dt_s / 4.0)
    if name in ("deadband", "servo_lag"):
        change = {"deadband_us": 0.0} if name == "deadband" else {"time_constant_s": config.dt_s}

        def servo(v):
            return dataclasses.replace(_without_effect(v, _SERVO_EFFECTS[name]),
                                       servo=dataclasses.replace(v.servo, **change))
        return servo(vehicle), servo(truth), config
    if name == "drag_model_error":
        af = dataclasses.replace(truth.airframe, drag_coefficient=vehicle.airframe.drag_coefficient,
                                 lateral_drag_area_m2=vehicle.airframe.lateral_drag_area_m2,
                                 air_brake_drag_coefficient=vehicle.airframe.air_brake_drag_coefficient)
        return vehicle, dataclasses.replace(_without_effect(truth, "body_drag"), airframe=af), config
    raise ValueError(f"unknown contributor '{name}'")


def coast_residual(log, vehicle) -> tuple[float, float | None]:
    """(rms level over the coast, best level held for the required duration), in g, true force."""
    score = score_simulated(log, vehicle, true=True)
    t = score.signals.t_s
    coast = log.t_s[np.asarray(log.mode == "microgravity")]
    if coast.size == 0:
        return float("nan"), score.best_level_g_for_required_s
    inside = (t >= coast[0] + COAST_MARGIN_S) & (t <= coast[-1] - COAST_MARGIN_S)
    level = score.signals.level_g[inside]
    return float(np.sqrt(np.mean(level * level))), score.best_level_g_for_required_s


@dataclass(frozen=True)
class BudgetLine:
    contributor: str
    rms_g: float
    best_level_g: float | None
    share: float            # of the residual variance

    def to_dict(self) -> dict:
        return {"contributor": self.contributor, "rms_g": self.rms_g, "best_level_g": self.best_level_g,
                "share": self.share}


@dataclass(frozen=True)
class NoiseBudget:
    rms_g: float                      # all contributors on
    best_level_g: float | None
    required_s: float
    lines: tuple[BudgetLine, ...]

    @property
    def largest(self) -> str:
        return max(self.lines, key=lambda line: line.share).contributor

    def to_dict(self) -> dict:
        return {"coast_rms_g": self.rms_g, "best_level_g": self.best_level_g, "required_s": self.required_s,
                "coast_margin_s": COAST_MARGIN_S, "largest": self.largest,
                "contributors": [line.to_dict() for line in self.lines]}


def run_budget(vehicle, gains, config: SimConfig = SimConfig(), seed: int = 0, truth=None,
               contributors=CONTRIBUTORS, progress: Callable[[int], None] | None = None) -> NoiseBudget:
    """Fly the nominal mission and one per switched-off contributor (same seed), module docstring."""
    truth = vehicle if truth is None else truth

    def residual(v, tr, cfg):
        return coast_residual(simulate_mission(v, gains, cfg, np.random.default_rng(seed), truth=tr).log, v)

    rms_all, best_all = residual(vehicle, truth, config)
    lines = []
    for k, name in enumerate(contributors):
        rms, best = residual(*switched_off(name, vehicle, truth, config))
        lines.append(BudgetLine(name, rms, best, 1.0 - (rms / rms_all) ** 2))
        if progress is not None:
            progress(k + 1)
    return NoiseBudget(rms_all, best_all, vehicle.mission.required_duration_s, tuple(lines))
