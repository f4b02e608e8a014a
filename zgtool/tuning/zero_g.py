"""The 0-g loop's bandwidth, chosen for its sensor: the servo lead, the accelerometer filter,
the disturbance observer's bandwidth and the PI the margins allow, together the set whose
predicted g-level at the ends of the required window is lowest.

The loop (``zgtool.flight.controller.SpecificForceLoop``) is L(s) = C(s) P(s) F(s), with C the
PI, P(s) = k A(s) the actuator chain (k its gain, A the lag compensator with its lead filter,
the servo lag and the sample delay, ``zgtool.tuning.loops``) and F(s) = 1 / (s / w_a + 1) the
accelerometer low-pass. Beside the PI runs a disturbance observer: the thrust the onboard servo
model gives at this instant plus m times the accelerometer reading is the drag the vehicle
feels now, and its difference from the modelled drag, low-passed by Q(s) = 1 / (s / w_q + 1),
is added to the feed-forward (Ohnishi's disturbance observer: Ohnishi, Shibata & Murakami,
"Motion control for advanced mechatronics", IEEE/ASME Trans. Mechatronics 1(1), 1996). With
the servo model exact, the observer closes no loop through the actuator (the accelerometer's
part of the thrust and the model's cancel), so the PI keeps its margins and the two rejections
multiply. For a drag error d, sensor noise n and the thrust error q of the PWM rounding:

  m f = S (1 - P Q) d - S (L + P Q) m n - S G_q q,    S = 1 / (1 + L)

(deriving it: T = P (FF + Q (d + m n) + m C F (f + n)); e.g. Skogestad & Postlethwaite,
Multivariable Feedback Control, 2nd ed., sec. 2.3 for S and T). As one-sided spectra weighted by
the score's filter (4th-order Butterworth at 5 Hz run forward and backward, so |H|^4;
zgtool.report.microgravity):

  level^2 = int |H|^4 ( |S (L + P Q)|^2 N_s^2 + |S|^2 |G_q|^2 N_q^2 + |S (1 - P Q)|^2 (N_v^2 + N_g^2) ) df,

* N_s: white noise density of the sensor the loop reads (payload accelerometer when the vehicle
  has one, else the IMU) - favours a low bandwidth;
* N_q: PWM rounding, uniform over one microsecond per rotor, white up to the control Nyquist
  frequency (variance 1/12 us^2, density sqrt(2 / f_s / 12) us/rtHz; Widrow & Kollar,
  Quantization Noise, Cambridge 2008, ch. 4), four independent rotors (staggered rounding),
  times the thrust curve's mean slope, entering behind the servo lag G_q = 1 / (tau s + 1);
* N_v, N_g: the drag feed-forward's error from the air velocity it does not know: the
  navigation velocity's error and the vertical gusts, each a first-order Gauss-Markov process
  of sigma s and correlation t_c (PSD 4 s^2 t_c / (1 + (w t_c)^2)), times dD/dw = rho S C_d |w|
  at the speed at the ends of the required window centred on the apex, g0 t_req / 2 (the
  window's largest airspeed, where its level is decided) - favours a high bandwidth. The gusts
  are the Monte Carlo's calm test day (``zgtool/sim/dispersions.toml``).

Each candidate (lead filter, accelerometer filter) gets the PI `zgtool tune` gives for it (the
largest integral gain the margins allow, and a ladder of lower ones), each with every observer
bandwidth (none included); the deadband and the apex's thrust reversal are not in this linear
picture (the noise budget, ``zgtool.sim.budget``, measures them).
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
#: sits near the control Nyquist frequency (125 Hz at 250 Hz), where it costs little phase.
FILTER_CANDIDATES_HZ = (2.0, 3.0, 5.0, 10.0, 20.0, 30.0, 50.0, 100.0)
#: Lead filter candidates of the servo-lag compensator (Hz, ``ServoCompensator``): its lead
#: cancels the servo lag up to about this frequency and amplifies what it is fed beyond it.
LEAD_CANDIDATES_HZ = (8.0, 20.0, 40.0)
#: Disturbance-observer bandwidths tried (Hz); 0 is no observer.
OBSERVER_CANDIDATES_HZ = (0.0, 5.0, 20.0, 80.0)
#: Integral gains tried under the margin-limited largest one: ki_max / 2^j, j < this.
KI_LADDER_STEPS = 5
#: Bumped whenever the choice below changes, so gains cached by vehicle content are re-tuned.
from zgtool.tuning.revision import DESIGN_REVISION  # noqa: E402,F401  (re-exported)


@dataclass(frozen=True)
class ZeroGCandidate:
    lead_hz: float
    filter_hz: float
    observer_hz: float
    gains: Pid
    level_g: float             # predicted rms level over the score's band
    sensor_g: float            # its parts (rss to level_g)
    quantization_g: float
    feedforward_g: float       # the navigation velocity's error through the drag model
    gust_g: float              # the vertical gusts through the drag model

    def to_dict(self) -> dict:
        return {"lead_hz": self.lead_hz, "filter_hz": self.filter_hz, "observer_hz": self.observer_hz,
                "kp": self.gains.kp, "ki": self.gains.ki, "level_g": self.level_g, "sensor_g": self.sensor_g,
                "quantization_g": self.quantization_g, "feedforward_g": self.feedforward_g, "gust_g": self.gust_g}


@dataclass(frozen=True)
class ZeroGDesign:
    chosen: ZeroGCandidate
    candidates: tuple[ZeroGCandidate, ...]
    sensor: str                # "payload_accelerometer" or "imu"
    sensor_density_mps2_rthz: float
    window_edge_speed_mps: float

    def to_dict(self) -> dict:
        return {"chosen": self.chosen.to_dict(), "sensor": self.sensor,
                "sensor_density_mps2_rthz": self.sensor_density_mps2_rthz,
                "window_edge_speed_mps": self.window_edge_speed_mps,
                "candidates": [c.to_dict() for c in self.candidates]}


@dataclass(frozen=True)
class Disturbances:
    """Densities the trade weighs (module docstring), from the vehicle."""

    sensor_mps2_rthz: float
    quantization_mps2_rthz: float
    velocity_gain_per_s: float      # d(drag specific force)/d(airspeed) at the window's edge speed
    servo_tau_s: float
    gust_sigma_mps: float
    gust_correlation_s: float
    edge_speed_mps: float

    @classmethod
    def for_vehicle(cls, vehicle) -> "Disturbances":
        from zgtool.sim.montecarlo import load_dispersions

        af, curve = vehicle.airframe, vehicle.thrust_curve.curve
        pay = vehicle.payload_accelerometer
        density = (pay or vehicle.imu).accel_noise_density_mps2_rthz
        lo, hi = curve.invertible_range_us
        cmds = np.linspace(lo, hi, 401)
        slope = float(np.mean(curve.dthrust_dcommand(cmds)))
        q_us = math.sqrt(2.0 / vehicle.imu.rate_hz / 12.0)
        quant = 2.0 * q_us * slope / af.mass_kg
        edge = G0 * vehicle.mission.required_duration_s / 2.0
        gain = ISA_RHO0_KG_M3 * af.planform_area_m2 * af.drag_coefficient * edge / af.mass_kg
        calm = load_dispersions()
        return cls(density, quant, gain, vehicle.servo.time_constant_s, calm.gust_sigma_mps,
                   calm.gust_correlation_s, edge)


def _markov_psd(sigma: float, correlation_s: float, w: np.ndarray) -> np.ndarray:
    """One-sided PSD (per Hz) of a first-order Gauss-Markov process: 4 s^2 t_c / (1 + (w t_c)^2)."""
    return sigma ** 2 * 4.0 * correlation_s / (1.0 + (w * correlation_s) ** 2)


def predicted_level(pid: Pid, filter_hz: float, k: float, act: loops.Actuator, w: np.ndarray,
                    dist: Disturbances, observer_hz: float = 0.0) -> tuple[float, float, float, float]:
    """(sensor, quantization, feed-forward, gust) parts of the predicted level (g), module docstring."""
    s = 1j * w
    plant = k * loops.actuator_fr(act, w)
    L = loops.pid_fr(pid.kp, pid.ki, 0.0, 1.0, w) * plant / (s / (2 * math.pi * filter_hz) + 1)
    pq = plant / (s / (2 * math.pi * observer_hz) + 1) if observer_hz > 0 else 0.0 * plant
    S = 1.0 / (1.0 + L)
    f = w / (2.0 * math.pi)
    weight = 1.0 / (1.0 + (f / DEFAULT_LOWPASS_HZ) ** (2 * FILTER_ORDER)) ** 2
    drag = np.abs(S * (1.0 - pq)) ** 2 * dist.velocity_gain_per_s ** 2
    gq2 = 1.0 / (1.0 + (w * dist.servo_tau_s) ** 2)

    def part(psd):
        return math.sqrt(float(np.trapezoid(weight * psd, f))) / G0

    return (part(np.abs(S * (L + pq)) ** 2 * dist.sensor_mps2_rthz ** 2),
            part(np.abs(S) ** 2 * gq2 * dist.quantization_mps2_rthz ** 2),
            part(drag * _markov_psd(VELOCITY_SIGMA_MPS, ESTIMATOR_CORRELATION_S, w)),
            part(drag * _markov_psd(dist.gust_sigma_mps, dist.gust_correlation_s, w)))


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


def lead_actuator(act: loops.Actuator, lead_hz: float) -> loops.Actuator:
    """``act`` with the compensator's lead filtered at ``lead_hz`` (none when act has none)."""
    if act.comp_filter_radps <= 0:
        return act
    return loops.Actuator(act.tau_plant_s, act.tau_fc_s, 2.0 * math.pi * lead_hz, act.period_s)


