"""The linear loops of one axis: frequency responses on numpy (fast, for the optimizer) and the
same loops as python-control objects (for margins, step responses and the report).

Per attitude axis the rate loop is
    L_rate(s) = C_pid(s) * k * A(s) * 1/(I s) * exp(-1.5 T s)
with k the actuator-chain gain from `zgtool.tuning.linearize` (torque made per torque commanded),
A(s) = F_comp(s) / (tau_plant s + 1) the servo lag behind the flight computer's lag compensator
F_comp(s) = 1 + tau_fc s / (s / w_f + 1) (`zgtool.flight.inversion.ServoCompensator`, w_f =
2 pi DERIVATIVE_HZ), and exp(-1.5 T s) the zero-order hold (T/2: Franklin, Powell & Workman,
Digital Control of Dynamic Systems, 3rd ed., sec. 6.2) plus one sample of computation delay at
the controller period T = 1 / imu.rate_hz. The PID's derivative is low-passed at w_d:
C_pid(s) = kp + ki / s + kd s / (s / w_d + 1). No gyro filter (the simulator has none).
The angle loop closes a proportional (or PI) gain around T_rate(s) / s; the vertical loop closes a
PI around k_z * A(s) * exp(-1.5 T s) / (s / w_a + 1), w_a the accelerometer low-pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

#: Frequency grid for margins (rad/s): well below the slowest loop to the Nyquist frequency.
N_GRID = 1500


@dataclass(frozen=True)
class Actuator:
    """Servo lag in the plant, the flight computer's compensator, the sample period."""

    tau_plant_s: float
    tau_fc_s: float          # what the compensator believes (the vehicle file's value)
    comp_filter_radps: float  # 0: no compensator
    period_s: float

    @property
    def delay_s(self) -> float:
        return 1.5 * self.period_s

    def scaled(self, factor: float) -> "Actuator":
        return Actuator(self.tau_plant_s * factor, self.tau_fc_s, self.comp_filter_radps, self.period_s)


def grid(period_s: float) -> np.ndarray:
    return np.logspace(-2.0, math.log10(math.pi / period_s), N_GRID)


def actuator_fr(act: Actuator, w: np.ndarray) -> np.ndarray:
    s = 1j * w
    comp = 1.0 if act.comp_filter_radps <= 0 else 1.0 + act.tau_fc_s * s / (s / act.comp_filter_radps + 1.0)
    return comp / (act.tau_plant_s * s + 1.0) * np.exp(-act.delay_s * s)


def pid_fr(kp: float, ki: float, kd: float, wd: float, w: np.ndarray) -> np.ndarray:
    s = 1j * w
    return kp + ki / s + kd * s / (s / wd + 1.0)


@dataclass(frozen=True)
class Margins:
    crossover_radps: float
    phase_margin_deg: float
    gain_margin_db: float     # inf when the phase never crosses -180 deg above the crossover
    disk_margin: float        # symmetric disk margin alpha_max

    def feasible(self, pm_deg: float, gm_db: float) -> float:
        """> 0 when both margins meet the specification (degrees; dB weighted 5 deg per dB)."""
        return min(self.phase_margin_deg - pm_deg, 5.0 * (self.gain_margin_db - gm_db))


def margins_fr(L: np.ndarray, w: np.ndarray) -> Margins:
    """Margins from a sampled loop response (the grid must be dense; phase unwrapped from DC).

    Disk margin for skew 0: alpha_max = 1 / max_w |S - T| / 2 ... = 2 / ||S - T||_inf, with
    S = 1/(1+L), T = L/(1+L) (Seiler, Packard & Gahinet, "An introduction to disk margins",
    IEEE Control Systems Magazine 40(5), 2020, eq. 8 with sigma = 0)."""
    mag = np.abs(L)
    phase = np.degrees(np.unwrap(np.angle(L)))
    above = np.nonzero(mag >= 1.0)[0]
    if len(above) == 0 or above[-1] == len(w) - 1:
        return Margins(float("nan"), -180.0, -float("inf"), 0.0)
    i = above[-1]
    f = math.log(mag[i]) / (math.log(mag[i]) - math.log(mag[i + 1]))
    wc = math.exp(math.log(w[i]) + f * (math.log(w[i + 1]) - math.log(w[i])))
    ph = phase[i] + f * (phase[i + 1] - phase[i])
    pm = (ph + 360.0) % 360.0 - 180.0   # 180 + phase, wrapped to [-180, 180)
    gm = float("inf")
    # -180 deg (mod 360) crossings: where floor((phase + 180) / 360) changes
    for k in np.nonzero(np.abs(np.diff(np.floor((phase + 180.0) / 360.0))) > 0)[0]:
        if mag[k] < 1.0:
            gm = min(gm, -20.0 * math.log10(0.5 * (mag[k] + mag[k + 1])))
    s_minus_t = np.abs((1.0 - L) / (1.0 + L))
    return Margins(wc, float(pm), gm, float(2.0 / np.max(s_minus_t)))


# ---------------------------------------------------------------- python-control objects
def pade_delay(delay_s: float, order: int = 3) -> control.TransferFunction:
    num, den = control.pade(delay_s, order)
    return control.tf(num, den)


def actuator_tf(act: Actuator) -> control.TransferFunction:
    s = control.tf("s")
    comp = 1 if act.comp_filter_radps <= 0 else 1 + act.tau_fc_s * s / (s / act.comp_filter_radps + 1)
    return comp / (act.tau_plant_s * s + 1) * pade_delay(act.delay_s)


def pid_tf(kp: float, ki: float, kd: float, wd: float) -> control.TransferFunction:
    s = control.tf("s")
    c = kp + kd * s / (s / wd + 1) if kd > 0 else control.tf([kp], [1])
    return c + ki / s if ki > 0 else c


def rate_open_loop(kp, ki, kd, wd, gain, inertia, act: Actuator):
    s = control.tf("s")
    return control.minreal(pid_tf(kp, ki, kd, wd) * gain * actuator_tf(act) / (inertia * s), verbose=False)


def rate_closed_loop(kp, ki, kd, wd, gain, inertia, act: Actuator):
    """Rate setpoint -> rate with the derivative on the measurement (as `zgtool.control.pid` does):
    T = (kp + ki/s) G / (1 + C G)."""
    s = control.tf("s")
    plant = gain * actuator_tf(act) / (inertia * s)
    return control.minreal(pid_tf(kp, ki, 0.0, wd) * control.feedback(plant, pid_tf(kp, ki, kd, wd)), verbose=False)


def closed(L) -> control.TransferFunction:
    return control.feedback(L, 1)


def step_metrics(sys_cl, t_end_s: float) -> dict:
    """Rise time (10-90 %), overshoot (%), settling time (2 %) of a closed loop's unit step."""
    t = np.linspace(0.0, t_end_s, 4000)
    resp = control.step_response(sys_cl, t)
    info = control.step_info(resp.outputs, resp.time, SettlingTimeThreshold=0.02)
    return {"rise_time_s": float(info["RiseTime"]), "overshoot_pct": float(info["Overshoot"]),
            "settling_time_s": float(info["SettlingTime"]), "t_s": resp.time, "y": np.asarray(resp.outputs)}
