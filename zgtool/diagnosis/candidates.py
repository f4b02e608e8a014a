"""The effect library as diagnose sees it: what each effect changes in the force replay.

Every candidate is one SPEC section 5 effect with one to three parameters (named and in the
units of ``zgtool.dynamics.effects.EFFECT_PARAMETERS``). Its prediction is computed with the
plant's own formulas (``zgtool.dynamics.plant``, sources cited in ``zgtool.dynamics.effects``)
by switching the effect on in the plant parameters, never by a second copy of the physics; the
one law the plant does not have yet, momentum-theory inflow, is ``zgtool.models.inflow``:

- rotor_inflow, offered with two laws and the one the data support better kept
  (``select.best_law``): the plant's, thrust -= slope * V_climb per rotor plus the vortex-ring dip
  in descent near v_h (Johnson, NASA TP-2005-213477) -- linear in climb speed, unlike drag, which
  goes as w|w|; and blade-element momentum theory at the stand's pitch (one parameter, blade
  solidity times lift slope; ``zgtool.models.inflow``): the loss grows with speed and thrust
  through the induced velocity, 65 % of the thrust at 20 m/s of climb under full command where the
  linear law's slope would have to double. A vehicle file carries the linear law closest to it
  along the flight (``Context.plant_inflow``) until the plant has the momentum law.
- ground_effect: T_IGE/T_OGE = 1 / (1 - k (R/4z)^2) (Cheeseman & Bennett, ARC R&M 3021): only
  within a few rotor radii of the ground.
- body_drag: the axial drag coefficient and the lateral drag area, each times its own factor
  (SPEC 5): quadratic in air speed, w|w| along body z, u|u| and v|v| across.
- rotor_speed_droop: thrust ~ (1 - c E)^2 with E the energy drawn (Leishman eq. 2.7): grows
  through the flight, independent of speed.
- servo_lag, servo_deadband, actuator_delay: the servo positions the commands produce
  (``zgtool.models.servo.simulate_servo``). With read-back positions in the log they show
  in the servo channel (the forces use the measured positions); without, through the forces.
  Lag and delay are told apart by how the error grows with the command's rate of change
  (a lag's error ~ tau * du/dt, phase growing with frequency, magnitude falling) against a
  delay's pure phase shift: the fit of the exact servo model does that.
- accel_bias: a constant offset of the accelerometer only: it shows in the sensor channel
  (accelerometer minus the kinematic specific force from the logged velocity), where every force
  model error cancels. A real force moves the accelerometer channel and not the sensor channel.
- rotor_speed_droop, with logged rotor speed: the speed itself is a channel (1 - c E).

Nuisances, fitted before any effect and again with every one (``Context``): the skew of the
commands against the other channels (at most one sample, SPEC 4.1), and a correction of the
stand's thrust curve within its local uncertainty (``zgtool.diagnosis.noise.thrust_uncertainty_n``):
three Legendre terms over the flight's command range, each scaled by that uncertainty, with a unit
Gaussian prior on their coefficients (a ridge; profiled out in closed form, the correction is linear).

Each candidate maps its parameters to what they switch on (``spec``); ``joint`` merges the specs of
effects already found with a new one, so several effects are fitted together.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.polynomial import legendre

from zgtool.atmosphere import isa_density
from zgtool.diagnosis.noise import MODEL_TOLERANCE, stand_residuals, thrust_uncertainty_n
from zgtool.diagnosis.replay import (MomentumInflow, ReplayData, full_servo_positions, model_output, servo_defaults,
                                     vehicle_plant)
from zgtool.dynamics.effects import EFFECT_PARAMETERS
from zgtool.dynamics.model import build_model

#: Legendre terms of the thrust-curve correction (offset, slope, curvature over the commands flown).
THRUST_CORRECTION_TERMS = 3
#: Spacing and width of the thrust curve's uncertainty bumps (us): the stand fit's local kernel
#: (``noise.thrust_uncertainty_n``), over which its errors are correlated.
CURVE_BUMP_US = 40.0
#: Channels that carry physical (force or sensor) evidence: the physical gap is taken over them.
PHYSICAL_KINDS = ("acc", "sens", "rpm")


@dataclass(frozen=True)
class Parameter:
    name: str            # as in EFFECT_PARAMETERS
    lo: float
    hi: float
    grid: tuple[float, ...]   # starting points tried before the local fit

    @property
    def unit(self) -> str:
        return EFFECT_PARAMETERS_UNITS.get(self.name, "s")


EFFECT_PARAMETERS_UNITS = {p: spec[1] for params in EFFECT_PARAMETERS.values() for p, spec in params.items()}
EFFECT_PARAMETERS_UNITS["solidity_lift_slope"] = "1"
#: The nuisance parameter servo candidates are refitted with (not an effect parameter).
SKEW = "command_skew_s"


@dataclass(frozen=True)
class Prediction:
    """Model side of each channel, decimated: accelerometer (n, 3), sensor channel (n, 3: the
    accelerometer offset), servo positions (n, 4) or None, rotor-speed ratio (n,) or None."""

    acc: np.ndarray
    sens: np.ndarray
    servo: np.ndarray | None
    rpm: np.ndarray | None


class Context:
    """One log and the vehicle's model: noise model, nuisances, and the baseline prediction."""

    def __init__(self, data: ReplayData, vehicle, skew_s: float = 0.0):
        self.data = data
        self.vehicle = vehicle
        self.plant = vehicle_plant(vehicle)
        self.bias = np.asarray(build_model(vehicle).effects.accel_bias_mps2)
        self.servo_params = servo_defaults(vehicle)
        self.skew_s = float(skew_s)
        self.dt_s = float(np.median(np.diff(data.full_t_s)))
        self._positions = {}
        self.servo_meas = data.lowpass_decimate(data.servo_pos_us) if data.positions_measured else None
        self.base_servo = self.positions({})[0]
        base = model_output(data, self.plant, positions=None if data.positions_measured else self.base_servo,
                            angular=False)
        self.base_energy = base.energy_j
        self.base = self._prediction(base.specific_force, base.energy_j, self.plant, self.positions({}), None)
        self.sigma = self._noise_model()
        # rate of the kinematic specific force: what a skew of the navigation states moves
        self.kin_rate = np.gradient(data.kin_sf, data.t_s, axis=0)[data.use]
        self.thrust_basis = self._thrust_basis()

    # --- prediction -------------------------------------------------------------------------
    def positions(self, servo: dict) -> np.ndarray:
        """Full-rate servo positions from the commands (the servo effects in ``servo`` and the
        command skew applied), cached by parameters."""
        tau0, width0, delay0 = self.servo_params
        key = (servo.get("tau", tau0), servo.get("width", width0), servo.get("delay", delay0),
               servo.get("skew", self.skew_s))
        if key not in self._positions:
            if len(self._positions) > 64:
                self._positions.clear()
            full = full_servo_positions(self.data, self.vehicle, key[0], key[1], key[2] + key[3])
            self._positions[key] = (full, self.data.lowpass_decimate(full) if self.data.positions_measured else None)
        return self._positions[key]

    def _prediction(self, sf, energy, plant, servo, bias) -> Prediction:
        """``servo``: (full-rate, low-passed decimated) positions from ``positions``."""
        offset = self.bias if bias is None else self.bias + np.asarray(bias, dtype=float)
        d = self.data
        rpm = None if d.rpm_ratio is None else 1.0 - plant.droop_per_j * energy
        return Prediction(sf + offset, np.broadcast_to(offset, sf.shape), servo[1], rpm)

    def predict_spec(self, spec: dict, physical: bool = False) -> Prediction:
        """The model with some effects switched on: ``spec`` = {"plant": PlantParams fields,
        "servo": {"tau", "width", "delay", "skew"}, "bias": accelerometer offset (3,) on top of
        the model's, "inflow": momentum-theory inflow's solidity x lift slope}. With read-back
        positions the forces use the measured positions (servo effects show in the servo channel)
        unless ``physical``: then they use the modelled ones, as a log without read-back does."""
        plant_fields, servo, bias = spec.get("plant", {}), spec.get("servo", {}), spec.get("bias")
        inflow = spec.get("inflow")
        modelled = not self.data.positions_measured or physical
        pos = self.positions(servo)
        if plant_fields or inflow is not None or (modelled and (servo or physical)):
            plant = dataclasses.replace(self.plant, **plant_fields) if plant_fields else self.plant
            mom = None if inflow is None else MomentumInflow.of(self.vehicle, inflow)
            out = model_output(self.data, plant, positions=pos[0] if modelled else None, angular=False, inflow=mom)
            return self._prediction(out.specific_force, out.energy_j, plant, pos, bias)
        return self._prediction(self.base.acc - self.bias, self.base_energy, self.plant, pos, bias)

    def plant_inflow(self, solidity_lift_slope: float) -> dict:
        """The simulator's rotor_inflow law (thrust -= slope x climb speed x density ratio, per
        rotor; no vortex-ring dip) closest to the momentum-theory law along this flight: the slope
        fitted by least squares to the momentum law's change of total thrust on the used samples.
        What a vehicle file can carry until the plant has the momentum law."""
        d, pos = self.data, self.base_servo
        out = [model_output(d, self.plant, positions=pos, angular=False, inflow=mom).thrust_n
               for mom in (None, MomentumInflow.of(self.vehicle, solidity_lift_slope))]
        rows = d.model_index[d.dec_in_model]
        x = d.x_full[rows]
        basis = -4.0 * (-x[:, 5]) * isa_density(-x[:, 2]) / self.plant.stand_density
        u = d.use
        den = float(basis[u] @ basis[u])
        slope = float(basis[u] @ (out[1] - out[0])[u]) / den if den > 0 else 0.0
        return {"climb_slope_n_per_mps": slope, "vortex_ring_loss": 0.0}

    # --- channels and their noise -------------------------------------------------------------
    def residuals(self, pred: Prediction) -> dict[str, np.ndarray]:
        """Measured minus model, per channel, on the samples the comparison uses."""
        d = self.data
        u = d.use
        out = {}
        for i, a in enumerate("xyz"):
            out[f"acc_{a}"] = (d.acc_meas[:, i] - pred.acc[:, i])[u]
        for i, a in enumerate("xyz"):
            out[f"sens_{a}"] = (d.acc_meas[:, i] - d.kin_sf[:, i] - pred.sens[:, i])[u]
        if pred.servo is not None:
            for i in range(4):
                out[f"servo_{i + 1}"] = (self.servo_meas[:, i] - pred.servo[:, i])[u]
        if pred.rpm is not None:
            out["rpm"] = (d.rpm_ratio - pred.rpm)[u]
        return out

    def _noise_model(self) -> dict[str, np.ndarray]:
        """sigma per channel and used sample: measurement noise (from the log's high band; larger
        by 1/sqrt(support) where the filter's weight falls partly on left-out samples, as a
        one-sided mean of half the samples has twice the variance) and model floor (stated
        tolerance; for the vertical force the thrust curve's local uncertainty, summed over the
        rotors since they share one curve)."""
        d, ms = self.data, self.data.meas_sigma
        gain = 1.0 / np.sqrt(np.clip(d.support[d.use], 1e-3, 1.0))
        out = {}

        def floor(meas: float, tol: float) -> np.ndarray:
            return np.hypot(meas * gain, tol)

        for a in "xyz":
            out[f"acc_{a}"] = floor(ms[f"acc_{a}"], MODEL_TOLERANCE["acc"])
            out[f"sens_{a}"] = floor(ms[f"sens_{a}"], MODEL_TOLERANCE["sens"])
        out["acc_z"] = np.sqrt(out["acc_z"] ** 2 + self._thrust_sigma_mps2() ** 2)
        for i in range(4):
            if f"servo_{i + 1}" in ms:
                out[f"servo_{i + 1}"] = floor(ms[f"servo_{i + 1}"], MODEL_TOLERANCE["servo"])
        if "rpm" in ms:
            out["rpm"] = floor(ms["rpm"], MODEL_TOLERANCE["rpm"])
        return out

    def _stand_points(self):
        if not hasattr(self, "_stand"):
            spec = self.vehicle.thrust_curve
            self._stand = stand_residuals(spec.curve, getattr(spec, "stand_csv", None))
        return self._stand

    def _rotor_positions_used(self) -> np.ndarray:
        d = self.data
        return d.servo_pos_us if d.positions_measured else self.base_servo

    def _density_ratio(self) -> np.ndarray:
        d = self.data
        alt = -d.x_full[:, 2]
        return isa_density(alt) / self.plant.stand_density

    def _rotor_thrust_sigma_n(self) -> np.ndarray:
        """(N, 4) the stand curve's local thrust uncertainty at each rotor's position (N)."""
        if not hasattr(self, "_rotor_sigma"):
            curve = self.vehicle.thrust_curve.curve
            self._rotor_sigma = thrust_uncertainty_n(self._rotor_positions_used(), self._stand_points(), curve.rmse_n)
        return self._rotor_sigma

    def _thrust_sigma_mps2(self) -> np.ndarray:
        """The stand curve's local thrust uncertainty as vertical specific force (m/s^2)."""
        sig = self._rotor_thrust_sigma_n().sum(axis=1)
        full = sig * self._density_ratio() / self.plant.mass_kg
        return self.data.lowpass_decimate(full)[self.data.use]

    def profile_thrust(self, acc_z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The normalised acc_z residual with the thrust-curve correction profiled out (ridge:
        minimises sum r^2 + |c|^2 / f, f the independent fraction, so that the prior counts against
        the effective samples), and the correction's coefficients."""
        f = self.data.independent
        bw = self.thrust_basis / self.sigma["acc_z"][:, None]
        coef = np.linalg.solve(bw.T @ bw + np.eye(bw.shape[1]) / f, bw.T @ acc_z)
        return acc_z - bw @ coef, coef

    def curve_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """The thrust curve's uncertainty as a Gaussian process over command
        (``zgtool.diagnosis.intervals``): Gaussian bumps one kernel width apart over the commands
        flown, each scaled to the local uncertainty there (sum of bumps^2 ~ sqrt(pi) per unit
        spacing, hence the 1/pi^(1/4)); returns each bump's change of the profiled acc_z residual
        (n_used, M) and of the correction's prior rows (terms, M)."""
        if not hasattr(self, "_curve_cols"):
            d = self.data
            pos = self._rotor_positions_used()
            centers = np.arange(float(pos.min()), float(pos.max()) + CURVE_BUMP_US, CURVE_BUMP_US)
            curve = self.vehicle.thrust_curve.curve
            scale = thrust_uncertainty_n(centers, self._stand_points(), curve.rmse_n) / np.pi ** 0.25
            ratio = self._density_ratio() / self.plant.mass_kg
            cols, prior = [], []
            for c, sc in zip(centers, scale):
                bump = np.exp(-0.5 * ((pos - c) / CURVE_BUMP_US) ** 2).sum(axis=1)
                col = -sc * self.data.lowpass_decimate(bump * ratio)[d.use] / self.sigma["acc_z"]
                res, coef = self.profile_thrust(col)
                cols.append(res)
                prior.append(coef / np.sqrt(d.independent))
            self._curve_cols = (np.column_stack(cols), np.column_stack(prior))
        return self._curve_cols

    def _thrust_basis(self) -> np.ndarray:
        """(n_used, terms) vertical specific force of a unit coefficient of each correction term."""
        pos = self._rotor_positions_used()
        lo, hi = float(pos.min()), float(pos.max())
        x = np.clip((pos - 0.5 * (lo + hi)) / max(0.5 * (hi - lo), 1e-6), -1.0, 1.0)
        sig = self._rotor_thrust_sigma_n()
        ratio = self._density_ratio() / self.plant.mass_kg
        cols = []
        for j in range(THRUST_CORRECTION_TERMS):
            coef = np.zeros(j + 1)
            coef[j] = 1.0
            # thrust acts along body -z: more thrust is a more negative specific force
            full = -(sig * legendre.legval(x, coef)).sum(axis=1) * ratio
            cols.append(self.data.lowpass_decimate(full)[self.data.use])
        return np.column_stack(cols)


@dataclass(frozen=True)
class Candidate:
    name: str
    parameters: tuple[Parameter, ...]
    spec: Callable[[np.ndarray], dict]     # parameters -> what they switch on (Context.predict_spec)
    linear: bool = False      # prediction affine in the parameters (closed-form least squares): the
    #                           drag terms are (the plant adds them to the force; the energy drawn
    #                           depends on the rotor torque only), and so is the offset
    nuisances: int = 0        # trailing parameters that are nuisances, not the effect's
    law: str = ""             # which law of the effect, when the library offers more than one

    def predict(self, ctx: Context, theta, physical: bool = False) -> Prediction:
        return ctx.predict_spec(self.spec(np.asarray(theta, dtype=float)), physical)

    @property
    def effect_parameters(self) -> tuple[Parameter, ...]:
        return self.parameters[:len(self.parameters) - self.nuisances]


def _inflow_linear(th) -> dict:
    return {"plant": {"inflow_slope_n_per_mps": float(th[0]), "vortex_ring_loss": float(th[1])}}


def _inflow_momentum(th) -> dict:
    return {"inflow": float(th[0])}


def _ground(th) -> dict:
    return {"plant": {"ground_effect_strength": float(th[0])}}


def _drag(th) -> dict:
    return {"plant": {"drag_factor": float(th[0]), "lateral_drag_factor": float(th[1])}}


def _droop(th) -> dict:
    return {"plant": {"droop_per_j": float(th[0]) / 1000.0}}   # parameter is per kJ


def _lag(th) -> dict:
    return {"servo": {"tau": float(th[0]), "skew": float(th[1])}}


def _deadband(th) -> dict:
    return {"servo": {"width": float(th[0]), "skew": float(th[1])}}


def _delay(th) -> dict:
    return {"servo": {"delay": float(th[0]), "skew": float(th[1])}}


def _bias(th) -> dict:
    return {"bias": np.asarray(th, dtype=float)}


def _skew(dt_s: float) -> Parameter:
    return Parameter(SKEW, -dt_s, dt_s, (0.0,))


def candidates_for(dt_s: float) -> tuple["Candidate", ...]:
    """The library, in SPEC section 5 order, for a log sampled every ``dt_s``. Bounds are
    physical: a factor or strength cannot be negative; time constants, delays and widths cover 0
    to several times the reference servo's. Servo candidates carry the command skew (at most one
    sample either way, SPEC 4.1) as a nuisance refitted with them: a lag or delay must not be
    credited with what the logger's sampling did."""
    skew = _skew(dt_s)
    return (
        Candidate("rotor_inflow", (Parameter("climb_slope_n_per_mps", 0.0, 20.0, (0.5, 3.0)),
                                   Parameter("vortex_ring_loss", 0.0, 0.9, (0.0,))), _inflow_linear, law="linear"),
        Candidate("rotor_inflow", (Parameter("solidity_lift_slope", 0.0, 4.0, (0.05, 0.3, 1.0)),), _inflow_momentum,
                  law="momentum"),
        Candidate("ground_effect", (Parameter("strength", 0.0, 5.0, (0.0, 1.0, 3.0)),), _ground),
        Candidate("body_drag", (Parameter("drag_coefficient_factor", 0.0, 6.0, (1.0,)),
                                Parameter("lateral_drag_factor", 0.0, 6.0, (1.0,))), _drag, linear=True),
        Candidate("rotor_speed_droop", (Parameter("fraction_per_kj", 0.0, 0.02, (0.0, 3e-4, 1e-3, 5e-3)),), _droop),
        Candidate("servo_lag", (Parameter("time_constant_s", 0.002, 0.6, (0.03, 0.075, 0.15, 0.3)), skew), _lag,
                  nuisances=1),
        Candidate("servo_deadband", (Parameter("deadband_us", 0.0, 80.0, (0.0, 5.0, 15.0, 40.0)), skew), _deadband,
                  nuisances=1),
        Candidate("actuator_delay", (Parameter("delay_s", 0.0, 0.3, (0.0, 0.02, 0.06, 0.15)), skew), _delay,
                  nuisances=1),
        Candidate("accel_bias", tuple(Parameter(f"bias_{a}_mps2", -3.0, 3.0, (0.0,)) for a in "xyz"), _bias,
                  linear=True),
    )


#: The library at the reference log rate (250 Hz), for callers that want names and bounds.
CANDIDATES: tuple[Candidate, ...] = candidates_for(0.004)


def candidate(name: str, dt_s: float = 0.004) -> Candidate:
    for c in candidates_for(dt_s):
        if c.name == name:
            return c
    raise KeyError(name)


def joint(found, cand: Candidate) -> Candidate:
    """``cand`` fitted together with the effects already found (``[(Candidate, theta), ...]``),
    whose parameters start from their fitted values and are refitted with it: an effect fitted
    alone absorbs part of a second one's signature (e.g. a drag factor pulled by an accelerometer
    bias), and that leftover would hide the second effect. Nuisances of the found effects are
    held (one skew per log: the newest candidate's is refitted)."""
    parts = [c for c, _ in found] + [cand]
    params = tuple(dataclasses.replace(p, grid=(float(v),)) for c, th in found for p, v in zip(c.parameters, th))
    sizes = np.cumsum([0] + [len(c.parameters) for c in parts])

    def spec(th) -> dict:
        out = {"plant": {}, "servo": {}, "bias": None}
        for c, a, b in zip(parts, sizes[:-1], sizes[1:]):
            one = c.spec(th[a:b])
            out["plant"].update(one.get("plant", {}))
            out["servo"].update(one.get("servo", {}))
            if one.get("inflow") is not None:
                out["inflow"] = one["inflow"]
            if one.get("bias") is not None:
                out["bias"] = one["bias"] if out["bias"] is None else out["bias"] + one["bias"]
        return out

    return Candidate(cand.name, params + cand.parameters, spec, linear=all(c.linear for c in parts),
                     nuisances=cand.nuisances, law=cand.law)
