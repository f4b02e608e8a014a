"""PX4 ULog reading (pyulog) and writing (struct): golden file, real logs, round trips."""

from __future__ import annotations

import functools
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pyulog import ULog

from zgtool.constants import G0
from zgtool.errors import ZgtoolError
from zgtool.io import FlightLog, read_log, write_log
from zgtool.io.csvlog import read_csv_log, write_csv_log
from zgtool.io.flightlog import ACC, GYRO, MODES, PAYLOAD_ACC, POS, QUAT, ROTOR_RPM, SERVO_CMD, SERVO_POS, VEL
from zgtool.io.loginfo import convert_log
from zgtool.io.ulog import (MODE_NAV_STATE, nav_state_name, param_name, read_ulog, vehicle_params_from_ulog,
                            write_ulog)
from zgtool.vehicle.load import load_vehicle, reference_vehicle_path, vehicle_from_mapping

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "ulog" / "pyulog_sample_appended_multiple.ulg"
MUTATED = sorted((Path(__file__).resolve().parent / "data" / "ulog_mutated").glob("*.ulg"))
BIN = Path(sys.executable).parent
#: float32 keeps 24 significant bits: |x - float32(x)| <= 2**-24 |x|; one ulp (2**-23) is the bound.
F32_RTOL = 2.0 ** -23
#: ULog timestamps are integer microseconds: rounding moves a time by at most 0.5 us.
T_ATOL_S = 0.5e-6
#: Accelerometer scale tolerance of MPU-6000/ICM-class parts: +-3 % initial sensitivity
#: (InvenSense MPU-6000 product specification rev. 3.4, table 6.2).
ACC_SCALE_TOL = 0.03


@functools.lru_cache(maxsize=None)
def _read(path: str) -> FlightLog:
    return read_ulog(path)


def _real_logs(shared_dir: Path) -> list[Path]:
    files = sorted((shared_dir / "data" / "real").glob("ulog*/*.ulg"))
    assert len(files) == 6, files      # SOURCES.md lists five ulog/ files and one ulog_sitl/ file
    return files


