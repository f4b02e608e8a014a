"""Force replay (equation error): the model's specific force, evaluated on the log's own states.

For every (decimated) sample the plant's ``forces_moments`` is evaluated at the measured state:
position, body velocity ``R(q)^T v_ned``, attitude, body rates, servo positions (read back when
the log has them, else the commands through the vehicle's servo model, ``simulate_servo``) and
the shaft energy drawn so far (integrated along the log with the model's own power). Its
specific force is compared with two measurements that see different things:

- the accelerometer (a sensor: it also carries the sensor's own errors, e.g. a bias);
- the kinematic specific force ``R^T (dv_ned/dt - [0, 0, g0])`` from the logged velocity (what the
  body really did; blind to accelerometer errors). Specific force is the non-gravitational
  acceleration, a = f + g (Titterton & Weston, Strapdown Inertial Navigation Technology, 2nd ed.,
  eq. 3.1), so f = dv/dt - g in a flat, non-rotating Earth frame (the seed's model).

Every signal goes through the same zero-phase low-pass (Butterworth run forward and back) before
it is decimated, so both sides of each comparison see the same filter; samples the model cannot
replay (ground contact, motors cut, long gaps, outside the log) are left out of the filter itself
(normalized convolution, ``masked_lowpass``), so nothing is trimmed for the filter's sake and the
lift-off, where ground effect is strongest, is compared up to a few centimetres off the ground.
Drag and inflow act on the air speed: the mean wind the flight was flown in is an input (stated,
as measured at the site). The equation error of a correct model is then noise only; an effect shows as a
systematic residual with a signature (``zgtool.diagnosis.candidates``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from zgtool.constants import G0
from numba import njit

from zgtool.dynamics.plant import (_P_AX, _P_AY, _P_IXX, _P_IYY, _P_IZZ, _P_MASS, _SX, _SY, N_INPUT, PlantParams,
                                   _forces_k, air_density_k)
from zgtool.dynamics.quaternion import rotation_matrix
from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import ACC, GYRO, POS, QUAT, ROTOR_RPM, SERVO_CMD, SERVO_POS, VEL, FlightLog
from zgtool.diagnosis.lowpass import MIN_FILTER_SUPPORT, masked_lowpass
from zgtool.diagnosis.missing import bridge_missing
from zgtool.diagnosis.noise import (HF_BAND_START_CUTOFFS, filtered_variance, independent_fraction, noise_bandwidth_hz,
                                    white_density)
from zgtool.dynamics.model import actuator_params, build_model
from zgtool.models.inflow import momentum_thrust
from zgtool.models.servo import simulate_servo
from zgtool.report.assess import assess_log
from zgtool.safety.fault_detector import ServoFaultDetector, noise_sigma_us

#: Modes the model cannot replay: motors cut (thrust scale unknown to the model).
EXCLUDED_MODES = ("terminate",)
#: Samples in ground CONTACT are left out: skids (low-passed height) closer to the ground than
#: this (m). The plant's contact spring acts only below 0 m; 0.05 m is 2.5 sigma of the raw
#: position noise (0.02 m), and far more of the low-passed one. Samples merely near the ground are
#: kept: that is where ground effect shows (its thrust gain goes as (R/4z)^2, 10-30 % of thrust in
#: the first decimetres of the lift-off).
MIN_HEIGHT_M = 0.05
#: ... and so are the samples on the ground a log starts with: a navigation estimate of height
#: wanders a few centimetres about the ground (zgtool's own estimator +-5 cm over seconds,
#: baro-aided ones more), as much as MIN_HEIGHT_M, but the vehicle does not move. The log starts
#: at rest while the low-passed speed is below REST_SPEED_MPS (the filtered velocity noise is
#: ~0.02 m/s); the zero-phase filter's speed rises a little before the lift-off, so contact lasts
#: until the height is MIN_HEIGHT_M above the ground as estimated over the rest's last
#: GROUND_WINDOW_S (the estimate's wander is slow: seconds).
REST_SPEED_MPS = 0.1
GROUND_WINDOW_S = 0.5
#: Fewest used samples (decimated) a fit is attempted on: 5 s of the 10 Hz comparison rate, at
#: ~0.4 independent samples each (2 Hz low-pass) some 20 independent samples for <= 3 parameters.
MIN_USED_SAMPLES = 50
#: Missing samples are bridged (linear in time for states, held for commands); a bridge longer
#: than this many low-pass periods has no information to bridge with: its span, widened by the
#: filter's memory, is left out of the comparison.
MAX_BRIDGE_CYCLES = 0.25


@dataclass(frozen=True, eq=False)
class ReplayData:
    """A log prepared for force replay: full-rate plant states, low-passed decimated measurements."""

    t_s: np.ndarray              # decimated times (s)
    x_full: np.ndarray           # (N, 18) plant states at the log rate (energy column filled per model)
    acc_meas: np.ndarray         # (n, 3) accelerometer, body (m/s^2), low-passed, decimated
    kin_sf: np.ndarray           # (n, 3) kinematic specific force, body (m/s^2)
    alpha_kin: np.ndarray        # (n, 3) angular acceleration from the gyro (rad/s^2)
    drag_cd: np.ndarray          # (N,) body-z drag coefficient in use (air brake while braking)
    mode: np.ndarray             # (n,) phase names ("" when the log has none)
    use: np.ndarray              # (n,) bool: samples the comparison uses
    full_t_s: np.ndarray         # full-rate time base (s)
    servo_cmd_us: np.ndarray     # (N, 4) full-rate commands
    servo_pos_us: np.ndarray | None   # (N, 4) full-rate read-back, or None
    index: np.ndarray            # decimated sample -> full-rate index
    sos: np.ndarray              # the low-pass used (second-order sections)
    use_full: np.ndarray         # (N,) bool: full-rate samples inside the used span
    model_index: np.ndarray      # full-rate indices where the model is evaluated
    sos_model: np.ndarray        # the same low-pass designed at the model grid's rate
    dec_in_model: np.ndarray     # decimated sample -> model-grid index
    rpm_ratio: np.ndarray | None = None   # (n,) logged rotor speed / nominal, mean of rotors, or None
    meas_sigma: dict | None = None        # channel -> measurement noise after the low-pass (1 sigma)
    independent: float = 1.0              # independent samples per decimated sample (noise model)
    bridged_samples: int = 0              # missing samples bridged before filtering
    source: str = "<memory>"
    wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)   # mean wind the flight flew in (stated)
    keep_full: np.ndarray | None = None      # (N,) 1 on the samples kept in the filter, 0 on those left out
    support_full: np.ndarray | None = None   # (N,) L(w): share of the filter's weight on kept samples

    @property
    def positions_measured(self) -> bool:
        return self.servo_pos_us is not None

    @property
    def support(self) -> np.ndarray:
        """(n,) share of the filter's weight on kept samples at each decimated sample."""
        return self.support_full[self.index]

    def lowpass_decimate(self, full: np.ndarray) -> np.ndarray:
        """Run a full-rate signal through the same low-pass (over the kept samples only,
        ``masked_lowpass``) and decimation as the log."""
        return masked_lowpass(self.sos, full, self.keep_full, self.support_full)[self.index]

    def lowpass_decimate_model(self, grid: np.ndarray) -> np.ndarray:
        """The same for a signal on the model grid (``model_index``): interpolated back to the
        log rate (linear) and then through the very same filter, so that the two sides of the
        comparison differ by nothing but the interpolation (a filter designed at another rate
        differs slightly in shape, which the 50 m/s^2 steps of the mission would show)."""
        t_grid = self.full_t_s[self.model_index]
        full = np.column_stack([np.interp(self.full_t_s, t_grid, grid[:, j]) for j in range(grid.shape[1])])
        return self.lowpass_decimate(full)


