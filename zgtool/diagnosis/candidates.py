"""The effect library as diagnose sees it: what each effect changes in the force replay.

Every candidate is one SPEC section 5 effect with one to three parameters (named and in the
units of ``zgtool.dynamics.effects.EFFECT_PARAMETERS``). Its prediction is computed with the
plant's own formulas (``zgtool.dynamics.plant``, sources cited in ``zgtool.dynamics.effects``)
by switching the effect on in the plant parameters, never by a second copy of the physics:

- rotor_inflow: thrust -= slope * V_climb per rotor (blade-element momentum theory, Leishman,
  Principles of Helicopter Aerodynamics, 2nd ed., eqs. 3.52-3.60), plus the vortex-ring dip in
  descent near v_h (Johnson, NASA TP-2005-213477). Signature: linear in climb speed with a sign
  change between climb and descent -- unlike drag, which goes as w|w|.
- ground_effect: T_IGE/T_OGE = 1 / (1 - k (R/4z)^2) (Cheeseman & Bennett, ARC R&M 3021): only
  within a few rotor radii of the ground.
- body_drag: every drag coefficient times one factor: quadratic in air speed, w|w|.
- rotor_speed_droop: thrust ~ (1 - c E)^2 with E the energy drawn (Leishman eq. 2.7): grows
  through the flight, independent of speed.
- servo_lag, servo_deadband, actuator_delay: the servo positions the commands produce
  (``zgtool.models.servo.simulate_servo``). With read-back positions in the log they show
  in the servo channel (the forces use the measured positions); without, through the forces.
  Lag and delay are told apart by how the error grows with the command's rate of change
  (a lag's error ~ tau * du/dt, phase growing with frequency, magnitude falling) against a
  delay's pure phase shift: the fit of the exact servo model does that.
- accel_bias: a constant offset of the accelerometer only: the accelerometer channel moves, the
  kinematic specific force (from the logged velocity) does not. A real force moves both.

Each candidate maps its parameters to what they switch on (``spec``); ``joint`` merges the specs of
effects already found with a new one, so several effects are fitted together.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from zgtool.diagnosis.replay import ReplayData, full_servo_positions, model_output, servo_defaults, vehicle_plant
from zgtool.dynamics.effects import EFFECT_PARAMETERS
from zgtool.dynamics.model import build_model


@dataclass(frozen=True)
class Parameter:
    name: str            # as in EFFECT_PARAMETERS
    lo: float
    hi: float
    grid: tuple[float, ...]   # starting points tried before the local fit

    @property
    def unit(self) -> str:
        return EFFECT_PARAMETERS_UNITS[self.name]


EFFECT_PARAMETERS_UNITS = {p: spec[1] for params in EFFECT_PARAMETERS.values() for p, spec in params.items()}


@dataclass(frozen=True)
class Prediction:
    """Model side of each channel: accelerometer and kinematic specific force (n, 3), decimated,
    and full-rate servo positions (N, 4) or None."""

    acc: np.ndarray
    kin: np.ndarray
    servo: np.ndarray | None


class Context:
    """One log and the vehicle's model: the baseline prediction every candidate starts from."""

    def __init__(self, data: ReplayData, vehicle):
        self.data = data
        self.vehicle = vehicle
        self.plant = vehicle_plant(vehicle)
        self.bias = np.asarray(build_model(vehicle).effects.accel_bias_mps2)
        self.servo_params = servo_defaults(vehicle)
        self.base_servo = full_servo_positions(data, vehicle)
        base = model_output(data, self.plant)
        self.base = Prediction(base.specific_force + self.bias, base.specific_force,
                               self.base_servo if data.positions_measured else None)

    def predict_spec(self, spec: dict) -> Prediction:
        """The model with some effects switched on: ``spec`` = {"plant": PlantParams fields,
        "servo": {"tau", "width", "delay"}, "bias": accelerometer offset (3,) on top of the
        model's}. With read-back positions the servo effects show in the servo channel only (the
        forces use the measured positions); without, through the forces."""
        plant_fields, servo, bias = spec.get("plant", {}), spec.get("servo", {}), spec.get("bias")
        servo_out, force_pos = self.base.servo, None
        if servo:
            tau0, width0, delay0 = self.servo_params
            pos = full_servo_positions(self.data, self.vehicle, servo.get("tau", tau0), servo.get("width", width0),
                                       servo.get("delay", delay0))
            if self.data.positions_measured:
                servo_out = pos
            else:
                force_pos = pos
        if plant_fields or force_pos is not None:
            plant = dataclasses.replace(self.plant, **plant_fields) if plant_fields else self.plant
            sf = model_output(self.data, plant, positions=force_pos).specific_force
        else:
            sf = self.base.kin
        offset = self.bias if bias is None else self.bias + np.asarray(bias, dtype=float)
        return Prediction(sf + offset, sf, servo_out)