def _quietest_second(log: FlightLog) -> slice:
    """The 1-s window where |specific force| varies least (the vehicle at rest, or nearly)."""
    a = np.linalg.norm(log.stack(ACC), axis=1)
    w = int(round(log.rate_hz))
    starts = range(0, len(a) - w, max(w // 4, 1))
    s = min(starts, key=lambda i: a[i:i + w].std())
    return slice(s, s + w)


# ---------------------------------------------------------------- golden file (always runs)

def test_golden_file_sample_count_duration_channels():
    log = read_ulog(GOLDEN)
    # sensor_combined of this log: 2373 messages at 250 Hz (SOURCES.md appendix), the time base
    assert len(log) == 2373
    assert log.duration_s == pytest.approx(9.6176, abs=T_ATOL_S)
    assert log.rate_hz == pytest.approx(250.0, rel=1e-9)       # 4000 us between samples
    assert log.names == (*ACC, *GYRO, *QUAT, "pos_d_m", "vel_d_mps", *SERVO_CMD, "nav_state")
    assert log.meta["data_appended"] is True
    assert log.meta["topics_used"]["acc"] == "sensor_combined"
    # no GPS: the estimator flags x/y invalid throughout, so N/E position and velocity are lacking
    assert {"pos_n_m", "pos_e_m", "vel_n_mps", "vel_e_mps"} <= set(log.meta["channels_lacking"])
    assert set(log.meta["channels_dropped"]) == {"pos_n_m", "pos_e_m", "vel_n_mps", "vel_e_mps"}
    assert "xy_valid is false in every message" in log.meta["channels_dropped"]["pos_n_m"]
    assert log.modes_present() == ["manual"] and log.meta["nav_states"] == {0: "MANUAL"}


def test_golden_file_physics_disarmed_on_the_bench():
    log = read_ulog(GOLDEN)
    # disarmed: every motor output sits at PX4's PWM_DISARMED of this airframe, 900 us
    assert np.all(log.stack(SERVO_CMD) == 900.0)
    # at rest |specific force| is g0, within the accelerometer scale tolerance
    a = np.linalg.norm(log.stack(ACC), axis=1)
    assert a.mean() == pytest.approx(G0, rel=ACC_SCALE_TOL)
    # interpolated attitude stays a unit quaternion (float32 components: 1 ulp ~ 1.2e-7)
    q = log.stack(QUAT)
    ok = np.isfinite(q).all(axis=1)
    assert np.abs(np.linalg.norm(q[ok], axis=1) - 1).max() < 4 * F32_RTOL


def test_golden_file_never_extrapolates_and_interpolates_linearly():
    log = read_ulog(GOLDEN)
    raw = ULog(str(GOLDEN), ["vehicle_attitude", "vehicle_local_position"])
    ds = {d.name: d.data for d in raw.data_list if d.multi_id == 0}
    origin = log.meta["t_origin_us"]
    t_att = (ds["vehicle_attitude"]["timestamp"].astype(np.int64) - origin) / 1e6
    outside = (log.t_s < t_att[0]) | (log.t_s > t_att[-1])
    assert outside.sum() == 3                        # 1 sample before, 2 after the attitude topic
    assert np.isnan(log["q_w"][outside]).all() and np.isfinite(log["q_w"][~outside]).all()
    # inside its span pos_d is the straight line between neighbouring messages (numpy's own interp)
    lp = ds["vehicle_local_position"]
    t_lp = (lp["timestamp"].astype(np.int64) - origin) / 1e6
    inside = (log.t_s >= t_lp[0]) & (log.t_s <= t_lp[-1])
    expect = np.interp(log.t_s[inside], t_lp, lp["z"].astype(float))
    np.testing.assert_allclose(log["pos_d_m"][inside], expect, rtol=0, atol=1e-12)
    assert np.isnan(log["pos_d_m"][~inside]).all()


def test_quaternion_nlerp_between_messages():
    log = read_ulog(GOLDEN)
    raw = ULog(str(GOLDEN), ["vehicle_attitude"]).data_list[0].data
    t_q = (raw["timestamp"].astype(np.int64) - log.meta["t_origin_us"]) / 1e6
    q_raw = np.column_stack([raw[f"q[{i}]"] for i in range(4)]).astype(float)
    i = 1000
    j = np.searchsorted(t_q, log.t_s[i], side="right") - 1
    w = (log.t_s[i] - t_q[j]) / (t_q[j + 1] - t_q[j])
    assert 0 < w < 1                                  # a sample strictly between two messages
    lerp = (1 - w) * q_raw[j] + w * q_raw[j + 1]
    np.testing.assert_allclose(log.stack(QUAT)[i], lerp / np.linalg.norm(lerp), atol=1e-12)


def test_golden_roundtrip_through_pyulog_and_read_ulog(tmp_path):
    log = read_ulog(GOLDEN)
    out = tmp_path / "copy.ulg"
    write_ulog(log, out)
    back = read_ulog(out)
    assert back.names == log.names and len(back) == len(log)
    np.testing.assert_allclose(back.t_s, log.t_s, rtol=0, atol=T_ATOL_S)
    for name in log.names:
        np.testing.assert_allclose(back[name], log[name], rtol=F32_RTOL, atol=0, equal_nan=True, err_msg=name)
    assert list(back.mode) == list(log.mode)
    assert back.meta["t_origin_us"] == log.meta["t_origin_us"]
    # pyulog reads the very float32 values and integer-us timestamps that were written
    u = ULog(str(out))
    assert not u.file_corruption
    sc = u.get_dataset("sensor_combined").data
    np.testing.assert_array_equal(sc["timestamp"], np.rint(log.t_s * 1e6).astype(np.int64) + log.meta["t_origin_us"])
    for i, name in enumerate(ACC):
        np.testing.assert_array_equal(sc[f"accelerometer_m_s2[{i}]"], log[name].astype(np.float32))
    assert u.msg_info_dict["sys_name"] == "zgtool"


# ---------------------------------------------------------------- synthetic flight, every channel

def _synthetic(rng: np.random.Generator, n: int = 600) -> FlightLog:
    """A flight with every SPEC channel, a mode sequence, a PX4 nav_state and one extra channel."""
    t = 3.25 + np.cumsum(rng.uniform(0.0035, 0.0045, n))          # jittered ~250 Hz, not from 0
    yaw = 0.4 * np.sin(0.7 * t)
    ch = {"acc_x_mps2": 0.2 * rng.standard_normal(n), "acc_y_mps2": 0.2 * rng.standard_normal(n),
          "acc_z_mps2": -G0 + 0.05 * rng.standard_normal(n),
          "q_w": np.cos(yaw / 2), "q_x": np.zeros(n), "q_y": np.zeros(n), "q_z": np.sin(yaw / 2)}
    ch.update({g: 0.01 * rng.standard_normal(n) for g in GYRO})
    ch.update({p: 10.0 * np.sin(0.1 * t + k) for k, p in enumerate(POS)})
    ch.update({v: np.cos(0.1 * t + k) for k, v in enumerate(VEL)})
    ch.update({c: 1500.0 + 120.0 * np.sin(2.0 * t + k) for k, c in enumerate(SERVO_CMD)})
    ch.update({c: 1500.0 + 110.0 * np.sin(2.0 * t + k - 0.2) for k, c in enumerate(SERVO_POS)})
    ch.update({c: 3600.0 - 5.0 * k - 0.5 * (t - t[0]) for k, c in enumerate(ROTOR_RPM)})
    ch["battery_v"] = 50.4 - 0.01 * (t - t[0])
    ch["battery_v"][:7] = np.nan                                   # battery monitor not up yet
    ch.update({c: ch[a] + 1e-4 * rng.standard_normal(n) for c, a in zip(PAYLOAD_ACC, ACC)})
    ch["nav_state"] = np.where(t < t[n // 2], 2.0, 14.0)          # POSCTL, then OFFBOARD
    ch["thrust_cmd_n"] = np.linspace(0.0, 88.29, n)                # an extra, no PX4 topic
    mode = np.array(["manual"] * (n // 4) + ["ascent"] * (n // 4) + ["microgravity"] * (n - 2 * (n // 4)), dtype=object)
    return FlightLog(t, ch, mode, source="synthetic")


def test_csv_ulog_csv_roundtrip_preserves_values(tmp_path, rng):
    log = _synthetic(rng)
    write_csv_log(log, tmp_path / "a.csv")
    convert_log(tmp_path / "a.csv", tmp_path / "b.ulg")
    convert_log(tmp_path / "b.ulg", tmp_path / "c.csv")
    a, c = read_csv_log(tmp_path / "a.csv"), read_csv_log(tmp_path / "c.csv")
    assert c.names == a.names and len(c) == len(a)
    # t_s: 0.5 us from the integer-us timestamps, plus the CSV's 9 significant digits (~1e-8 s here)
    np.testing.assert_allclose(c.t_s, a.t_s, rtol=0, atol=T_ATOL_S + 1e-7)
    for name in a.names:
        # PX4 topics hold float32; zgtool_extra holds float64 (CSV's 9 digits: 5e-9 relative)
        rtol = 1e-8 if name == "thrust_cmd_n" else F32_RTOL + 1e-8
        np.testing.assert_allclose(c[name], a[name], rtol=rtol, atol=0, equal_nan=True, err_msg=name)
    assert list(c.mode) == list(a.mode)


def test_written_ulog_topics_and_standard_tools(tmp_path, rng):
    log = _synthetic(rng)
    out = tmp_path / "flight.ulg"
    write_log(log, out)
    back = read_log(out)
    assert back.meta["zgtool_written"] and back.meta["channels_lacking"] == []
    assert back.meta["mode_source"] == "zgtool_mode" and back.modes_present() == ["manual", "ascent", "microgravity"]
    u = ULog(str(out))
    names = {d.name for d in u.data_list}
    assert names == {"sensor_combined", "vehicle_attitude", "vehicle_local_position", "actuator_outputs",
                     "battery_status", "vehicle_status", "zgtool_servo", "zgtool_rotor", "zgtool_mode",
                     "zgtool_payload_accel", "zgtool_extra"}
    assert u.msg_info_dict["zgtool_mode_table"] == ",".join(MODES)
    lp = u.get_dataset("vehicle_local_position").data
    np.testing.assert_array_equal(lp["vz"], log["vel_d_mps"].astype(np.float32))
    assert np.all(u.get_dataset("actuator_outputs").data["noutputs"] == 4)
    # PX4's own command-line tools open it
    info = subprocess.run([str(BIN / "ulog_info"), str(out)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and "sensor_combined" in info.stdout and "zgtool_mode" in info.stdout
    conv = subprocess.run([str(BIN / "ulog2csv"), "-o", str(tmp_path / "csv"), "-m", "sensor_combined", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert conv.returncode == 0, conv.stderr
    sc = pd.read_csv(tmp_path / "csv" / "flight_sensor_combined_0.csv")
    assert len(sc) == len(log)
    # ulog2csv prints float32 with ~8 significant digits
    np.testing.assert_allclose(sc["accelerometer_m_s2[2]"], log["acc_z_mps2"], rtol=1e-6)


def test_pyulog_written_file_reads_the_same(tmp_path):
    """An independent writer (pyulog's own) gives the same FlightLog as the original file."""
    u = ULog(str(GOLDEN))
    u.write_ulog(str(tmp_path / "pyulog.ulg"))
    a, b = read_ulog(GOLDEN), read_ulog(tmp_path / "pyulog.ulg")
    assert a.names == b.names
    np.testing.assert_array_equal(a.t_s, b.t_s)
    for name in a.names:
        np.testing.assert_array_equal(a[name], b[name])


# ---------------------------------------------------------------- refusals

def test_refuses_log_without_accelerometer(tmp_path):
    u = ULog(str(GOLDEN))
    u.data_list[:] = [d for d in u.data_list if d.name != "sensor_combined"]
    u.write_ulog(str(tmp_path / "noacc.ulg"))
    with pytest.raises(ZgtoolError) as err:
        read_ulog(tmp_path / "noacc.ulg")
    msg = str(err.value)
    assert "noacc.ulg" in msg and "sensor_combined" in msg and "sensor_accel" in msg and "acc_x_mps2" in msg


def test_refuses_non_ulog_and_missing_files(tmp_path):
    bad = tmp_path / "notes.ulg"
    bad.write_text("t_s,acc_x_mps2\n0,1\n")
    with pytest.raises(ZgtoolError, match="notes.ulg: not a readable ULog"):
        read_ulog(bad)
    with pytest.raises(ZgtoolError, match="nothing.ulg: no such file"):
        read_ulog(tmp_path / "nothing.ulg")


def test_writer_refusals_leave_no_output(tmp_path, rng):
    log = _synthetic(rng, 50)
    target = tmp_path / "out.ulg"
    no_acc = FlightLog(log.t_s, {k: v for k, v in log.channels.items() if k not in ACC})
    with pytest.raises(ZgtoolError, match="acc_x_mps2"):
        write_ulog(no_acc, target)
    close = FlightLog(np.array([0.0, 1e-7, 1.0]), {a: np.zeros(3) for a in ACC})
    with pytest.raises(ZgtoolError, match="row 2: samples closer than 1 us"):
        write_ulog(close, target)
    odd = FlightLog(log.t_s, {**log.channels, "bad name": np.zeros(len(log))})
    with pytest.raises(ZgtoolError, match="'bad name'"):
        write_ulog(odd, target)
    huge = FlightLog(log.t_s, {**log.channels, "battery_v": np.full(len(log), 1e39)})
    with pytest.raises(ZgtoolError, match="battery_v.*float32"):
        write_ulog(huge, target)
    assert list(tmp_path.iterdir()) == []              # nothing written, no temporary left


def test_nav_state_mapping():
    assert nav_state_name(2) == ("POSCTL", "manual")
    assert nav_state_name(4) == ("AUTO_LOITER", "hold")
    assert nav_state_name(13) == ("TERMINATION", "terminate")
    assert nav_state_name(14) == ("OFFBOARD", None)
    # slot 6 changed meaning with PX4 1.13 (release word 0xMMmmppTT)
    assert nav_state_name(6, 0x010C0300) == ("AUTO_RCRECOVER", "abort")
    assert nav_state_name(6, 0x010F0000) == ("POSITION_SLOW", "manual")
    assert nav_state_name(6)[1] is None


# ---------------------------------------------------------------- every real log

def test_every_real_ulog_loads_or_names_what_it_lacks(shared_dir):
    for path in _real_logs(shared_dir):
        log = _read(str(path))
        lacking = log.meta["channels_lacking"]
        assert set(lacking).isdisjoint(log.names)
        assert set(lacking) | set(log.meta["channels_present"]) >= set(ACC + GYRO + QUAT + POS)
        assert log.meta["topics_used"]["acc"] in ("sensor_combined", "sensor_accel")
        # at rest (the quietest second) |specific force| = g0 within the accelerometer's scale tolerance
        quiet = _quietest_second(log)
        a = np.linalg.norm(log.stack(ACC)[quiet], axis=1)
        assert a.mean() == pytest.approx(G0, rel=ACC_SCALE_TOL), path.name
        # ... and the body barely turns: < 0.05 rad/s (about 3 deg/s, hand or bench tremor)
        g = np.linalg.norm(log.stack(GYRO)[quiet], axis=1)
        assert g.mean() < 0.05, path.name


def test_s250_real_flight_from_sensor_accel(shared_dir):
    log = _read(str(shared_dir / "data/real/ulog/kd0aij_S250_flight3_log1.ulg"))
    # no sensor_combined: acc from sensor_accel x/y/z (each message also carries 4-5 raw
    # sub-samples x_in[0..4]; zgtool uses the message's x/y/z value, one per message)
    assert log.meta["topics_used"]["acc"] == "sensor_accel" and log.meta["topics_used"]["gyro"] == "sensor_gyro"
    assert len(log) == 9473
    assert log.rate_hz == pytest.approx(1e6 / 4800, rel=1e-6)     # median 4800 us: 208.33 Hz
    # a 46 s flight that starts and ends on the ground: Δv = 0, so the time mean of the specific
    # force is -g in NED; near-level hover keeps body z within the scale tolerance of -g0
    assert log["acc_z_mps2"].mean() == pytest.approx(-G0, rel=ACC_SCALE_TOL)
    assert log.modes_present() == ["manual"]                       # nav_state 0, MANUAL
    assert set(log.meta["channels_lacking"]) >= set(QUAT + POS + VEL + SERVO_CMD)


def test_sitl_climb_kinematics_and_hold(shared_dir):
    log = _read(str(shared_dir / "data/real/ulog_sitl/pyulog_sample_px4_events.ulg"))
    p, v, t = log["pos_d_m"], log["vel_d_mps"], log.t_s
    ok = np.isfinite(p) & np.isfinite(v)
    i0, i1 = np.flatnonzero(ok)[0], int(np.nanargmin(p))
    climb = p[i1] - p[i0]
    assert climb < -2.0                                  # took off and climbed more than 2 m
    # d(pos_d)/dt = vel_d: a sign or time-unit error would miss by 100 % or more; 10 % allows for
    # EKF2 fusing position and velocity separately
    assert np.trapezoid(v[i0:i1 + 1], t[i0:i1 + 1]) == pytest.approx(climb, rel=0.10)
    # nav_state: zero-order hold of vehicle_status (take-off, loiter, return)
    raw = ULog(str(shared_dir / "data/real/ulog_sitl/pyulog_sample_px4_events.ulg"), ["vehicle_status"])
    st = raw.data_list[0].data
    ts = (st["timestamp"].astype(np.int64) - log.meta["t_origin_us"]) / 1e6
    j = np.searchsorted(ts, t, side="right") - 1
    np.testing.assert_array_equal(log["nav_state"], st["nav_state"][j].astype(float))
    assert set(np.unique(log["nav_state"])) == {4.0, 5.0, 17.0}
    # AUTO_TAKEOFF has no zgtool mode, so the log carries none (and says why)
    assert log.mode is None and "17 (AUTO_TAKEOFF)" in log.meta["mode_source"]


def test_vehicle_acceleration_is_specific_force(shared_dir):
    """PX4 vehicle_acceleration.xyz ("bias corrected acceleration (including gravity)") agrees with
    the raw accelerometer: both read -g0 on z at rest, not 0."""
    for name in ("ulog/roboto_test.ulg", "ulog_sitl/pyulog_sample_px4_events.ulg"):
        log = _read(str(shared_dir / "data/real" / name))
        assert log.meta["topics_used"]["acc_bc"] == "vehicle_acceleration"
        quiet = _quietest_second(log)
        assert np.nanmean(log["acc_bc_z_mps2"][quiet]) == pytest.approx(-G0, rel=ACC_SCALE_TOL)
        for k in "xyz":   # same sensor, only bias and filtering differ: 0.2 m/s^2 (~20 mg)
            diff = np.nanmean(log[f"acc_bc_{k}_mps2"]) - np.mean(log[f"acc_{k}_mps2"])
            assert abs(diff) < 0.2, (name, k)


def test_actuator_outputs_zero_order_hold(shared_dir):
    path = shared_dir / "data/real/ulog/pyulog_sample_log_small.ulg"
    log = _read(str(path))
    raw = ULog(str(path), ["actuator_outputs"]).get_dataset("actuator_outputs", 0).data
    ts = (raw["timestamp"].astype(np.int64) - log.meta["t_origin_us"]) / 1e6
    period = np.median(np.diff(ts))
    j = np.searchsorted(ts, log.t_s, side="right") - 1
    held = (j >= 0) & (log.t_s <= ts[-1] + period)
    np.testing.assert_array_equal(log["servo_cmd_us_2"][held], raw["output[1]"][j[held]].astype(float))
    assert np.isnan(log["servo_cmd_us_2"][~held]).all()
    # armed VTOL hop: motor 2 PWM moves between 1489 and 1790 us (SOURCES.md: real hardware)
    assert 1400 < np.nanmin(log["servo_cmd_us_2"]) < np.nanmax(log["servo_cmd_us_2"]) < 1900
    # 6S pack: 23.3-23.5 V, i.e. 3.9 V per cell
    assert np.nanmean(log["battery_v"]) / 6 == pytest.approx(3.9, abs=0.1)


def test_all_nan_channel_survives_a_zgtool_roundtrip(tmp_path, rng):
    """A channel with no valid sample (sensor fitted but silent) is still a channel after a trip."""
    log = _synthetic(rng, 40)
    chans = {**log.channels, "battery_v": np.full(40, np.nan), "airspeed_mps": np.full(40, np.nan)}
    del chans["pos_e_m"]          # and north without east: PX4's xy_valid flag must not hide it
    log = FlightLog(log.t_s, chans, log.mode)
    write_ulog(log, tmp_path / "x.ulg")
    back = read_ulog(tmp_path / "x.ulg")
    assert sorted(back.names) == sorted(log.names)
    assert np.isnan(back["battery_v"]).all() and np.isnan(back["airspeed_mps"]).all()
    np.testing.assert_allclose(back["pos_n_m"], log["pos_n_m"], rtol=F32_RTOL)


# ---------------------------------------------------------------- PX4 views: status, outputs, parameters

def _mission_log(n_per_mode: int = 25, params: dict | None = None) -> FlightLog:
    """Every zgtool mode in mission order (each for n samples at 250 Hz), no PX4 nav_state channel."""
    n = n_per_mode * len(MODES)
    t = np.arange(n) * 0.004
    ch = {a: np.zeros(n) for a in ACC[:2]} | {"acc_z_mps2": np.full(n, -G0)}
    ch.update({c: 1500.0 + 10.0 * k + np.arange(n) % 7 for k, c in enumerate(SERVO_CMD)})
    mode = np.repeat(np.array(MODES, dtype=object), n_per_mode)
    return FlightLog(t, ch, mode, source="mission", meta={"vehicle_params": params} if params else {})


def test_vehicle_status_from_modes_and_exact_modes_back(tmp_path):
    log = _mission_log()
    out = tmp_path / "m.ulg"
    write_ulog(log, out)
    st = ULog(str(out)).get_dataset("vehicle_status").data
    # one message at the first sample and at each of the 7 mode changes, stamped at that sample
    assert st["timestamp"].tolist() == [25 * k * 4000 for k in range(len(MODES))]
    assert st["nav_state"].tolist() == [MODE_NAV_STATE[m] for m in MODES] == [2, 14, 14, 14, 14, 4, 5, 13]
    assert set(st["arming_state"]) == {2}                                  # ARMED throughout
    back = read_ulog(out)
    assert list(back.mode) == list(log.mode) and back.meta["mode_source"] == "zgtool_mode"
    assert "nav_state" not in back.names                                   # derived, not a channel
    # PX4's table maps every nav_state zgtool writes back to the mode it came from, except
    # OFFBOARD (the four flight-computer phases), which nav_state alone cannot tell apart
    for mode, nav in MODE_NAV_STATE.items():
        assert nav_state_name(nav)[1] == (None if nav == 14 else mode)


def test_nav_state_alone_gives_the_px4_view(tmp_path):
    """Without zgtool_mode a reader has only nav_state: OFFBOARD has no zgtool mode, so none is made up."""
    write_ulog(_mission_log(), tmp_path / "m.ulg")
    u = ULog(str(tmp_path / "m.ulg"))
    u.data_list[:] = [d for d in u.data_list if d.name != "zgtool_mode"]
    u.write_ulog(str(tmp_path / "px4.ulg"))
    back = read_ulog(tmp_path / "px4.ulg")
    assert back.mode is None and "14 (OFFBOARD)" in back.meta["mode_source"]


def test_actuator_outputs_sixteen_wide(tmp_path):
    log = _mission_log()
    write_ulog(log, tmp_path / "m.ulg")
    ao = ULog(str(tmp_path / "m.ulg")).get_dataset("actuator_outputs").data
    assert np.all(ao["noutputs"] == 4)
    assert [f"output[{i}]" in ao for i in range(17)] == [True] * 16 + [False]
    for i, c in enumerate(SERVO_CMD):                  # whole microseconds: exact in float32
        np.testing.assert_array_equal(ao[f"output[{i}]"], log[c])
    assert all(np.all(ao[f"output[{i}]"] == 0) for i in range(4, 16))
    np.testing.assert_array_equal(read_ulog(tmp_path / "m.ulg").stack(SERVO_CMD), log.stack(SERVO_CMD))


def _reference_mapping() -> dict:
    doc = tomllib.loads(reference_vehicle_path().read_text())
    doc["thrust_curve"]["stand_csv"] = str(reference_vehicle_path().parent / doc["thrust_curve"]["stand_csv"])
    doc["effects"] = {"body_drag": {"drag_coefficient_factor": 1.8}}
    return doc


def test_vehicle_parameters_round_trip_and_rebuild_the_vehicle(tmp_path):
    doc = _reference_mapping()
    out = tmp_path / "v.ulg"
    write_ulog(_mission_log(params=doc), out)
    back = read_log(out).meta["vehicle_params"]
    assert back == doc and vehicle_params_from_ulog(out) == doc
    assert back["servo"]["us_per_rad"] == 4444.444              # float64 kept (float32: 4444.44385)
    assert vehicle_params_from_ulog(GOLDEN) is None              # a PX4 log has none of zgtool's
    # zgtool.vehicle builds the same vehicle from the mapping as from the TOML file
    rebuilt = vehicle_from_mapping(back, base_dir=tmp_path, source="from ulog")
    ref = load_vehicle(None)
    for section in ("airframe", "rotor", "servo", "imu", "mission", "geofence", "payload_accelerometer"):
        assert getattr(rebuilt, section) == getattr(ref, section), section
    assert rebuilt.effects == {"body_drag": {"drag_coefficient_factor": 1.8}}
    # a ULog -> ULog trip carries them through FlightLog.meta
    write_ulog(read_ulog(out), tmp_path / "again.ulg")
    assert vehicle_params_from_ulog(tmp_path / "again.ulg") == doc


def test_vehicle_parameters_in_px4_tools(tmp_path):
    out = tmp_path / "v.ulg"
    write_ulog(_mission_log(params=_reference_mapping()), out)
    params = subprocess.run([str(BIN / "ulog_params"), str(out)], capture_output=True, text=True, timeout=60)
    assert params.returncode == 0, params.stderr
    rows = dict(line.split(",", 1) for line in params.stdout.split())
    assert rows["ZG_AF_MASS_KG"] == "9.0" and rows["ZG_ROT_BLADES"] == "2"
    assert [rows[f"ZG_ROT_SPIN_{i}"] for i in range(1, 5)] == ["1", "1", "-1", "-1"]
    assert float(rows["ZG_EF_BODY_DRAG_DRAG_COEFFICIENT_FACTOR"]) == pytest.approx(1.8, rel=F32_RTOL)
    assert param_name("servo", "us_per_rad") == "ZG_SRV_US_PER_RAD"
    info = subprocess.run([str(BIN / "ulog_info"), str(out)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and "vehicle_status" in info.stdout
    assert "actuator_outputs (0, 76)" in info.stdout          # timestamp 8 + noutputs 4 + 16 floats


def test_changed_parameter_wins_over_the_table(tmp_path):
    """A parameter edited after writing (value no longer the table's float32) is read as edited."""
    write_ulog(_mission_log(params=_reference_mapping()), tmp_path / "v.ulg")
    u = ULog(str(tmp_path / "v.ulg"))
    u.initial_parameters["ZG_AF_MASS_KG"] = 9.5
    u.write_ulog(str(tmp_path / "edited.ulg"))
    back = vehicle_params_from_ulog(tmp_path / "edited.ulg")
    assert back["airframe"]["mass_kg"] == 9.5 and back["servo"]["us_per_rad"] == 4444.444


@pytest.mark.parametrize("params, match", [
    ({"rotor": {"blades": 2 ** 31}}, r"\[rotor\] blades: 2147483648 does not fit"),
    ({"airframe": {"mass_kg": float("nan")}}, r"mass_kg: nan is not finite"),
    ({"airframe": {"inertia_kg_m2": [0.3, "x"]}}, r"inertia_kg_m2: str cannot be"),
])
def test_vehicle_parameters_refused_without_output(tmp_path, params, match):
    with pytest.raises(ZgtoolError, match=match):
        write_ulog(_mission_log(params=params), tmp_path / "v.ulg")
    assert list(tmp_path.iterdir()) == []


def test_payload_accelerometer_through_csv_and_ulog(tmp_path, rng):
    log = _synthetic(rng, 200)
    write_csv_log(log, tmp_path / "a.csv")
    header = (tmp_path / "a.csv").read_text().splitlines()[0].split(",")
    # SPEC 4.1 order: the payload columns follow rotor_rpm_4, before extras and mode
    assert header[header.index("rotor_rpm_4") + 1:header.index("rotor_rpm_4") + 4] == list(PAYLOAD_ACC)
    convert_log(tmp_path / "a.csv", tmp_path / "b.ulg")
    u = ULog(str(tmp_path / "b.ulg"))
    pa = u.get_dataset("zgtool_payload_accel").data
    a = read_csv_log(tmp_path / "a.csv")
    assert set(PAYLOAD_ACC) <= set(a.names)                        # CSV reads them back as channels
    np.testing.assert_array_equal(pa["z"], a["payload_acc_z_mps2"].astype(np.float32))
    assert "payload_acc_x_mps2" not in {f for d in u.data_list for f in d.data if d.name == "zgtool_extra"}
    back = read_ulog(tmp_path / "b.ulg")
    assert back.meta["channel_topics"]["payload_acc_y_mps2"] == "zgtool_payload_accel"
    for c in PAYLOAD_ACC:        # float32 in the ULog, 9 digits in the CSV
        np.testing.assert_allclose(back[c], log[c], rtol=F32_RTOL + 1e-8, atol=0)


# ---------------------------------------------------------------- actuator_outputs with noutputs = 0

def test_noutputs_zero_messages_skipped_and_counted(tmp_path):
    write_ulog(_mission_log(), tmp_path / "m.ulg")
    u = ULog(str(tmp_path / "m.ulg"))
    ao = u.get_dataset("actuator_outputs").data
    unset = np.arange(ao["noutputs"].size) % 3 == 1               # every third message from the 2nd
    ao["noutputs"][unset] = 0
    u.write_ulog(str(tmp_path / "z.ulg"))
    back = read_ulog(tmp_path / "z.ulg")
    sk = back.meta["actuator_outputs_skipped"]
    assert (sk["messages"], sk["of"], sk["reason"]) == (int(unset.sum()), unset.size, "noutputs = 0")
    assert sk["carried_us"] == [1500.0, 1536.0]                    # 1500 + 10 k + (i % 7)
    assert any("noutputs = 0" in note for note in back.meta["reader_notes"])
    # a skipped message's sample holds the previous valid command (zero-order hold)
    raw = ao["output[0]"].astype(float)
    j = np.flatnonzero(unset)
    np.testing.assert_array_equal(back["servo_cmd_us_1"][j], raw[j - 1])
    ao["noutputs"][:] = 0
    u.write_ulog(str(tmp_path / "none.ulg"))
    none = read_ulog(tmp_path / "none.ulg")
    assert "servo_cmd_us_1" not in none.names
    assert "noutputs = 0" in none.meta["channels_dropped"]["servo_cmd_us_1"]


def test_roboto_noutputs_zero_reported(shared_dir):
    log = _read(str(shared_dir / "data/real/ulog/roboto_test.ulg"))
    sk = log.meta["actuator_outputs_skipped"]
    # 73 of its 91 messages say noutputs = 0 while carrying motor PWM (1000 us idle to 1404 us)
    assert (sk["messages"], sk["of"]) == (73, 91) and sk["carried_us"] == [1000.0, 1404.0]
    assert np.nanmax(log["servo_cmd_us_1"]) == 1500.0              # the 18 valid ones: all 1500 us


# ---------------------------------------------------------------- damaged files

@pytest.mark.parametrize("path", MUTATED, ids=lambda p: p.name)
def test_mutated_ulogs_refused_quickly(path):
    """pyulog alone loops forever (m0077/m0100) or recurses without end on these files."""
    assert len(MUTATED) == 4
    t0 = time.perf_counter()
    with pytest.raises(ZgtoolError) as err:
        read_log(path)
    # the guard is a linear walk of a few kB: milliseconds; 5 s leaves room for a loaded machine
    assert time.perf_counter() - t0 < 5.0
    msg = str(err.value)
    assert msg.startswith(f"{path}: not a readable ULog file") and "\n" not in msg
    with pytest.raises(ZgtoolError):
        vehicle_params_from_ulog(path)


def test_byte_flipped_ulogs_read_or_refused(tmp_path):
    """200 seeded byte flips of a zgtool ULog (header, definitions and data): each either reads
    (with the file's own time base) or is refused in one line naming the file; never another error."""
    src = tmp_path / "base.ulg"
    write_ulog(_mission_log(params=_reference_mapping()), src)
    blob = np.frombuffer(src.read_bytes(), np.uint8)
    rng = np.random.default_rng(20261216)
    outcomes = {"read": 0, "refused": 0}
    for k in range(200):
        b = blob.copy()
        idx = rng.integers(0, b.size if k % 2 else 6000, rng.integers(1, 6))   # half in the definitions
        b[idx] ^= rng.integers(1, 256, idx.size).astype(np.uint8)
        f = tmp_path / f"flip{k}.ulg"
        f.write_bytes(b.tobytes())
        try:
            log = read_ulog(f)
            assert np.all(np.diff(log.t_s) > 0)
            outcomes["read"] += 1
        except ZgtoolError as exc:
            assert str(exc).startswith(str(f)) and "\n" not in str(exc)
            outcomes["refused"] += 1
    assert outcomes["read"] > 0 and outcomes["refused"] > 0


@pytest.mark.parametrize("case, expect", [
    ("sc_all_nan.ulg", "no finite accelerometer value"),
    ("sc_one_sample.ulg", "has 1 sample"),
    ("sc_same_timestamp.ulg", "499 of 500 sensor_combined samples"),
    ("zg_mode_table_xss.ulg", "field 'zgtool_mode_table': unknown mode"),
    ("zg_origin_text.ulg", "field 'zgtool_t_origin_us'"),
    ("format_no_timestamp.ulg", "sensor_combined has no field 'timestamp'"),
])
def test_fuzz_ulogs_refused_in_one_line(shared_dir, case, expect):
    path = shared_dir / "fuzz_cases" / "cases" / "ulog" / case
    with pytest.raises(ZgtoolError, match=expect) as err:
        read_ulog(path)
    assert str(err.value).startswith(str(path))


def test_every_fuzz_ulog_read_or_refused(shared_dir, tmp_path):
    """Every ULog of the fuzzing pass, through ``log info`` as a user runs it: exit 0 or exit 1
    with one line, never a traceback."""
    from typer.testing import CliRunner

    from zgtool.cli.main import app

    cases = sorted((shared_dir / "fuzz_cases" / "cases").glob("**/*.ulg"))
    assert len(cases) >= 12
    for path in cases:
        copy = tmp_path / "case.ulg"          # the file name itself is another test's subject
        shutil.copyfile(path, copy)
        r = CliRunner().invoke(app, ["log", "info", str(copy)])
        assert r.exit_code in (0, 1) and "Traceback" not in r.output, (path, r.output[-300:])
        if r.exit_code == 1:
            assert len(r.stderr.strip().splitlines()) == 1, (path, r.stderr)


def test_zero_filled_tail_reads_the_log_quickly(tmp_path):
    """A pre-allocated log file ends in zeros; pyulog would step over them one byte at a time
    (~3 s per MB). The reader stops where no message can reach and returns the same flight."""
    src = tmp_path / "m.ulg"
    write_ulog(_mission_log(), src)
    padded = tmp_path / "padded.ulg"
    padded.write_bytes(src.read_bytes() + bytes(4 << 20))
    t0 = time.perf_counter()
    a, b = read_ulog(src), read_ulog(padded)
    assert time.perf_counter() - t0 < 5.0        # ~0.3 s; untrimmed, 4 MB of zeros take ~12 s
    np.testing.assert_array_equal(a.t_s, b.t_s)
    assert a.names == b.names and list(a.mode) == list(b.mode)
    np.testing.assert_array_equal(a.stack(SERVO_CMD), b.stack(SERVO_CMD))


def test_infinite_float_fields_read_as_nan(tmp_path):
    """A float field holding +-inf (a dead sensor's sentinel or a damaged value) is no measurement."""
    log = _mission_log()
    volts = np.full(len(log), 50.0)
    volts[[3, 9]] = [np.inf, -np.inf]
    write_ulog(FlightLog(log.t_s, {**log.channels, "battery_v": volts}, log.mode), tmp_path / "b.ulg")
    back = read_ulog(tmp_path / "b.ulg")
    assert np.isnan(back["battery_v"][[3, 9]]).all() and np.all(np.delete(back["battery_v"], [3, 9]) == 50.0)
    assert back.meta["nonfinite_values"] == {"battery_v": 2}
    assert any("2 +-inf values read as NaN" in n for n in back.meta["reader_notes"])
