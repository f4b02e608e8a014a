"""Static thrust curve: fit, model choice, inverse, stand files and the ``zgtool sysid thrust`` CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from zgtool.cli.main import app
from zgtool.constants import G0
from zgtool.errors import ZgtoolError
from zgtool.sysid import stand_io, thrust
from zgtool.models import thrust_models as tm
from zgtool.vehicle.load import reference_vehicle_path

REFERENCE = reference_vehicle_path().parent        # the reference bench data shipped in the package
SIGMA_N = 0.2          # stand noise of the synthetic curves (the reference stand's up/down pairs: ~0.2 N)
RIG_US = 1495.0


def momentum_truth(c):
    """Symmetric-blade BEMT/momentum curve (thrust_models.bem_momentum) with rigging offset."""
    u = (np.asarray(c, dtype=float) - RIG_US) / 400.0
    return 0.4 + 3.0 * u + 19.0 * np.sign(u) * (np.sqrt(1.0 + 11.0 * np.abs(u)) - 1.0) ** 2


def sinh_truth(c):
    """Odd, monotone, in none of the candidate families exactly."""
    u = (np.asarray(c, dtype=float) - RIG_US) / 400.0
    return 0.3 + 100.0 * np.sinh(1.8 * u) / np.sinh(1.8)


def sweep_up_down(step_us=20.0):
    up = np.arange(1100.0, 1900.0 + step_us / 2, step_us)
    return np.r_[up, up[-2::-1]]


def write_stand(path, command, thrust_n, torque=None):
    cols = ["command_us", "thrust_n"] + (["torque_nm"] if torque is not None else [])
    rows = [",".join(cols)]
    for i in range(len(command)):
        vals = [command[i], thrust_n[i]] + ([torque[i]] if torque is not None else [])
        rows.append(",".join(f"{v:.9g}" for v in vals))
    path.write_text("\n".join(rows) + "\n")
    return path


def run_cli(*args):
    return CliRunner().invoke(app, ["sysid", "thrust", *map(str, args)])


# ------------------------------------------------------------------------------- recovery of a curve

@pytest.mark.parametrize("truth", [momentum_truth, sinh_truth])
def test_recovers_known_curve_within_noise(truth, rng):
    c = sweep_up_down()
    y = truth(c) + rng.normal(0.0, SIGMA_N, c.size)
    fit = thrust.ThrustCurveEstimator().fit(c, y).result_
    grid = np.linspace(1100, 1900, 801)
    err = fit.thrust_n(grid) - truth(grid)
    # A least-squares fit with p parameters has an average pointwise standard error of
    # sigma sqrt(p / n) (p = 5..14 for the candidates chosen here, n = 81: 0.25..0.4 sigma), up
    # to ~3x that at the range ends where the leverage is largest. So: RMS over the grid within
    # 0.6 sigma, worst point within 2 sigma (over 30 seeds the worst seen were 0.47 and 1.58).
    assert np.sqrt(np.mean(err ** 2)) < 0.6 * SIGMA_N
    assert np.max(np.abs(err)) < 2.0 * SIGMA_N
    # The residual RMS estimates sigma: sqrt((n - p) / n) ~ 0.91..0.97 of it, relative sd
    # 1/sqrt(2 (n - p)) ~ 0.085; 3 sd either side.
    assert 0.7 * SIGMA_N < fit.rmse_n < 1.3 * SIGMA_N
    assert fit.invertible_range_us == (1100.0, 1900.0)   # truth is increasing everywhere


def test_physical_model_chosen_for_a_physical_curve(rng):
    c = sweep_up_down()
    fit = thrust.ThrustCurveEstimator().fit(c, momentum_truth(c) + rng.normal(0, SIGMA_N, c.size)).result_
    # The truth is in the bem_momentum family (5 parameters); the one-SE rule should not need more.
    assert fit.model == "bem_momentum"
    chosen = [s for s in fit.details["cv_scores"] if s["chosen"]]
    assert len(chosen) == 1 and chosen[0]["name"] == fit.model
    # The CV error of the true family is the noise: within 25% of sigma (81 points, 5 params).
    assert abs(chosen[0]["cv_rmse"] - SIGMA_N) < 0.25 * SIGMA_N


def test_inverse_and_slope_are_consistent(rng):
    c = sweep_up_down()
    fit = thrust.ThrustCurveEstimator().fit(c, momentum_truth(c) + rng.normal(0, SIGMA_N, c.size)).result_
    grid = np.linspace(*fit.invertible_range_us, 401)
    slope = fit.dthrust_dcommand(grid)
    # Newton-polished inverse: exact to rounding where the slope is not tiny.
    ok = slope > 1e-3
    assert np.max(np.abs(fit.command_us(fit.thrust_n(grid[ok])) - grid[ok])) < 1e-6
    # Analytic slope against a central difference (h = 1e-3 us: truncation ~h^2 f''' << 1e-6).
    h = 1e-3
    fd = (fit.thrust_n(grid[1:-1] + h) - fit.thrust_n(grid[1:-1] - h)) / (2 * h)
    assert np.max(np.abs(fd - slope[1:-1])) < 1e-5
    # Outside the thrust range the inverse clips to the range ends.
    assert fit.command_us(1e6) == pytest.approx(fit.invertible_range_us[1])
    assert fit.command_us(-1e6) == pytest.approx(fit.invertible_range_us[0])
    assert isinstance(fit.command_us(10.0), float) and isinstance(fit.thrust_n(1600.0), float)


@pytest.mark.parametrize("make", [
    lambda x, y: tm.fit_symmetric(x, y, "bem_odd", 400.0), lambda x, y: tm.fit_symmetric(x, y, "bem_even", 400.0),
    lambda x, y: tm.fit_momentum(x, y, 400.0), lambda x, y: tm.fit_poly(x, y, 7, 1500.0, 400.0),
    lambda x, y: tm.fit_spline(x, y, 6), lambda x, y: tm.fit_pchip(x, y, None)])
def test_every_model_float_path_matches_array_path_and_slope(make, rng):
    c = sweep_up_down()
    model = make(c, sinh_truth(c) + rng.normal(0, SIGMA_N, c.size))
    back = tm.model_from_dict(json.loads(json.dumps(model.to_dict())), "test")
    grid = np.linspace(1100.5, 1899.5, 97)
    as_array = model(grid)
    # The plain-float fast path and the vectorized path are two codings of one formula.
    assert np.allclose([model(float(v)) for v in grid], as_array, rtol=0, atol=1e-10)
    assert np.allclose([model.deriv(float(v)) for v in grid], model.deriv(grid), rtol=0, atol=1e-12)
    assert np.array_equal(back(grid), as_array)
    # Slope against a central difference; h = 1e-4 us keeps truncation far below 1e-6 N/us
    # (PCHIP and u|u| are only C1: one-sided kinks at knots/x0 are avoided by the half-us grid).
    h = 1e-4
    assert np.allclose((model(grid + h) - model(grid - h)) / (2 * h), model.deriv(grid), rtol=0, atol=1e-6)


def test_table_is_uniform_over_invertible_range(rng):
    c = sweep_up_down()
    q = 0.33 + 4.5 * ((c - RIG_US) / 400.0) ** 2
    fit = thrust.ThrustCurveEstimator().fit(c, momentum_truth(c) + rng.normal(0, SIGMA_N, c.size), q).result_
    cmd, t, torque = fit.table(101)
    assert cmd[0] == fit.invertible_range_us[0] and cmd[-1] == fit.invertible_range_us[1]
    assert np.allclose(np.diff(cmd), np.diff(cmd)[0])
    assert np.all(np.diff(t) > 0)
    # Noise-free quadratic torque: the fitted even model contains it, so recovery is to rounding.
    assert np.max(np.abs(torque - (0.33 + 4.5 * ((cmd - RIG_US) / 400.0) ** 2))) < 1e-6


def test_torque_missing_is_refused_when_asked(rng):
    c = sweep_up_down()
    fit = thrust.ThrustCurveEstimator().fit(c, momentum_truth(c) + rng.normal(0, SIGMA_N, c.size)).result_
    with pytest.raises(ZgtoolError, match="no torque"):
        fit.torque_nm(1500.0)
    with pytest.raises(ZgtoolError, match="no torque"):
        fit.table()


def test_hysteresis_between_passes(rng):
    c = sweep_up_down()
    up = np.r_[np.ones(41), -np.ones(40)]
    y = momentum_truth(c) + 0.5 * up + rng.normal(0, SIGMA_N, c.size)   # up pass 1.0 N above down
    hyst = thrust.ThrustCurveEstimator().fit(c, y).result_.details["thrust_hysteresis"]
    # 40 levels in both passes (1900 is only on the way up); mean of 40 differences of two
    # noisy points: sd = sigma sqrt(2) / sqrt(40) = 0.045 N; 4 sd tolerance.
    assert hyst["levels"] == 40
    assert hyst["mean_up_minus_down"] == pytest.approx(1.0, abs=4 * SIGMA_N * np.sqrt(2 / 40))


# --------------------------------------------------------------------------- inverse CSV, round trip

def test_inverse_csv_is_monotone_and_accurate(tmp_path):
    stand = REFERENCE / "thrust_stand.csv"
    inv = tmp_path / "inverse.csv"
    res = run_cli(stand, "--inverse", inv, "--json", tmp_path / "out.json", "--no-plot")
    assert res.exit_code == 0, res.stderr
    d = json.loads((tmp_path / "out.json").read_text())
    for key in ("model", "rmse_n", "invertible_range_us"):
        assert key in d
    table = np.loadtxt(inv, delimiter=",", skiprows=1)
    assert inv.read_text().splitlines()[0] == "thrust_n,command_us"
    assert np.all(np.diff(table[:, 0]) > 0) and np.all(np.diff(table[:, 1]) > 0)
    lo, hi = d["invertible_range_us"]
    assert table[0, 1] == pytest.approx(lo, abs=1e-3) and table[-1, 1] == pytest.approx(hi, abs=1e-3)
    fit = thrust.ThrustCurveFit.from_dict(d)
    t_lo, t_hi = fit.thrust_range_n
    probe = np.linspace(t_lo, t_hi, 40001)
    # The requirement: linear interpolation in the CSV reproduces thrust to 0.2% of its range.
    err = np.abs(fit.thrust_n(np.interp(probe, table[:, 0], table[:, 1])) - probe)
    assert err.max() <= 0.002 * (t_hi - t_lo)


def test_round_trip_fit_inverse_fit(rng, tmp_path):
    c = sweep_up_down()
    fit1 = thrust.ThrustCurveEstimator().fit(c, sinh_truth(c) + rng.normal(0, SIGMA_N, c.size)).result_
    table = np.loadtxt(thrust.inverse_csv_text(fit1).splitlines()[1:], delimiter=",")
    # The inverse table read back as a (noise-free) stand: thrust_n at command_us.
    stand = write_stand(tmp_path / "from_inverse.csv", table[::8, 1], table[::8, 0])
    fit2 = thrust.fit_stand_file(stand)
    grid = np.linspace(*fit1.invertible_range_us, 801)
    span = fit1.thrust_range_n[1] - fit1.thrust_range_n[0]
    # fit -> inverse -> fit gives back the curve within the inverse's 0.2% tolerance.
    assert np.max(np.abs(fit2.thrust_n(grid) - fit1.thrust_n(grid))) < 0.002 * span
    assert fit2.invertible_range_us[0] == pytest.approx(fit1.invertible_range_us[0], abs=0.5)
    assert fit2.invertible_range_us[1] == pytest.approx(fit1.invertible_range_us[1], abs=0.5)


def test_fit_file_round_trip_and_vehicle_toml(tmp_path):
    fit = thrust.fit_stand_file(REFERENCE / "thrust_stand.csv")
    fit.to_json(tmp_path / "fit.json")
    back = thrust.ThrustCurveFit.from_json(tmp_path / "fit.json")
    grid = np.linspace(1100, 1900, 321)
    assert np.array_equal(back.thrust_n(grid), fit.thrust_n(grid))       # JSON floats are exact
    assert np.array_equal(back.torque_nm(grid), fit.torque_nm(grid))
    assert back.invertible_range_us == fit.invertible_range_us
    toml = (REFERENCE / "vehicle.toml").read_text()
    toml = toml.replace('stand_csv = "thrust_stand.csv"', 'fit_json = "fit.json"')
    (tmp_path / "vehicle.toml").write_text(toml)
    from zgtool.vehicle import load_vehicle

    curve = load_vehicle(tmp_path / "vehicle.toml").thrust_curve.curve
    assert np.array_equal(curve.thrust_n(grid), fit.thrust_n(grid))


def test_fit_file_refused_when_not_a_fit(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"kind": "something else"}')
    with pytest.raises(ZgtoolError, match="kind"):
        thrust.ThrustCurveFit.from_json(bad)


# ------------------------------------------------------------------------------------- refusals

@pytest.mark.parametrize("shape", ["noise", "falling", "wavy"])
def test_nowhere_monotone_stand_is_refused(shape, rng):
    c = sweep_up_down()
    u = (c - 1500.0) / 400.0
    y = {"noise": np.zeros_like(u), "falling": -50.0 * u, "wavy": 10.0 * np.sin(6 * np.pi * u)}[shape]
    with pytest.raises(ZgtoolError, match="nowhere monotone"):
        thrust.ThrustCurveEstimator(source="stand.csv").fit(c, y + rng.normal(0, SIGMA_N, c.size))


@pytest.mark.parametrize("body, column, row", [
    ("command_us,torque_nm\n1100,0.1\n", "thrust_n", None),
    ("command_us,thrust_n\n1100,1.0\n1120,abc\n", "thrust_n", 2),
    ("command_us,thrust_n\n1100,1.0\n1120,2.0\n,3.0\n", "command_us", 3),
    ("command_us,thrust_n\n1100,1.0\n1120,NaN\n", "thrust_n", 2),
])
def test_bad_csv_names_file_column_row(tmp_path, body, column, row):
    path = tmp_path / "stand.csv"
    path.write_text(body)
    with pytest.raises(ZgtoolError) as exc:
        stand_io.read_stand(path)
    msg = str(exc.value)
    assert str(path) in msg and f"'{column}'" in msg
    if row is not None:
        assert f"row {row}" in msg


def test_cli_exit_codes(tmp_path, rng):
    c = sweep_up_down()
    good = write_stand(tmp_path / "good.csv", c, momentum_truth(c) + rng.normal(0, SIGMA_N, c.size))
    flat = write_stand(tmp_path / "flat.csv", c, rng.normal(0, SIGMA_N, c.size))
    res = run_cli(good, "--no-plot", "--fit-out", tmp_path / "fit.json")
    assert res.exit_code == 0 and (tmp_path / "fit.json").is_file()
    res = run_cli(flat, "--no-plot", "--json", tmp_path / "flat.json")
    assert res.exit_code == 1
    assert len(res.stderr.strip().splitlines()) == 1 and "nowhere monotone" in res.stderr
    assert not (tmp_path / "flat.json").exists()
    res = run_cli(good, "--no-plot", "--thrust-unit", "lbf")
    assert res.exit_code == 2
    res = run_cli(good, "--no-plot", "--inverse", good)          # never overwrite the input
    assert res.exit_code == 1 and "overwrite" in res.stderr


def test_cli_writes_plot_beside_json(tmp_path, rng):
    c = sweep_up_down()
    good = write_stand(tmp_path / "good.csv", c, momentum_truth(c) + rng.normal(0, SIGMA_N, c.size))
    res = run_cli(good, "--json", tmp_path / "out" / "thrust.json")
    assert res.exit_code == 0, res.stderr
    png = (tmp_path / "out" / "thrust.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------------------ stepped time series

def test_step_averaging_drops_the_settling_transient(tmp_path, rng):
    """Synthetic RCbenchmark-like log: 3 s steps, first-order settling (tau 0.1 s), thrust in gf
    and torque in alternate rows (as the real logs interleave sensors)."""
    rate_hz, hold_s, tau_s, noise_gf = 100.0, 3.0, 0.1, 10.0
    steps = np.r_[np.arange(1100.0, 1901.0, 100.0), np.arange(1800.0, 1099.0, -100.0)]
    t = np.arange(steps.size * hold_s * rate_hz) / rate_hz
    cmd = steps[(t // hold_s).astype(int)]
    target_gf = momentum_truth(cmd) * 1000.0 / G0
    thrust_gf = np.empty_like(t)
    level = target_gf[0]
    for i in range(t.size):              # exact discretization of a first-order lag
        level = target_gf[i] + (level - target_gf[i]) * np.exp(-1.0 / (rate_hz * tau_s))
        thrust_gf[i] = level
    thrust_gf += rng.normal(0, noise_gf, t.size)
    lines = ["Time (s),ESC signal (µs),Torque (N·m),Thrust (gf)"]
    for i in range(t.size):
        lines.append(f"{t[i]:.3f},{cmd[i]:.0f},," + f"{thrust_gf[i]:.4f}" if i % 2 == 0
                     else f"{t[i]:.3f},{cmd[i]:.0f},{0.3 + 1e-4 * abs(cmd[i] - 1500):.5f},")
    path = tmp_path / "log.csv"
    path.write_text("\ufeff" + "\n".join(lines) + "\n")
    opts = dict(command_col="ESC signal (µs)", thrust_col="Thrust (gf)", torque_col="Torque (N·m)",
                thrust_unit="gf")
    stand = stand_io.read_stand(path, **opts)
    assert stand.layout == "steps" and np.array_equal(stand.command_us, steps)
    # 100 thrust samples per settled 2 s: sd of a step mean = 10 gf / 10 = 1 gf = 0.0098 N; 4 sd.
    assert np.max(np.abs(stand.thrust_n - momentum_truth(steps))) < 4 * noise_gf / 10 * G0 / 1000
    assert np.allclose(stand.torque_nm, 0.3 + 1e-4 * np.abs(steps - 1500))
    # Without the settling drop, the lag leaves tau/hold of each jump in the mean: steps of
    # ~20-40 N give ~1 N of bias, far above the noise.
    raw = stand_io.read_stand(path, settle_s=0.0, **opts)
    assert np.max(np.abs(raw.thrust_n - momentum_truth(steps))) > 0.5


# ------------------------------------------------------------------------------------ real data

RCB = dict(command_col="ESC signal (µs)", thrust_col="Thrust (gf)", thrust_unit="gf")


def test_real_rcbenchmark_time_series(shared_dir):
    path = shared_dir / "data/real/thrust/rcbenchmark_alspitz/Log_2019-11-09_181347.csv"
    stand = stand_io.read_stand(path, torque_col="Torque (N·m)", rpm_col="Motor Electrical Speed (RPM)", **RCB)
    # 26 commanded steps: 1000..1950 up in 50 us, then 1900, 1700, ..., 1000 down.
    assert stand.layout == "steps" and stand.command_us.size == 26
    fit = thrust.fit_stand(stand)
    lo, hi = fit.invertible_range_us
    assert lo < 1100 and hi == 1950            # monotone above the ESC's start-up dead band
    # SOURCES.md: thrust up to 1616 gf; settled step means are a little below the raw peak.
    assert 0.95 * 1616 * G0 / 1000 < stand.thrust_n.max() < 1616 * G0 / 1000
    # The fit passes through the three top steps (1900 up, 1950, 1900 down) within 3 RMS.
    top = stand.command_us >= 1900
    assert abs(fit.thrust_n(1925.0) - stand.thrust_n[top].mean()) < 3 * fit.rmse_n
    # Fixed-pitch propeller: T = C_T rho A (Omega R)^2 with C_T nearly constant, so T / rpm^2
    # agrees over the running steps within ~10% (Reynolds-number drift of C_T).
    run = stand.rpm > 5000
    k = stand.thrust_n[run] / stand.rpm[run] ** 2
    assert np.std(k) / np.mean(k) < 0.1
    assert fit.torque_fit is not None and fit.torque_nm(1900.0) > fit.torque_nm(1200.0) > 0


@pytest.mark.parametrize("name", ["StepsTest_2020-06-16_220513.csv", "StepsTest_2020-05-22_102946.csv",
                                  "StepsTest20230624_2023-06-24_190243.csv"])
def test_real_rcbenchmark_step_exports(shared_dir, name):
    path = shared_dir / "data/real/thrust/rcbenchmark_diegosdantonio" / name
    fit = thrust.fit_stand_file(path, torque_col="Torque (N·m)", **RCB)
    lo, hi = fit.invertible_range_us
    c_lo, c_hi = fit.command_range_us
    assert (hi - lo) >= 0.9 * (c_hi - c_lo)       # a motor+prop's thrust rises with throttle
    assert fit.thrust_range_n[1] > fit.thrust_range_n[0]


def test_real_strawson_stands(shared_dir):
    files = sorted((shared_dir / "data/real/thrust/rcbenchmark_strawson/rawdata").glob("*.csv"))[::26]
    assert len(files) >= 8
    for path in files:
        fit = thrust.fit_stand_file(path, **RCB)
        lo, hi = fit.invertible_range_us
        assert hi - lo >= 0.75 * (fit.command_range_us[1] - fit.command_range_us[0]), path.name


# ------------------------------------------------------------------- short stands (11 commands)

ELEVEN_US = 1050.0 + 95.0 * np.arange(11)        # the RCbenchmark sweeps of the public stand set


def knee_truth(c):
    """Rising to the top with a saturation knee at 90 % of the range (the public 11-point stands:
    ESC near full throttle), where a 7-parameter polynomial peaks and dips before the end."""
    u = (np.asarray(c, dtype=float) - 1050.0) / 950.0
    return 0.13 + 4.0 * np.minimum(u, 0.9) ** 1.6 + 1.2 * np.maximum(u - 0.9, 0.0)


def _chosen(fit):
    return next(s for s in fit.details["cv_scores"] if s["chosen"])


def test_complexity_is_bounded_by_the_distinct_commands(rng):
    from zgtool.sysid.thrust_select import FLEX_MARGIN, PHYSICAL, SHAPE_PRESERVING

    for truth in (momentum_truth, knee_truth):
        y = truth(ELEVEN_US) + rng.normal(0.0, 0.01 * np.ptp(truth(ELEVEN_US)), ELEVEN_US.size)
        scores = thrust.ThrustCurveEstimator().fit(ELEVEN_US, y).result_.details["cv_scores"]
        best_physical = min(s["cv_rmse"] for s in scores if s["family"] in PHYSICAL)
        for s in scores:
            flexible = s["n_params"] > 11 // 2 and s["family"] not in SHAPE_PRESERVING
            if s["admitted"] and flexible:
                assert s["cv_rmse"] <= FLEX_MARGIN * best_physical, s
            if s["chosen"] or s["family_choice"]:
                assert s["admitted"], s


def test_range_reaches_the_top_the_data_rise_to(rng):
    # Before the end rule, 4 of these 6 noise draws chose poly6 and lost 26-29 us at the top.
    from zgtool.sysid.thrust_select import END_TOLERANCE

    tolerance = END_TOLERANCE * 95.0
    for _ in range(6):
        y = knee_truth(ELEVEN_US) + rng.normal(0.0, 0.01, ELEVEN_US.size)
        fit = thrust.ThrustCurveEstimator().fit(ELEVEN_US, y).result_
        lo, hi = fit.invertible_range_us
        assert lo <= 1050.0 + tolerance and hi >= 2000.0 - tolerance, (fit.model, lo, hi)
        assert _chosen(fit)["end_shortfall_us"] <= tolerance


@pytest.mark.parametrize("name", ["e3_11", "e6_11", "f8_11", "i8_11", "l4_11", "a8_11", "k5_11", "l5_11"])
def test_real_short_stands_reach_the_ends_they_rise_to(shared_dir, name):
    # Files that lost 6-48 us of invertible range at an end the data rise to (issue 12 item 6).
    from zgtool.sysid.thrust_select import END_TOLERANCE, rising_ends

    path = shared_dir / "data/real/thrust/rcbenchmark_strawson/rawdata" / f"{name}.csv"
    stand = stand_io.read_stand(path, **RCB)
    fit = thrust.fit_stand(stand)
    bottom, peak, spacing = rising_ends(stand.command_us, stand.thrust_n)
    lo, hi = fit.invertible_range_us
    assert hi >= peak - END_TOLERANCE * spacing
    assert bottom is None or lo <= bottom + END_TOLERANCE * spacing