def design_zero_g(vehicle, k: float, act: loops.Actuator, w: np.ndarray, pm_deg: float,
                  gm_db: float, filters_hz=FILTER_CANDIDATES_HZ, dist: Disturbances | None = None) -> ZeroGDesign:
    """Every (lead, filter) candidate under the control Nyquist frequency, each with the
    margin-limited largest ki and a ladder of lower integral gains (halving: a slower loop passes
    less sensor noise), kp of best disk margin at each, and every observer bandwidth; the lowest
    predicted level wins. ``act`` without a compensator keeps none; ``dist`` defaults to the
    vehicle's (Disturbances.for_vehicle)."""
    dist = Disturbances.for_vehicle(vehicle) if dist is None else dist
    nyquist_hz = 0.5 / act.period_s
    leads = [f for f in LEAD_CANDIDATES_HZ if f < nyquist_hz] if act.comp_filter_radps > 0 else [0.0]
    observers = [f for f in OBSERVER_CANDIDATES_HZ if f < nyquist_hz]
    out = []
    for lead in leads:
        a = lead_actuator(act, lead)
        for fh in (f for f in filters_hz if f < nyquist_hz):
            try:
                top = tune_vertical(a, k, fh, pm_deg, gm_db, w)
            except ZgtoolError:
                continue   # the margins cannot be met with this filter
            plant = _vertical_plant(a, k, fh, w)
            for j in range(KI_LADDER_STEPS):
                ki = top.ki * 0.5 ** j
                slack, kp = (1.0, top.kp) if j == 0 else best_kp(plant, ki, pm_deg, gm_db, w)
                if slack < 0.0:
                    continue
                pid = Pid(kp=kp, ki=ki)
                for obs in observers:
                    parts = predicted_level(pid, fh, k, a, w, dist, obs)
                    out.append(ZeroGCandidate(lead, fh, obs, pid, math.sqrt(sum(p * p for p in parts)), *parts))
    if not out:
        raise ZgtoolError("vertical specific-force loop: no accelerometer filter meets the margins")
    best = min(out, key=lambda c: c.level_g)
    return ZeroGDesign(best, tuple(out), "imu" if vehicle.payload_accelerometer is None else "payload_accelerometer",
                       dist.sensor_mps2_rthz, dist.edge_speed_mps)
