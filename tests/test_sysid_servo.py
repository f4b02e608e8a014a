"""Servo model (backlash + delay + first-order lag), its identification, and ``zgtool sysid servo``."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from scipy import signal
from typer.testing import CliRunner

from zgtool.cli.main import app
from zgtool.errors import ZgtoolError
from zgtool.sysid.servo import ServoData, ServoIdentifier, identify_servo, load_servo_data
from zgtool.models.servo import (backlash, empirical_frequency_response, frequency_response,
                                      simulate_servo)

NEUTRAL = 1500.0


def log_sweep(rate_hz, duration_s, amp_us, rng=None, jitter=0.0, f0=0.1, f1=12.0):
    """Logarithmic sine sweep f0..f1 (SPEC section 3 shape), PWM rounded to whole microseconds.

    Phase of an exponential chirp: 2 pi f0 T / ln(f1/f0) (exp(t ln(f1/f0) / T) - 1).
    ``jitter``: each time stamp moved by up to +-jitter sample periods (uneven sampling).
    """
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    if jitter:
        t = t + rng.uniform(-jitter, jitter, t.size) / rate_hz
    k = np.log(f1 / f0)
    phase = 2 * np.pi * f0 * duration_s / k * (np.exp(t / duration_s * k) - 1.0)
    return t, np.round(NEUTRAL + amp_us * np.sin(phase))


def synthetic(rng, tau, width, rate_hz, noise_us, amp_us, duration_s=12.0, gain=0.98, offset=2.0,
              delay=0.0, jitter=0.0):
    t, u = log_sweep(rate_hz, duration_s, amp_us, rng, jitter)
    y = simulate_servo(t, u, tau, width, gain, delay, offset, center_us=NEUTRAL)
    return ServoData(t, u, y + noise_us * rng.standard_normal(t.size))


def run_cli(*args):
    return CliRunner().invoke(app, ["sysid", "servo", *map(str, args)])


# ------------------------------------------------------------------------------------ the model

def test_backlash_play_operator_by_hand():
    # width 2 (r = 1): the output waits until the input has crossed the band, then trails it by r
    u = np.array([0, 1, 2, 3, 2, 1, 0, -1, 0], dtype=float)
    assert backlash(u, 2.0, 0.0).tolist() == [0, 0, 1, 2, 2, 2, 1, 0, 0]
    assert backlash(u, 0.0, 0.0).tolist() == u.tolist()          # zero width: identity


def test_lag_step_is_exact_on_uneven_samples(rng):
    # ZOH discretisation is exact: a step through 1/(tau s+1) is 1 - exp(-t/tau) at any sample
    t = np.sort(np.concatenate([[0.0], rng.uniform(0.0, 1.0, 400)]))
    u = np.ones_like(t)
    y = simulate_servo(t, u, 0.07, 0.0, initial_position_us=0.0)
    assert np.max(np.abs(y - (1 - np.exp(-t / 0.07)))) < 1e-12


def test_delay_is_exact_between_samples():
    # A delay of 3.3 samples: the held input switches inside a step and the step is split there
    t = np.arange(0.0, 0.5, 0.002)
    u = np.where(t >= 0.1, 10.0, 0.0)
    y = simulate_servo(t, u, 0.05, 0.0, delay_s=0.0066)
    on = 0.1 + 0.0066
    expected = np.where(t > on, 10.0 * (1 - np.exp(-(t - on) / 0.05)), 0.0)
    assert np.max(np.abs(y - expected)) < 1e-10
    # continuous in the delay: a 1 us change moves the output by at most slope (10/0.05 us/s) x 1 us
    y2 = simulate_servo(t, u, 0.05, 0.0, delay_s=0.0066 + 1e-6)
    assert np.max(np.abs(y2 - y)) <= 200.0 * 1e-6 * 1.001


def test_lag_matches_scipy_zoh_lsim(rng):
    # scipy's lsim (matrix exponential, zero-order hold) as an independent implementation
    t = np.arange(0.0, 3.0, 0.004)
    u = rng.normal(0.0, 10.0, t.size)
    _, y_ref, _ = signal.lsim(([1.0], [0.12, 1.0]), u, t, interp=False)
    y = simulate_servo(t, u, 0.12, 0.0, initial_position_us=0.0)
    assert np.max(np.abs(y - y_ref)) < 1e-9


def test_backlash_reduces_slow_sine_amplitude_by_half_width():
    # For a sine much slower than the lag the output peaks at gain (A - w/2) on both sides
    t = np.arange(0.0, 20.0, 0.001)
    u = NEUTRAL + 30.0 * np.sin(2 * np.pi * 0.1 * t)
    y = simulate_servo(t, u, 0.005, 8.0, gain=1.0, center_us=NEUTRAL)
    late = t > 5.0
    # lag error at the peak: ~tau * A w^2 / 2-ish, under 0.01 us here
    assert abs((y[late].max() - NEUTRAL) - 26.0) < 0.02
    assert abs((NEUTRAL - y[late].min()) - 26.0) < 0.02


def test_empirical_frequency_response_recovers_first_order():
    # noiseless linear servo: H1 equals the ZOH-sampled lag, whose half-sample hold adds a phase
    # of -pi f dt. Windowed (4 s) estimates of a chirp are biased a little by leakage while the
    # frequency moves within a window (seen: 0.6 % in magnitude, 1.3 degrees): 1 % and 2 degrees.
    t, u = log_sweep(500.0, 60.0, 50.0)
    y = simulate_servo(t, u, 0.075, 0.0)
    f, h, coh, _ = empirical_frequency_response(t, u, y, gap_s=0.01)
    band = (f > 0.3) & (f < 10.0)
    ref = frequency_response(f[band], 0.075)
    assert np.all(coh[band] > 0.99)
    assert np.max(np.abs(np.abs(h[band]) / np.abs(ref) - 1)) < 0.01
    zoh_deg = -180.0 * f[band] * 0.002
    assert np.max(np.abs(np.degrees(np.angle(h[band] / ref)) - zoh_deg)) < 2.0


# ------------------------------------------------------------------------------ identification

RECOVERY_CASES = [
    # tau_s, width_us, rate_hz, noise_us, amp_us
    (0.03, 0.0, 200, 1.0, 20),
    (0.2, 15.0, 1000, 1.0, 20),
    (0.2, 0.0, 200, 0.3, 120),
    (0.03, 15.0, 1000, 1.0, 120),
    (0.075, 5.0, 500, 1.0, 20),
    (0.1, 10.0, 300, 0.5, 40),
]


@pytest.mark.parametrize("tau, width, rate, noise, amp", RECOVERY_CASES)
def test_recovers_truth_within_its_noise(tau, width, rate, noise, amp, rng):
    fit = identify_servo(synthetic(rng, tau, width, rate, noise, amp)).result_
    se = fit.stderr
    # 3 standard errors plus a bias bound. Over 30 seeds (white noise) the spread of tau, width
    # and gain matched the HAC standard errors to within 15 %, and the mean errors were at most
    # 0.0007 tau, 0.02 us and 0.0005 in gain (noise on a quantised command biases the width
    # slightly): so bounds of 0.2 % tau, 0.05 us and 0.001.
    assert abs(fit.time_constant_s - tau) < 3 * se["time_constant_s"] + 0.002 * tau
    assert abs(fit.deadband_us - width) < 3 * se["deadband_us"] + 0.05
    assert abs(fit.gain - 0.98) < 3 * se["gain"] + 0.001
    # informative, not vacuous: sigma / sqrt(n) sized errors, far below the values
    assert se["time_constant_s"] < 0.01 * tau and se["deadband_us"] < 0.1
    # white measurement noise: the residual is white and its rms is the noise (n = 2400..12000,
    # relative sd of an rms 1/sqrt(2n) < 1.5 %, 5 % allowed)
    assert fit.ljung_box["p_value"] > 0.001
    assert abs(fit.residual_rms_us / noise - 1) < 0.05


def test_uneven_sampling_gap_and_offset(rng):
    # +-30 % time jitter, 1.5 s cut out of the record, 7 us offset, gain 0.95
    t, u = log_sweep(400.0, 25.0, 40.0, rng, jitter=0.3)
    y = simulate_servo(t, u, 0.09, 6.0, 0.95, 0.0, 7.0, center_us=NEUTRAL) + 0.5 * rng.standard_normal(t.size)
    keep = (t < 11.0) | (t > 12.5)
    fit = identify_servo(ServoData(t[keep], u[keep], y[keep]), preferred_center_us=NEUTRAL).result_
    se = fit.stderr
    assert fit.data_summary["n_segments"] == 2
    assert abs(fit.time_constant_s - 0.09) < 3 * se["time_constant_s"] + 0.002 * 0.09
    assert abs(fit.deadband_us - 6.0) < 3 * se["deadband_us"] + 0.05
    assert abs(fit.gain - 0.95) < 3 * se["gain"] + 0.001
    assert abs(fit.offset_us - 7.0) < 3 * se["offset_us"] + 0.02


def test_delay_option_recovers_a_pure_delay(rng):
    data = synthetic(rng, 0.06, 4.0, 500, 0.5, 60, delay=0.02)
    fit = identify_servo(data, fit_delay=True).result_
    se = fit.stderr
    assert abs(fit.delay_s - 0.02) < 3 * se["delay_s"] + 1e-4
    assert abs(fit.time_constant_s - 0.06) < 3 * se["time_constant_s"] + 0.002 * 0.06
    # without --delay the delay may only move a sample: a 10-sample delay cannot be hidden
    plain = identify_servo(data).result_
    assert abs(plain.delay_s) <= 0.002 + 1e-12
    assert plain.fit_nrmse > 2 * fit.fit_nrmse


def test_sub_sample_alignment_is_estimated_without_delay_option(rng):
    # command acting half a sample before its stamp (the reference sweeps show this)
    data = synthetic(rng, 0.075, 5.0, 500, 0.3, 20, delay=-0.001)
    fit = identify_servo(data).result_
    assert abs(fit.delay_s + 0.001) < 3 * fit.stderr["delay_s"] + 2e-5
    assert abs(fit.deadband_us - 5.0) < 3 * fit.stderr["deadband_us"] + 0.05


def test_linear_fit_alone_is_biased_on_small_sweeps(rng):
    # +-20 us with a 5 us backlash: a linear lag books the backlash's phase lag as time constant
    fit = identify_servo(synthetic(rng, 0.075, 5.0, 500, 0.3, 20)).result_
    assert fit.linear_only["time_constant_s"] > 1.1 * 0.075
    assert fit.linear_only["fit_nrmse"] > 3 * fit.fit_nrmse
    assert abs(fit.time_constant_s - 0.075) < 3 * fit.stderr["time_constant_s"] + 0.002 * 0.075


@pytest.mark.parametrize("ar", [0.0, 0.9])
def test_standard_errors_match_the_spread(ar):
    # 20 seeded repeats; the spread of the estimates is compared with the mean standard error.
    # With 20 draws the sample sd has a relative sd of 1/sqrt(38) = 16 %: accept 0.55..1.6.
    # AR(1) noise (rho 0.9) makes the naive i.i.d. errors too small by sqrt((1-rho)/(1+rho))
    # = 0.23; the HAC errors must still match the spread.
    est, se = [], []
    for seed in range(20):
        r = np.random.default_rng(seed)
        t, u = log_sweep(200.0, 12.0, 30.0)
        e = signal.lfilter([np.sqrt(1 - ar ** 2)], [1, -ar], r.standard_normal(t.size))
        y = simulate_servo(t, u, 0.08, 6.0, center_us=NEUTRAL) + 0.8 * e
        fit = identify_servo(ServoData(t, u, y)).result_
        est.append([fit.time_constant_s, fit.deadband_us])
        se.append([fit.stderr["time_constant_s"], fit.stderr["deadband_us"]])
    ratio = np.std(est, axis=0, ddof=1) / np.mean(se, axis=0)
    assert np.all((ratio > 0.55) & (ratio < 1.6)), ratio


def test_block_bootstrap_agrees_with_hac(rng):
    data = synthetic(rng, 0.08, 6.0, 200, 0.8, 30, duration_s=12.0)
    hac = identify_servo(data).result_
    boot = identify_servo(data, bootstrap=20, rng=np.random.default_rng(5)).result_
    assert "bootstrap" in boot.uncertainty_method
    # 20 refits: relative sd of the bootstrap sd ~16 %; factor 2 either way
    for name in ("time_constant_s", "deadband_us", "gain"):
        assert 0.5 < boot.stderr[name] / hac.stderr[name] < 2.0
    assert boot.time_constant_s == hac.time_constant_s      # the point estimate is the same fit


def test_bootstrap_needs_an_injected_generator():
    with pytest.raises(ValueError):
        ServoIdentifier(bootstrap=10)


def test_drift_of_an_integrated_rate_is_fitted(rng):
    t, u = log_sweep(250.0, 20.0, 40.0)
    y = simulate_servo(t, u, 0.05, 3.0, center_us=NEUTRAL) + 0.4 * t + 0.3 * rng.standard_normal(t.size)
    data = ServoData(t, u, y, position_from_rate=True)
    fit = ServoIdentifier().fit(data).result_
    assert abs(fit.drift_us_per_s - 0.4) < 3 * fit.stderr["drift_us_per_s"] + 1e-3
    assert abs(fit.time_constant_s - 0.05) < 3 * fit.stderr["time_constant_s"] + 0.002 * 0.05


def test_result_dict_has_spec_keys_and_table(rng):
    est = identify_servo(synthetic(rng, 0.075, 5.0, 200, 0.5, 40, duration_s=10.0))
    d = est.result_.to_dict()
    for key in ("time_constant_s", "deadband_us", "gain", "fit_nrmse"):
        assert isinstance(d[key], float)
    json.dumps(d, allow_nan=False)
    table = est.result_.to_pandas()
    assert {"time_constant_s", "deadband_us", "gain"} <= set(table.parameter)
    row = table.set_index("parameter").loc["time_constant_s"]
    assert row.ci95_lo < row.value < row.ci95_hi
    # the fitted model reproduces the simulated trajectory it reports
    sim = est.result_.simulate(est.data_.t_s, est.data_.command_us, est.simulated_[0])
    assert np.max(np.abs(sim - est.simulated_)) < 1e-9


# ------------------------------------------------------------------------ reference sweeps (shared)

def test_reference_sweeps_agree_with_each_other_and_the_seed(shared_dir):
    fits = {}
    for name in ("small", "large"):
        data = load_servo_data(shared_dir / "reference" / f"servo_sweep_{name}.csv")
        fits[name] = identify_servo(data, preferred_center_us=NEUTRAL).result_
        # white residual at the noise level, the noise sd taken model-free from second
        # differences of the first 10 s (var of d2 of white noise = 6 sigma^2; there the sweep is
        # below 0.2 Hz and its own second difference is < 1e-4 us)
        noise = np.std(np.diff(data.position_us[data.t_s < 10.0], 2)) / np.sqrt(6)
        assert fits[name].ljung_box["p_value"] > 0.001
        assert fits[name].residual_rms_us < 1.1 * noise
    s, lg = fits["small"], fits["large"]
    for key, bias in (("time_constant_s", 0.002 * 0.075), ("deadband_us", 0.05), ("gain", 0.001)):
        gap = abs(getattr(s, key) - getattr(lg, key))
        assert gap < 3 * np.hypot(s.stderr[key], lg.stderr[key]) + bias, key
    # the seed: tau = 0.075 s, 5 us backlash (section "System Identification of actuators")
    for fit in (s, lg):
        assert abs(fit.time_constant_s - 0.075) < 3 * fit.stderr["time_constant_s"] + 0.002 * 0.075
        assert abs(fit.deadband_us - 5.0) < 3 * fit.stderr["deadband_us"] + 0.05


# ---------------------------------------------------------------------- real SG-90 step data (shared)

SG90_OPTS = ["--time-col", "1", "--command-col", "2", "--position-col", "3", "--time-unit", "ms",
             "--command-scale", "10.311", "--position-scale", "10.311", "--position-rate", "--delay"]


def test_sg90_step_response(shared_dir, tmp_path):
    # JasperGrant/SG-90-Servo-Characterization (no licence: read in place, never copied)
    src = shared_dir / "data" / "real" / "servo" / "sg90_jaspergrant" / "log.txt"
    if not src.is_file():
        pytest.skip("SG-90 log not present")
    out = tmp_path / "sg90.json"
    res = run_cli(src, *SG90_OPTS, "--json", out)
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    # the gyro first moves two samples (26 ms) after a command step: the delay is at least that
    assert 0.026 < d["delay_s"] < 0.15
    assert 0.01 < d["time_constant_s"] < 0.2
    # the source repo scales angle = 0.1 cumsum(gyro) at 13 ms: 7.5 deg/s per gyro unit, so a
    # servo that reaches its command shows a gain near 1/7.5 = 0.133 in these units
    assert 0.11 < d["gain"] < 0.17
    # a first-order lag is only an approximation of this rate-limited, overshooting servo
    assert 0.03 < d["fit_nrmse"] < 0.2
    assert not d["residual_whiteness"]["white_at_1pct"]


# ------------------------------------------------------------------------------------- input / CLI

def write_csv(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(f"{v}" for v in r) for r in rows) + "\n")
    return path


def sweep_rows(n=600, rate=200.0):
    t, u = log_sweep(rate, n / rate, 30.0)
    y = simulate_servo(t, u, 0.05, 2.0)
    return [(f"{a:.6f}", f"{b:.0f}", f"{c:.4f}") for a, b, c in zip(t, u, y)]


def test_cli_fits_and_writes_json_and_plot(tmp_path):
    src = write_csv(tmp_path / "sweep.csv", "t_s,command_us,position_us", sweep_rows(2000))
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    res = run_cli(src, "--json", tmp_path / "out.json", "--plot", tmp_path / "fig.png")
    assert res.exit_code == 0, res.output
    d = json.loads((tmp_path / "out.json").read_text())
    # noiseless apart from 1e-4 us rounding: the fit is exact to well under a percent
    assert abs(d["time_constant_s"] - 0.05) < 1e-3 and abs(d["deadband_us"] - 2.0) < 0.02
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert hashlib.sha256(src.read_bytes()).hexdigest() == digest      # input untouched


def test_flight_log_rotor_columns(tmp_path):
    rows = [(t, 0.0, c, p, c) for t, c, p in sweep_rows(1500)]
    src = write_csv(tmp_path / "flight.csv", "t_s,acc_x_mps2,servo_cmd_us_2,servo_pos_us_2,servo_cmd_us_1", rows)
    res = run_cli(src, "--rotor", "2", "--json", tmp_path / "o.json")
    assert res.exit_code == 0, res.output
    assert abs(json.loads((tmp_path / "o.json").read_text())["time_constant_s"] - 0.05) < 1e-3
    res = run_cli(src, "--rotor", "1")          # rotor 1 has no position channel
    assert res.exit_code == 1 and "servo_pos_us_1" in res.output


def test_headerless_table_with_ms_and_rate(tmp_path):
    t, u = log_sweep(200.0, 8.0, 30.0)
    y = simulate_servo(t, u, 0.05, 2.0)
    rate = np.gradient(y, t)          # a rate sensor; integrated back by the reader
    src = tmp_path / "bench.txt"
    src.write_text("\n".join(f"{1000 * a:.3f},{b:.0f},{c:.6f}" for a, b, c in zip(t, u, rate)) + "\n")
    data = load_servo_data(src, time_col="1", command_col="2", position_col="3", time_unit="ms",
                           position_is_rate=True)
    assert data.position_from_rate and abs(data.t_s[-1] - t[-1]) < 1e-9
    fit = identify_servo(data).result_
    # central differences then trapezoid integration smear over a sample: 5 % on tau
    assert abs(fit.time_constant_s - 0.05) < 0.0025


@pytest.mark.parametrize("header, rows, args, words", [
    ("t_s,command_us", [(i * 0.01, 1500) for i in range(100)], [], ["position_us", "missing"]),
    ("t_s,command_us,position_us", [(0, 1500, 1500), (0.01, 1501, 1500), (0.02, "abc", 1500)], [],
     ["command_us", "row 3", "abc"]),
    ("t_s,command_us,position_us", [(i * 0.01, 1500 + i % 2, 1500) for i in range(10)], [], ["too short"]),
    ("t_s,command_us,position_us", [(i * 0.01, 1500, 1500 + i % 3) for i in range(200)], [], ["no excitation"]),
    ("a,b,c", [(i * 0.01, 1500 + i % 7, 1500) for i in range(200)], ["--time-col", "a", "--command-col", "b",
                                                                     "--position-col", "zz"], ["zz", "no such column"]),
    ("a,b,c", [(0.0, 1500, 1500), (0.01, 1500, 1500), (0.01, 1501, 1500)] * 30,
     ["--time-col", "a", "--command-col", "b", "--position-col", "c"], ["'a'", "row 3", "increasing"]),
])
def test_bad_input_exits_1_with_one_line(tmp_path, header, rows, args, words):
    src = write_csv(tmp_path / "bad.csv", header, rows)
    res = run_cli(src, *args)
    assert res.exit_code == 1
    line = res.output.strip()
    assert "\n" not in line and "Traceback" not in line
    assert str(src) in line.replace("\n", "")
    for w in words:
        assert w in line


def test_output_may_not_overwrite_input(tmp_path):
    src = write_csv(tmp_path / "sweep.csv", "t_s,command_us,position_us", sweep_rows())
    res = run_cli(src, "--json", src)
    assert res.exit_code == 1 and "overwrite" in res.output


def test_library_refuses_non_finite_values():
    t = np.arange(100) * 0.01
    y = np.full(100, 1500.0)
    y[40] = np.nan
    with pytest.raises(ZgtoolError, match="row 41"):
        ServoData(t, 1500 + np.arange(100) % 5, y)


def _py(f):
    return getattr(f, "py_func", f)      # the plain-Python body of a numba kernel


def test_numpy_scan_fallback_equals_the_loops(rng):
    # without numba the model runs as prefix scans; they must be the same model to rounding
    from zgtool.models import servo as sm

    t = np.sort(rng.uniform(0.0, 5.0, 3000))
    u = np.round(NEUTRAL + 30 * np.sin(2 * np.pi * 0.7 * t) + 5 * rng.standard_normal(t.size))
    for width in (0.0, 3.7, 12.0):
        b = _py(sm._backlash_loop)(u, width, 1501.0)
        assert np.array_equal(sm._backlash_scan(u.copy(), width, 1501.0), b)
        for delay in (0.0, -0.0011, 0.0123, 0.3):
            for tau in (0.0, 0.075):
                ref = _py(sm._lag_loop)(t, b, tau, delay, 1490.0, 1501.0)
                assert np.max(np.abs(sm._lag_scan(t, b, tau, delay, 1490.0, 1501.0) - ref)) < 1e-9


def test_fit_is_the_same_without_numba(rng, monkeypatch):
    from zgtool.models import servo as sm

    data = synthetic(rng, 0.07, 4.0, 200, 0.5, 30, duration_s=8.0)
    with_numba = identify_servo(data).result_
    monkeypatch.setattr(sm, "HAVE_NUMBA", False)
    without = identify_servo(data).result_
    assert abs(without.time_constant_s - with_numba.time_constant_s) < 1e-3 * with_numba.stderr["time_constant_s"]
    assert abs(without.deadband_us - with_numba.deadband_us) < 1e-3 * with_numba.stderr["deadband_us"]


def test_unknown_figure_format_is_refused(tmp_path):
    src = write_csv(tmp_path / "sweep.csv", "t_s,command_us,position_us", sweep_rows())
    res = run_cli(src, "--plot", tmp_path / "fig.jpgx", "--json", tmp_path / "o.json")
    assert res.exit_code == 1 and "figure format" in res.output
    assert not (tmp_path / "o.json").exists()            # refused before any output