@dataclass(frozen=True)
class Candidate:
    name: str
    parameters: tuple[Parameter, ...]
    spec: Callable[[np.ndarray], dict]     # parameters -> what they switch on (Context.predict_spec)
    linear: bool = False      # prediction affine in the parameters (closed-form least squares)

    def predict(self, ctx: Context, theta) -> Prediction:
        return ctx.predict_spec(self.spec(np.asarray(theta, dtype=float)))


def _inflow(th) -> dict:
    return {"plant": {"inflow_slope_n_per_mps": float(th[0]), "vortex_ring_loss": float(th[1])}}


def _ground(th) -> dict:
    return {"plant": {"ground_effect_strength": float(th[0])}}


def _drag(th) -> dict:
    return {"plant": {"drag_factor": float(th[0])}}


def _droop(th) -> dict:
    return {"plant": {"droop_per_j": float(th[0]) / 1000.0}}   # parameter is per kJ


def _lag(th) -> dict:
    return {"servo": {"tau": float(th[0])}}


def _deadband(th) -> dict:
    return {"servo": {"width": float(th[0])}}


def _delay(th) -> dict:
    return {"servo": {"delay": float(th[0])}}


def _bias(th) -> dict:
    return {"bias": np.asarray(th, dtype=float)}


#: The library, in SPEC section 5 order. Bounds are physical: a factor or strength cannot be
#: negative; time constants, delays and widths cover 0 to several times the reference servo's.
CANDIDATES: tuple[Candidate, ...] = (
    Candidate("rotor_inflow", (Parameter("climb_slope_n_per_mps", 0.0, 20.0, (0.0, 0.5, 2.0, 6.0)),
                               Parameter("vortex_ring_loss", 0.0, 0.9, (0.0,))), _inflow),
    Candidate("ground_effect", (Parameter("strength", 0.0, 5.0, (0.0, 1.0, 3.0)),), _ground),
    Candidate("body_drag", (Parameter("drag_coefficient_factor", 0.0, 6.0, (0.5, 1.0, 2.0, 4.0)),), _drag),
    Candidate("rotor_speed_droop", (Parameter("fraction_per_kj", 0.0, 0.02, (0.0, 1e-3, 5e-3)),), _droop),
    Candidate("servo_lag", (Parameter("time_constant_s", 0.002, 0.6, (0.03, 0.075, 0.15, 0.3)),), _lag),
    Candidate("servo_deadband", (Parameter("deadband_us", 0.0, 80.0, (0.0, 5.0, 15.0, 40.0)),), _deadband),
    Candidate("actuator_delay", (Parameter("delay_s", 0.0, 0.3, (0.0, 0.02, 0.06, 0.15)),), _delay),
    Candidate("accel_bias", tuple(Parameter(f"bias_{a}_mps2", -3.0, 3.0, (0.0,)) for a in "xyz"), _bias,
              linear=True),
)


def candidate(name: str) -> Candidate:
    for c in CANDIDATES:
        if c.name == name:
            return c
    raise KeyError(name)


def joint(found, cand: Candidate) -> Candidate:
    """``cand`` fitted together with the effects already found (``[(Candidate, theta), ...]``),
    whose parameters start from their fitted values and are refitted with it: an effect fitted
    alone absorbs part of a second one's signature (e.g. a drag factor pulled by an accelerometer
    bias), and that leftover would hide the second effect."""
    parts = [c for c, _ in found] + [cand]
    params = tuple(dataclasses.replace(p, grid=(float(v),)) for c, th in found for p, v in zip(c.parameters, th))
    sizes = np.cumsum([0] + [len(c.parameters) for c in parts])

    def spec(th) -> dict:
        out = {"plant": {}, "servo": {}, "bias": None}
        for c, a, b in zip(parts, sizes[:-1], sizes[1:]):
            one = c.spec(th[a:b])
            out["plant"].update(one.get("plant", {}))
            out["servo"].update(one.get("servo", {}))
            if one.get("bias") is not None:
                out["bias"] = one["bias"] if out["bias"] is None else out["bias"] + one["bias"]
        return out

    return Candidate(cand.name, params + cand.parameters, spec, linear=all(c.linear for c in parts))
