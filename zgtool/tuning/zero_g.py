"""The 0-g loop's bandwidth, chosen for its sensor: the accelerometer filter (and with it the PI
the margins allow) that minimises the predicted g-level of the coast.

The loop (``zgtool.flight.controller.SpecificForceLoop``) is L(s) = C(s) k A(s) F(s), with C the
PI, k the actuator-chain gain, A(s) the lag compensator, servo lag and sample delay
(``zgtool.tuning.loops``) and F(s) = 1 / (s / w_a + 1) the accelerometer low-pass. The true
specific force is e = S d - T n, with S = 1 / (1 + L) and T = L / (1 + L) (e.g. Skogestad &
Postlethwaite, Multivariable Feedback Control, 2nd ed., sec. 2.3): the loop rejects the
disturbances d as far as its bandwidth reaches, and passes its own sensor's noise n into real
thrust over the same band. The trade, as one-sided spectra weighted by the score's filter
(4th-order Butterworth at 5 Hz run forward and backward, so |H|^4; zgtool.report.microgravity):

  level^2 = int |H|^4 ( |T|^2 N_s^2 + |S|^2 (|G_q|^2 N_q^2 + N_v(f)^2) ) df,

* N_s: white noise density of the sensor the loop reads (payload accelerometer when the vehicle
  has one, else the IMU) - favours a low bandwidth;
* N_q: PWM rounding, uniform over one microsecond per rotor, white up to the control Nyquist
  frequency (variance 1/12 us^2, density sqrt(2 / f_s / 12) us/rtHz; Widrow & Kollar,
  Quantization Noise, Cambridge 2008, ch. 4), four independent rotors (staggered rounding),
  times the thrust curve's mean slope, entering behind the servo lag G_q = 1 / (tau s + 1);
* N_v: the drag feed-forward's error from the navigation velocity's error (a first-order
  Gauss-Markov process of sigma s_v and correlation t_c, PSD 4 s_v^2 t_c / (1 + (w t_c)^2)),
  times dD/dw = rho S C_d |w| at the rms speed of a coast entered at the fastest speed whose
  drag the four rotors can still cancel - favours a high bandwidth.

Each candidate filter gets the PI `zgtool tune` gives for it (the largest integral gain the
margins allow), so a faster sensor path buys integral gain; the deadband and the apex's thrust
reversal are not in this linear picture (the noise budget, ``zgtool.sim.budget``, measures them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scipy.optimize import brentq, minimize_scalar

from zgtool.constants import G0, ISA_RHO0_KG_M3
from zgtool.control.gains import Pid
from zgtool.errors import ZgtoolError
from zgtool.report.microgravity import DEFAULT_LOWPASS_HZ, FILTER_ORDER
from zgtool.sim.sensors import ESTIMATOR_CORRELATION_S, VELOCITY_SIGMA_MPS
from zgtool.tuning import loops

#: Accelerometer filter candidates (Hz): from a slow, noise-rejecting loop to one whose filter
#: sits well past the score's 5 Hz band.
FILTER_CANDIDATES_HZ = (2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0)
#: Integral gains tried under the margin-limited largest one: ki_max / 2^j, j < this.
KI_LADDER_STEPS = 5
#: Bumped whenever the choice below changes, so gains cached by vehicle content are re-tuned.
from zgtool.tuning.revision import DESIGN_REVISION  # noqa: E402,F401  (re-exported)


@dataclass(frozen=True)
class ZeroGCandidate:
    filter_hz: float
    gains: Pid
    level_g: float             # predicted rms level over the score's band
    sensor_g: float            # its parts (rss to level_g)
    quantization_g: float
    feedforward_g: float

    def to_dict(self) -> dict:
        return {"filter_hz": self.filter_hz, "kp": self.gains.kp, "ki": self.gains.ki, "level_g": self.level_g,
                "sensor_g": self.sensor_g, "quantization_g": self.quantization_g, "feedforward_g": self.feedforward_g}


@dataclass(frozen=True)
class ZeroGDesign:
    chosen: ZeroGCandidate
    candidates: tuple[ZeroGCandidate, ...]
    sensor: str                # "payload_accelerometer" or "imu"
    sensor_density_mps2_rthz: float

    def to_dict(self) -> dict:
        return {"chosen": self.chosen.to_dict(), "sensor": self.sensor,
                "sensor_density_mps2_rthz": self.sensor_density_mps2_rthz,
                "candidates": [c.to_dict() for c in self.candidates]}


@dataclass(frozen=True)
class Disturbances:
    """Densities the trade weighs (module docstring), from the vehicle."""

    sensor_mps2_rthz: float
    quantization_mps2_rthz: float
    velocity_gain_per_s: float      # d(drag specific force)/d(airspeed) at the coast's rms speed
    servo_tau_s: float

    @classmethod
    def for_vehicle(cls, vehicle) -> "Disturbances":
        af, curve = vehicle.airframe, vehicle.thrust_curve.curve
        pay = vehicle.payload_accelerometer
        density = (pay or vehicle.imu).accel_noise_density_mps2_rthz
        lo, hi = curve.invertible_range_us
        cmds = np.linspace(lo, hi, 401)
        slope = float(np.mean(curve.dthrust_dcommand(cmds)))
        q_us = math.sqrt(2.0 / vehicle.imu.rate_hz / 12.0)
        quant = 2.0 * q_us * slope / af.mass_kg
        # fastest coast: drag equal to the four rotors' full thrust at the stand density
        cda = af.planform_area_m2 * af.drag_coefficient
        v_max = math.sqrt(8.0 * float(curve.thrust_n(hi)) / (ISA_RHO0_KG_M3 * cda)) if cda > 0 else 0.0
        gain = ISA_RHO0_KG_M3 * cda * (v_max / math.sqrt(3.0)) / af.mass_kg
        return cls(density, quant, gain, vehicle.servo.time_constant_s)


def predicted_level(pid: Pid, filter_hz: float, k: float, act: loops.Actuator, w: np.ndarray,
                    dist: Disturbances) -> tuple[float, float, float]:
    """(sensor, quantization, feed-forward) parts of the predicted level (g), module docstring."""
    s = 1j * w
    L = loops.pid_fr(pid.kp, pid.ki, 0.0, 1.0, w) * k * loops.actuator_fr(act, w) / (s / (2 * math.pi * filter_hz) + 1)
    S = 1.0 / (1.0 + L)
    T = L * S
    f = w / (2.0 * math.pi)
    weight = 1.0 / (1.0 + (f / DEFAULT_LOWPASS_HZ) ** (2 * FILTER_ORDER)) ** 2
    tc = ESTIMATOR_CORRELATION_S
    nv2 = (dist.velocity_gain_per_s * VELOCITY_SIGMA_MPS) ** 2 * 4.0 * tc / (1.0 + (w * tc) ** 2)
    gq2 = 1.0 / (1.0 + (w * dist.servo_tau_s) ** 2)

    def part(psd):
        return math.sqrt(float(np.trapezoid(weight * psd, f))) / G0

    return (part(np.abs(T) ** 2 * dist.sensor_mps2_rthz ** 2),
            part(np.abs(S) ** 2 * gq2 * dist.quantization_mps2_rthz ** 2),
            part(np.abs(S) ** 2 * nv2))


def _vertical_plant(act: loops.Actuator, k: float, filter_hz: float, w: np.ndarray) -> np.ndarray:
    return k * loops.actuator_fr(act, w) / (1j * w / (2.0 * math.pi * filter_hz) + 1.0)


def best_kp(plant: np.ndarray, ki: float, pm_deg: float, gm_db: float, w: np.ndarray) -> tuple[float, float]:
    """(margin slack, kp): the kp of best disk margin for this ki; slack > 0 when it meets them."""
    res = minimize_scalar(lambda kp: -loops.margins_fr(loops.pid_fr(kp, ki, 0.0, 1.0, w) * plant, w).disk_margin,
                          bounds=(0.0, 3.0), method="bounded", options={"xatol": 1e-4})
    kp = float(res.x)
    return loops.margins_fr(loops.pid_fr(kp, ki, 0.0, 1.0, w) * plant, w).feasible(pm_deg, gm_db), kp


def tune_vertical(act: loops.Actuator, k: float, filter_hz: float, pm_deg: float, gm_db: float,
                  w: np.ndarray) -> Pid:
    """PI on the specific-force loop: the largest ki with the margins, kp for the best disk margin
    (a drag change that ramps at r m/s^3 leaves a steady error r / ki in a type-1 loop, Franklin,
    Powell & Emami-Naeini, Feedback Control of Dynamic Systems, 7th ed., sec. 4.2)."""
    plant = _vertical_plant(act, k, filter_hz, w)
    lo, hi = 0.05, 200.0
    if best_kp(plant, lo, pm_deg, gm_db, w)[0] < 0.0:
        raise ZgtoolError(f"phase margin {pm_deg:g} deg / gain margin {gm_db:g} dB: not reachable by the vertical "
                          f"specific-force loop (accelerometer filter {filter_hz:g} Hz, servo lag, sample delay)")
    if best_kp(plant, hi, pm_deg, gm_db, w)[0] >= 0.0:
        ki = hi
    else:
        ki = 0.999 * brentq(lambda x: best_kp(plant, x, pm_deg, gm_db, w)[0], lo, hi, xtol=1e-3, rtol=1e-4)
    return Pid(kp=best_kp(plant, ki, pm_deg, gm_db, w)[1], ki=ki)


def design_zero_g(vehicle, k: float, act: loops.Actuator, w: np.ndarray, pm_deg: float,
                  gm_db: float) -> ZeroGDesign:
    """Every candidate filter, each with the margin-limited largest ki and a ladder of lower
    integral gains (halving: a slower loop passes less sensor noise), kp of best disk margin at
    each; the lowest predicted level wins."""
    dist = Disturbances.for_vehicle(vehicle)
    out = []
    for fh in FILTER_CANDIDATES_HZ:
        try:
            top = tune_vertical(act, k, fh, pm_deg, gm_db, w)
        except ZgtoolError:
            continue   # the margins cannot be met with this filter
        plant = _vertical_plant(act, k, fh, w)
        for j in range(KI_LADDER_STEPS):
            ki = top.ki * 0.5 ** j
            slack, kp = (1.0, top.kp) if j == 0 else best_kp(plant, ki, pm_deg, gm_db, w)
            if slack < 0.0:
                continue
            pid = Pid(kp=kp, ki=ki)
            parts = predicted_level(pid, fh, k, act, w, dist)
            out.append(ZeroGCandidate(fh, pid, math.sqrt(sum(p * p for p in parts)), *parts))
    if not out:
        raise ZgtoolError("vertical specific-force loop: no accelerometer filter meets the margins")
    best = min(out, key=lambda c: c.level_g)
    return ZeroGDesign(best, tuple(out), "imu" if vehicle.payload_accelerometer is None else "payload_accelerometer",
                       dist.sensor_mps2_rthz)