def prepare(log: FlightLog, vehicle, cutoff_hz: float = 2.0, rate_hz: float = 10.0,
            trim_s: float = 0.0, model_rate_hz: float = 50.0,
            wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> ReplayData:
    """Filter, decimate and assemble the plant states of a log (see the module docstring).

    The model is evaluated on the raw states every ``model_rate_hz`` (its output has little
    content above the servo bandwidth, a few Hz), then interpolated back and filtered with the
    same Butterworth as the measurements. Nothing is trimmed but what the filter needs (the same
    filter runs on both sides of every comparison, so its start-up cancels); missing samples are
    bridged first (``bridge_missing``). ``wind_ned_mps``: the mean wind during the flight (measured
    at the site; the log's velocities are over the ground, drag and inflow act on the air speed)."""
    log.require("diagnose", ACC + GYRO + QUAT + POS + VEL + SERVO_CMD)
    log, bridged, long_gaps = bridge_missing(log, MAX_BRIDGE_CYCLES / cutoff_hz)
    fs = log.rate_hz
    t = log.t_s
    if log.duration_s < 4 * trim_s + 2.0:
        raise ZgtoolError(f"{log.source}: field 't_s': {log.duration_s:.1f} s is too short to replay "
                          f"(needs > {4 * trim_s + 2.0:.0f} s)")
    if not 2.5 * cutoff_hz < fs:
        raise ZgtoolError(f"{log.source}: field 't_s': sample rate {fs:.1f} Hz too low for a {cutoff_hz} Hz low-pass")
    # 4th-order Butterworth, run forward and backward: zero phase, effective order 8.
    sos = signal.butter(4, cutoff_hz, fs=fs, output="sos")
    m_step = max(1, int(round(fs / model_rate_hz)))
    d_step = m_step * max(1, int(round(fs / m_step / rate_hz)))
    index = np.arange(0, t.size, d_step)
    model_index = np.arange(0, t.size, m_step)
    sos_model = signal.butter(4, cutoff_hz, fs=fs / m_step, output="sos")
    q = log.stack(QUAT)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    rot = rotation_matrices(q)
    vel = log.stack(VEL)
    g_ned = np.array([0.0, 0.0, G0])
    # Raw central differences are noisy, but the low-pass below is linear, so filtering the
    # difference equals differencing the filtered velocity; it is filtered once, like the model.
    acc_ned = np.gradient(vel, t, axis=0)
    kin_full = np.einsum("nji,nj->ni", rot, acc_ned - g_ned)          # R^T (dv/dt - g)
    gyro = log.stack(GYRO)
    has_pos = all(name in log for name in SERVO_POS)
    x = _plant_states(log, q, rot, vel, gyro)
    mode_full = np.asarray(log.mode, dtype=object) if log.mode is not None else np.full(t.size, "", dtype=object)
    cd = np.where(mode_full == "braking", vehicle.airframe.air_brake_drag_coefficient,
                  vehicle.airframe.drag_coefficient).astype(float)
    # The model sees the low-passed height: raw position noise near the ground would otherwise
    # switch the contact spring (newtons per centimetre) on and off; the filtered height has it
    # at well under a centimetre, and nothing else in the plant cares about centimetres.
    x[:, 2] = signal.sosfiltfilt(sos, x[:, 2])
    height = -x[:, 2]
    keep = ((t >= t[0] + trim_s) & (t <= t[-1] - trim_s) & ~np.isin(mode_full, EXCLUDED_MODES) & ~long_gaps
            & (height > MIN_HEIGHT_M)
            & (np.arange(t.size) >= initial_contact(height, signal.sosfiltfilt(sos, vel, axis=0), fs)))
    keep = keep.astype(float)
    support_full = masked_lowpass(sos, keep, keep, 1.0)
    use_full = (keep > 0.5) & (support_full >= MIN_FILTER_SUPPORT)
    use = use_full[index]
    if use.sum() < MIN_USED_SAMPLES:
        raise ZgtoolError(f"{log.source}: field 'pos_d_m': {int(use.sum())} airborne samples at {fs / d_step:.0f} Hz "
                          f"left to replay ({bridged} missing samples bridged); the fit needs {MIN_USED_SAMPLES}")
    lp = lambda a: masked_lowpass(sos, a, keep, support_full)[index]  # noqa: E731
    has_rpm = all(name in log for name in ROTOR_RPM)
    rpm = log.stack(ROTOR_RPM).mean(axis=1) / vehicle.rotor.speed_rpm if has_rpm else None
    alpha = np.gradient(masked_lowpass(sos, gyro, keep, support_full), t, axis=0)[index]
    sigma = measurement_noise(log, sos, cutoff_hz, rpm, has_pos, log.stack(ACC) - kin_full)
    data = ReplayData(t[index], x, lp(log.stack(ACC)), lp(kin_full), alpha, cd, mode_full[index], use, t,
                      log.stack(SERVO_CMD), log.stack(SERVO_POS) if has_pos else None, index, sos, use_full,
                      model_index, sos_model, index // m_step, None if rpm is None else lp(rpm), sigma,
                      independent_fraction(sos, fs, fs / d_step), bridged, log.source,
                      tuple(float(w) for w in wind_ned_mps), keep, support_full)
    x[:, 13:17] = data.servo_pos_us if has_pos else full_servo_positions(data, vehicle)
    return data


def measurement_noise(log: FlightLog, sos, cutoff_hz: float, rpm, has_pos: bool, sens_full) -> dict[str, float]:
    """Measurement noise (1 sigma) of each compared channel after the low-pass, from the white
    density of its raw signal's high band (zgtool.diagnosis.noise). The kinematic channel's source
    is the velocity (NED; body x, y take the horizontal mean), differentiated. The sensor channel
    (accelerometer minus kinematic specific force, ``sens_full``) carries no signal: its noise is
    read from its whole spectrum (``filtered_variance``), coloured or not."""
    fs = log.rate_hz
    lo = HF_BAND_START_CUTOFFS * cutoff_hz
    b_id, b_diff = noise_bandwidth_hz(sos, fs), noise_bandwidth_hz(sos, fs, derivative=True)
    out = {}
    for a, s0 in zip("xyz", white_density(log.stack(ACC), fs, lo)):
        out[f"acc_{a}"] = float(np.sqrt(s0 * b_id))
    sv = white_density(log.stack(VEL), fs, lo)
    for a, s0 in zip("xyz", (0.5 * (sv[0] + sv[1]),) * 2 + (sv[2],)):
        out[f"kin_{a}"] = float(np.sqrt(s0 * b_diff))
    for a, var in zip("xyz", filtered_variance(sens_full, fs, sos)):
        out[f"sens_{a}"] = float(np.sqrt(var))
    if has_pos:
        for i, s0 in enumerate(white_density(log.stack(SERVO_POS), fs, lo)):
            out[f"servo_{i + 1}"] = float(np.sqrt(s0 * b_id))
    if rpm is not None:
        out["rpm"] = float(np.sqrt(white_density(rpm, fs, lo)[0] * b_id))
    return out


def initial_contact(height_m: np.ndarray, vel_ned_mps: np.ndarray, rate_hz: float) -> int:
    """Samples on the ground the log starts with (``REST_SPEED_MPS``, ``GROUND_WINDOW_S``): 0 when
    it starts moving."""
    moving = np.linalg.norm(vel_ned_mps, axis=1) >= REST_SPEED_MPS
    rest = int(np.argmax(moving)) if moving.any() else moving.size
    if rest == 0 or rest == moving.size:
        return rest
    ground = float(np.median(height_m[max(0, rest - int(GROUND_WINDOW_S * rate_hz)):rest]))
    up = height_m[rest:] > ground + MIN_HEIGHT_M
    return rest + (int(np.argmax(up)) if up.any() else up.size)


def _plant_states(log: FlightLog, q, rot, vel, gyro) -> np.ndarray:
    """(N, 18) plant states from the log (servo and energy columns filled later)."""
    x = np.zeros((log.t_s.size, 18))
    x[:, 0:3] = log.stack(POS)
    x[:, 3:6] = np.einsum("nji,nj->ni", rot, vel)                     # body velocity R^T v
    x[:, 6:10] = q
    x[:, 10:13] = gyro
    return x


def rotation_matrices(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) body->NED matrices of unit quaternions [w, x, y, z] (zgtool.dynamics.quaternion)."""
    return np.stack([np.asarray(rotation_matrix(*row)).reshape(3, 3) for row in q])


def servo_defaults(vehicle) -> tuple[float, float, float]:
    """(time constant s, deadband us, delay s) the vehicle's model uses, its [effects] included."""
    a = actuator_params(vehicle, build_model(vehicle))   # the plant's rule (zgtool.dynamics.model)
    return a.time_constant_s, a.deadband_us, a.delay_s


def full_servo_positions(data: ReplayData, vehicle, time_constant_s=None, deadband_us=None, delay_s=None):
    given = (time_constant_s, deadband_us, delay_s)
    tau0, width0, delay0 = servo_defaults(vehicle) if None in given else given
    tau = tau0 if time_constant_s is None else time_constant_s
    width = width0 if deadband_us is None else deadband_us
    delay_s = delay0 if delay_s is None else delay_s
    out = np.empty_like(data.servo_cmd_us)
    for i in range(4):
        x0 = None if data.servo_pos_us is None else float(data.servo_pos_us[0, i])
        out[:, i] = simulate_servo(data.full_t_s, data.servo_cmd_us[:, i], tau, width, delay_s=delay_s,
                                   initial_position_us=x0)
    return out


@dataclass(frozen=True)
class ModelOutput:
    specific_force: np.ndarray   # (n, 3) body (m/s^2)
    alpha: np.ndarray            # (n, 3) angular acceleration (rad/s^2)
    thrust_n: np.ndarray         # (n,) total rotor thrust (N)
    energy_j: np.ndarray         # (n,) shaft energy drawn (J)


@dataclass(frozen=True)
class MomentumInflow:
    """Rotor inflow by blade-element momentum theory (``zgtool.models.inflow``), applied on top of
    the plant's thrust: blade solidity times lift-curve slope, disk area, tip speed."""

    solidity_lift_slope: float
    area_m2: float
    tip_speed_mps: float

    @classmethod
    def of(cls, vehicle, solidity_lift_slope: float) -> "MomentumInflow":
        r = vehicle.rotor
        return cls(float(solidity_lift_slope), r.disk_area_m2, r.speed_rpm * np.pi / 30.0 * r.diameter_m / 2.0)


def model_output(data: ReplayData, plant: PlantParams, positions: np.ndarray | None = None,
                 angular: bool = True, inflow: MomentumInflow | None = None) -> ModelOutput:
    """The plant's specific force and angular acceleration along the log (equation error's model side).

    Evaluated at the full log rate, then low-passed and decimated like the measurements (the
    thrust curve is non-linear: filtering the states first would bias the fast transients).
    Energy is integrated sample by sample with the model's own shaft power (forward Euler).
    ``positions`` (full rate, us) replace the servo positions of the log; ``angular`` False
    leaves the angular acceleration out (NaN; diagnose compares forces only); ``inflow`` replaces
    each rotor's thrust by the momentum-theory thrust at its axial speed."""
    x = np.ascontiguousarray(data.x_full[data.model_index])
    if positions is not None:
        x = x.copy()
        x[:, 13:17] = positions[data.model_index]
    t, cd = data.full_t_s[data.model_index], data.drag_cd[data.model_index]
    pv, tt, qt = plant.packed
    mom = np.zeros(3) if inflow is None else np.array([inflow.solidity_lift_slope, inflow.area_m2,
                                                        inflow.tip_speed_mps])
    wind = np.asarray(data.wind_ned_mps, dtype=float)
    sf, alpha, thrust, energy = _replay_loads_k(x, np.ascontiguousarray(t), np.ascontiguousarray(cd), pv, tt, qt, mom,
                                                wind)
    dec = data.dec_in_model
    alpha_dec = data.lowpass_decimate_model(alpha) if angular else np.full((dec.size, 3), np.nan)
    return ModelOutput(data.lowpass_decimate_model(sf), alpha_dec, thrust[dec], energy[dec])


@njit(cache=True, error_model="numpy")
def _replay_loads_k(x, t, cd, pv, tt, qt, mom, wind):
    """The plant's own force kernel (zgtool.dynamics.plant._forces_k) along the logged states:
    specific force, angular acceleration (Euler's rigid-body equations, as the plant writes them,
    seed Eq. "angkin"), total thrust, and the shaft energy drawn (forward Euler of the power).
    ``mom`` (solidity x lift slope, disk area, tip speed; 0: off): each rotor's thrust replaced by
    the momentum-theory thrust at the body's axial air speed, forces and moments corrected by the
    difference; ``wind`` the mean wind (NED), as the plant's input takes it."""
    n = x.shape[0]
    sf, alpha = np.empty((n, 3)), np.empty((n, 3))
    thrust, energy = np.empty(n), np.empty(n)
    r, fm, thrusts, torques = np.empty(9), np.empty(6), np.empty(4), np.empty(4)
    u = np.zeros(N_INPUT)
    u[8:12] = 1.0
    u[13:16] = wind
    row = np.empty(x.shape[1])
    m, ixx, iyy, izz = pv[_P_MASS], pv[_P_IXX], pv[_P_IYY], pv[_P_IZZ]
    e = 0.0
    for k in range(n):
        for j in range(x.shape[1]):
            row[j] = x[k, j]
        row[17] = e
        u[12] = cd[k]
        density = air_density_k(-row[2])
        power = _forces_k(row, u, pv, tt, qt, density, r, fm, thrusts, torques)
        if mom[0] > 0.0:
            climb = r[2] * wind[0] + r[5] * wind[1] + r[8] * wind[2] - row[5]   # -(w - wind_z), body axes
            for i in range(4):
                d_t = momentum_thrust(thrusts[i], climb, density, mom[1], mom[2], mom[0]) - thrusts[i]
                thrusts[i] += d_t
                fm[2] -= d_t
                fm[3] -= _SY[i] * pv[_P_AY] * d_t
                fm[4] += _SX[i] * pv[_P_AX] * d_t
        sf[k, 0], sf[k, 1], sf[k, 2] = fm[0] / m, fm[1] / m, fm[2] / m
        p, q, rr = row[10], row[11], row[12]
        alpha[k, 0] = q * rr * (iyy - izz) / ixx + fm[3] / ixx
        alpha[k, 1] = p * rr * (izz - ixx) / iyy + fm[4] / iyy
        alpha[k, 2] = p * q * (ixx - iyy) / izz + fm[5] / izz
        thrust[k] = thrusts[0] + thrusts[1] + thrusts[2] + thrusts[3]
        energy[k] = e
        if k + 1 < n:
            e += power * (t[k + 1] - t[k])
    return sf, alpha, thrust, energy


def vehicle_plant(vehicle) -> PlantParams:
    """The plant of the vehicle as given (its [effects] included): the model diagnose starts from."""
    return build_model(vehicle).plant


# --- `zgtool simulate --replay LOG`: residual report ------------------------------------------

#: Tolerances of the time-in-tolerance figure, per signal kind: a few times the noise floor of
#: the low-passed equation error on simulated flights with the model as flown (accelerometer
#: ~0.005-0.02 m/s^2, kinematic ~0.05 m/s^2, servo read-back 0.3 us, 1 sigma).
TOLERANCE = {"acc": 0.1, "kin": 0.25, "alpha": 0.5, "servo": 2.0, "vel": 0.3}
#: Trajectory replay: open-loop window length (s), each re-initialised from the logged state.
WINDOW_S = 1.0


def signal_metrics(measured: np.ndarray, residual: np.ndarray, tol: float) -> dict:
    """NRMSE (RMS residual / range of the measured signal), VAF (variance accounted for,
    1 - var(res)/var(meas), in %; Ljung, System Identification, 2nd ed., sec. 16.6 uses both),
    and the fraction of samples with |residual| <= tol."""
    rng = float(np.ptp(measured)) if measured.size else 0.0
    rmse = float(np.sqrt(np.mean(residual ** 2))) if residual.size else float("nan")
    var_m = float(np.var(measured)) if measured.size else 0.0
    return {"rmse": rmse, "nrmse": rmse / rng if rng > 0 else float("nan"),
            "vaf_pct": 100.0 * (1.0 - float(np.var(residual)) / var_m) if var_m > 0 else float("nan"),
            "time_in_tolerance": float(np.mean(np.abs(residual) <= tol)) if residual.size else float("nan"),
            "tolerance": tol, "samples": int(residual.size)}


def trajectory_replay(data: ReplayData, plant: PlantParams, vehicle, window_s: float = WINDOW_S,
                      dt_s: float = 0.004) -> dict[str, np.ndarray]:
    """Short open-loop simulations: from the logged state at each window start, the plant is
    driven by the logged servo commands (backlash of the vehicle's deadband, then the plant's
    own lag state, as the simulator's servo chain) for ``window_s``; returns the NED velocity
    error at the window ends, with their times."""
    from zgtool.dynamics.plant import rk4_steps
    from zgtool.models.servo import backlash

    tau, width, delay = servo_defaults(vehicle)
    t = data.full_t_s
    targets = np.column_stack([backlash(data.servo_cmd_us[:, i], width, data.x_full[0, 13 + i]) for i in range(4)])
    shift = int(round(delay / np.median(np.diff(t))))
    if shift:
        targets = np.vstack([np.repeat(targets[:1], shift, axis=0), targets[:-shift]])
    n_win = max(1, int(round(window_s / np.median(np.diff(t)))))
    ends, errors = [], []
    pv, tt, qt = plant.packed
    u = np.zeros(N_INPUT)
    u[4:12] = (*[1.0 / tau] * 4, 1.0, 1.0, 1.0, 1.0)
    u[13:16] = data.wind_ned_mps
    for start in range(0, t.size - n_win, n_win):
        if not data.use_full[start:start + n_win + 1].all():
            continue
        x = data.x_full[start].copy()
        x[17] = 0.0
        for k in range(start, start + n_win):
            u[0:4], u[12] = targets[k], data.drag_cd[k]
            h = t[k + 1] - t[k]
            steps = max(1, int(round(h / dt_s)))
            x = rk4_steps(x, u, pv, tt, qt, h / steps, steps)   # the simulator's compiled RK4
        r = np.asarray(rotation_matrix(*x[6:10])).reshape(3, 3)
        ref = data.x_full[start + n_win]
        r_ref = np.asarray(rotation_matrix(*ref[6:10])).reshape(3, 3)
        errors.append(r @ np.asarray(x[3:6]) - r_ref @ ref[3:6])
        ends.append(t[start + n_win])
    return {"t_s": np.asarray(ends), "vel_error_ned_mps": np.asarray(errors).reshape(-1, 3)}


@dataclass(frozen=True, eq=False)
class ReplayReport:
    """Per-signal residuals of the force and trajectory replay, per mission phase."""

    signals: dict                 # signal -> phase -> metrics
    series: dict                  # arrays for the figures: t_s, measured, model per signal
    trajectory: dict              # window ends and velocity errors
    faults: tuple[dict, ...]
    fault_detector: str           # over what it ran and which rotor it flagged when, or why it did not run
    source: str
    bridged_samples: int = 0      # missing samples bridged before filtering (zgtool.diagnosis.replay.bridge_missing)

    def to_dict(self) -> dict:
        traj = self.trajectory
        err = np.linalg.norm(traj["vel_error_ned_mps"], axis=1) if traj["t_s"].size else np.zeros(0)
        return {"source": self.source, "signals": self.signals, "faults": list(self.faults),
                "fault_detector": self.fault_detector, "bridged_samples": self.bridged_samples,
                "trajectory_replay": {"window_s": WINDOW_S, "windows": int(err.size),
                                      "vel_error_rms_mps": float(np.sqrt(np.mean(err ** 2))) if err.size else None,
                                      "vel_error_max_mps": float(err.max()) if err.size else None}}


def _phase_table(measured, residual, mode, use, tol) -> dict:
    out = {"all": signal_metrics(measured[use], residual[use], tol)}
    for phase in dict.fromkeys(mode[use]):
        sel = use & (mode == phase)
        if phase and sel.sum() >= 3:
            out[str(phase)] = signal_metrics(measured[sel], residual[sel], tol)
    return out


def sample_convention(log: FlightLog, vehicle) -> int:
    """Which sample a command first shows in: 0 if position[k] already reflects command[k]
    (bench convention), 1 if only commands up to k-1 (the simulator's log). Chosen by which
    servo-model replay of the first rotor fits the read-back better (one-sample advance or not)."""
    tau, width, delay = servo_defaults(vehicle)
    t, cmd, pos = log.t_s, log[SERVO_CMD[0]], log[SERVO_POS[0]]
    dt = float(np.median(np.diff(t)))
    err = [float(np.mean((simulate_servo(t, cmd, tau, width, delay_s=delay - shift * dt,
                                         initial_position_us=float(pos[0])) - pos) ** 2)) for shift in (1, 0)]
    return int(np.argmin(err))


def run_fault_detector(log: FlightLog, vehicle) -> tuple[tuple[dict, ...], str]:
    """The online servo fault detector (zgtool.safety.fault_detector) over the log's commands
    and read-back positions, sample by sample, as the flight computer runs it."""
    if not all(name in log for name in SERVO_POS):
        return (), "not run: the log has no servo_pos_us_* read-back"
    cmd, pos = log.stack(SERVO_CMD), log.stack(SERVO_POS)
    det = ServoFaultDetector.from_vehicle(vehicle, 1.0 / log.rate_hz, noise_sigma_us(pos),
                                          sample_delay=sample_convention(log, vehicle))
    events = det.run(log.t_s, cmd, pos)
    faults = tuple({"rotor": e.rotor, "kind": "servo_fault", "injected_s": None, "detected_s": e.detected_s,
                    "first_exceed_s": e.first_exceed_s, "peak_residual_us": e.peak_residual_us} for e in events)
    span = f"{log.t_s[0]:.2f}-{log.t_s[-1]:.2f} s, 4 rotors"
    if not faults:
        return faults, f"ran over {span}: no rotor flagged"
    return faults, f"ran over {span}: " + "; ".join(f"rotor {f['rotor']} flagged at {f['detected_s']:.3f} s "
                                                     f"(first exceeded {f['first_exceed_s']:.3f} s)" for f in faults)


def replay_report(log: FlightLog, vehicle) -> ReplayReport:
    """Force replay + trajectory replay + fault detector of one log against ``vehicle``."""
    data = prepare(log, vehicle)
    plant = vehicle_plant(vehicle)
    out = model_output(data, plant)
    bias = np.asarray(build_model(vehicle).effects.accel_bias_mps2)
    signals, series = {}, {"t_s": data.t_s, "use": data.use, "mode": data.mode}
    for i, a in enumerate("xyz"):
        for kind, meas, model in (("acc", data.acc_meas[:, i], out.specific_force[:, i] + bias[i]),
                                  ("kin", data.kin_sf[:, i], out.specific_force[:, i]),
                                  ("alpha", data.alpha_kin[:, i], out.alpha[:, i])):
            signals[f"{kind}_{a}"] = _phase_table(meas, meas - model, data.mode, data.use, TOLERANCE[kind])
            series[f"{kind}_{a}"] = (meas, model)
    if data.positions_measured:
        model_pos = full_servo_positions(data, vehicle)
        mode_full = np.asarray(log.mode, dtype=object) if log.mode is not None else np.full(log.t_s.size, "", object)
        for i in range(4):
            meas = data.servo_pos_us[:, i]
            signals[f"servo_{i + 1}"] = _phase_table(meas, meas - model_pos[:, i], mode_full, data.use_full,
                                                     TOLERANCE["servo"])
    faults, status = run_fault_detector(bridge_missing(log, np.inf)[0], vehicle)
    return ReplayReport(signals, series, trajectory_replay(data, plant, vehicle), faults, status, str(log.source),
                        data.bridged_samples)


def log_geofence(log: FlightLog, vehicle) -> dict:
    """Where the logged flight went against the vehicle's geofence cylinder (SPEC simulate keys)."""
    pos = log.stack(POS)
    radius = np.hypot(pos[:, 0], pos[:, 1])
    alt = -pos[:, 2]
    g = vehicle.geofence
    inside = bool(np.all(radius <= g.radius_m) and np.all(alt <= g.ceiling_m) and np.all(alt >= g.floor_m - 0.05))
    return {"inside": inside, "max_radius_m": float(radius.max()), "max_altitude_m": float(alt.max()),
            "radius_m": g.radius_m, "ceiling_m": g.ceiling_m}


def replay_summary(log: FlightLog, vehicle) -> tuple[ReplayReport, dict]:
    """``zgtool simulate --replay``'s result: the replay report and its JSON (SPEC simulate keys)."""
    report = replay_report(log, vehicle)
    filled = bridge_missing(log, np.inf)[0]
    out = {**report.to_dict(), "faults": list(report.faults), "geofence": log_geofence(filled, vehicle),
           "exit_status": "replayed", "vehicle": vehicle.source}
    out["microgravity"] = assess_log(filled, vehicle).to_dict()
    return report, out
