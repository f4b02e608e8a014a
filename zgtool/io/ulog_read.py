"""PX4 ULog -> FlightLog (SPEC section 4.2), parsed with pyulog.

Time base: the accelerometer's samples (``sensor_combined``; without it the faster of
``sensor_accel`` and ``vehicle_acceleration``), t_s = seconds since the first of them (for files
zgtool wrote: since the origin stored in ``zgtool_t_origin_us``). Every other topic is resampled
onto it and never extrapolated: states are interpolated linearly inside their own time span and
NaN outside it; commands (actuator_outputs) are held (zero-order) from their first message until
one median message period after their last; modes (vehicle_status, zgtool_mode) are held from
their first message to the end. Multi-instance topics: instance 0.

Units and frames, from the PX4 uORB message definitions (https://docs.px4.io/main/en/msg_docs/):
sensor_combined.accelerometer_m_s2 and sensor_accel x/y/z are accelerometer readings (specific
force) in the FRD body frame, m/s^2; vehicle_acceleration.xyz is "Bias corrected acceleration
(including gravity) in the FRD body frame", i.e. also specific force (reads -g on z at rest, as
the logs confirm), kept as ``acc_bc_*``; vehicle_angular_velocity.xyz is the bias-corrected body
rate, rad/s, kept as ``gyro_bc_*``; vehicle_attitude.q is [w, x, y, z] rotating FRD body vectors
into NED; vehicle_local_position x/y/z, vx/vy/vz are NED (origin: the estimator's local origin)
and samples its *_valid flags mark invalid are NaN; actuator_outputs.output[i] is the PWM (us)
of output i+1 (quad-X motor i+1).
"""

from __future__ import annotations

import contextlib
import io
import struct
from pathlib import Path

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import (ACC, BATTERY, GYRO, MODES, POS, QUAT, ROTOR_RPM, SERVO_CMD,
                                 SERVO_POS, STANDARD_CHANNELS, VEL, FlightLog)
from zgtool.io.ulog_format import (ACC_BC, EXTRA_TOPIC, GYRO_BC, INFO_CHANNELS, INFO_MODE_TABLE, INFO_ORIGIN,
                                    MODE_TOPIC, NAV_STATE, ROTOR_TOPIC, SERVO_TOPIC, nav_state_name)


def _arr(name: str, n: int) -> tuple[str, ...]:
    return tuple(f"{name}[{i}]" for i in range(n))


#: Accelerometer / gyro sources, best first: (topic, fields).
ACC_SOURCES = (("sensor_combined", _arr("accelerometer_m_s2", 3)), ("sensor_accel", ("x", "y", "z")),
               ("vehicle_acceleration", _arr("xyz", 3)))
GYRO_SOURCES = (("sensor_combined", _arr("gyro_rad", 3)), ("vehicle_angular_velocity", _arr("xyz", 3)),
                ("sensor_gyro", ("x", "y", "z")))
#: (group, topic, fields, channels, kind, validity-flag field per channel or None).
#: kind: "state" linear, "quat" normalised linear, "hold" zero-order hold, "event" held to the end.
MAPS = (
    ("q", "vehicle_attitude", _arr("q", 4), QUAT, "quat", None),
    ("pos", "vehicle_local_position", ("x", "y", "z"), POS, "state", ("xy_valid", "xy_valid", "z_valid")),
    ("vel", "vehicle_local_position", ("vx", "vy", "vz"), VEL, "state", ("v_xy_valid", "v_xy_valid", "v_z_valid")),
    ("servo_cmd", "actuator_outputs", _arr("output", 4), SERVO_CMD, "hold", None),
    ("battery", "battery_status", ("voltage_v",), BATTERY, "state", None),
    ("nav_state", "vehicle_status", ("nav_state",), (NAV_STATE,), "event", None),
    ("acc_bc", "vehicle_acceleration", _arr("xyz", 3), ACC_BC, "state", None),
    ("gyro_bc", "vehicle_angular_velocity", _arr("xyz", 3), GYRO_BC, "state", None),
    ("servo_pos", SERVO_TOPIC, _arr("position_us", 4), SERVO_POS, "state", None),
    ("rotor_rpm", ROTOR_TOPIC, _arr("rpm", 4), ROTOR_RPM, "state", None),
)
TOPICS = sorted({t for t, _ in ACC_SOURCES + GYRO_SOURCES} | {m[1] for m in MAPS} | {MODE_TOPIC, EXTRA_TOPIC})

def read_ulog(path) -> FlightLog:
    """Read a PX4 ULog into a FlightLog (SPEC 4.1 channel names); refuse it without an accelerometer."""
    path = Path(path)
    ulog, parser_output = _parse(path)
    topics = {d.name: d for d in ulog.data_list if d.multi_id == 0 and len(d.data["timestamp"])}
    acc_topic, acc_fields = _pick_accel(topics, path)
    t_us, keep = _clean_times(topics[acc_topic].data["timestamp"])
    info = ulog.msg_info_dict
    keep_empty = INFO_CHANNELS in info      # zgtool wrote it: an all-NaN channel was a channel
    origin = int(info[INFO_ORIGIN]) if INFO_ORIGIN in info else int(t_us[0])
    t_s = (t_us - origin) / 1e6
    channels = {c: np.asarray(topics[acc_topic].data[f], float)[keep] for c, f in zip(ACC, acc_fields)}
    used, source = {"acc": acc_topic}, dict.fromkeys(ACC, acc_topic)
    for topic, fields in GYRO_SOURCES:
        if topic in topics and set(fields) <= set(topics[topic].data):
            used["gyro"] = topic
            _add(channels, source, {}, topic, GYRO, _resample(topics[topic], fields, None, "state", t_s, origin),
                 keep_empty)
            break
    dropped = _map_topics(topics, t_s, origin, keep_empty, channels, source, used)
    if INFO_CHANNELS in info:       # a zgtool file: NaN fillers of absent channels are not channels
        listed = set(filter(None, str(info[INFO_CHANNELS]).split(",")))
        channels = {k: v for k, v in channels.items() if k in listed}
    mode, mode_note = _mode(topics, info, channels.get(NAV_STATE), t_s, origin, path)
    if mode is not None and MODE_TOPIC in topics:
        used["mode"] = MODE_TOPIC
    meta = _meta(ulog, topics, used, t_us, origin, channels, dropped, mode_note, parser_output)
    meta["channel_topics"] = {k: v for k, v in source.items() if k in channels}
    meta["acc_samples_dropped_nonincreasing"] = int((~keep).sum())
    return FlightLog(t_s, channels, mode, source=str(path), meta=meta)


def _map_topics(topics, t_s, origin: int, keep_empty: bool, channels: dict, source: dict, used: dict) -> dict:
    """Resample every mapped topic (MAPS, then zgtool_extra); return the channels dropped, why."""
    dropped, time_base_topics = {}, set(used.values())
    for group, topic, fields, names, kind, valid in MAPS:
        # vehicle_acceleration / _angular_velocity become acc_bc / gyro_bc only when not the main source
        if topic not in topics or topic in time_base_topics:
            continue
        data = topics[topic].data
        absent = sorted(set(fields) - set(data))
        if absent:                                      # an older or foreign message layout
            dropped.update(dict.fromkeys(names, f"{topic}: no field {', '.join(absent)}"))
            continue
        used[group] = topic
        valid = None if keep_empty else valid           # zgtool's own flags only repeat its NaNs
        why = {n: f"{topic}.{flag} is false in every message" for n, flag in zip(names, valid or ())
               if flag in data and not np.any(data[flag])}
        _add(channels, source, dropped, topic, names,
             _resample(topics[topic], fields, valid, kind, t_s, origin), keep_empty, why)
    if EXTRA_TOPIC in topics:
        fields = tuple(f for f in topics[EXTRA_TOPIC].data if f != "timestamp")
        used["extra"] = EXTRA_TOPIC
        _add(channels, source, dropped, EXTRA_TOPIC, fields,
             _resample(topics[EXTRA_TOPIC], fields, None, "state", t_s, origin), keep_empty)
    return dropped


def _add(channels: dict, source: dict, dropped: dict, topic: str, names, values: np.ndarray,
         keep_empty: bool, why: dict | None = None) -> None:
    """Keep the columns with at least one valid sample; note the others as dropped."""
    for name, col in zip(names, values.T):
        if keep_empty or np.isfinite(col).any():
            channels[name], source[name] = col, topic
        else:
            dropped[name] = (why or {}).get(name, f"{topic}: no valid sample within the accelerometer's span")


def _parse(path: Path):
    from pyulog import ULog
    from pyulog.core import ULogException

    if not path.is_file():
        raise ZgtoolError(f"{path}: no such file" if not path.exists() else f"{path}: not a regular file")
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):   # pyulog prints its corruption notes
            ulog = ULog(str(path), TOPICS)
    except ULogException as exc:
        raise ZgtoolError(f"{path}: not a readable ULog file: {exc}") from None
    except (OSError, ValueError, struct.error, IndexError, KeyError, OverflowError) as exc:
        raise ZgtoolError(f"{path}: not a readable ULog file ({type(exc).__name__}: {exc})") from None
    return ulog, out.getvalue().strip()


def _pick_accel(topics, path: Path) -> tuple[str, tuple[str, ...]]:
    found = [(t, f) for t, f in ACC_SOURCES if t in topics and set(f) <= set(topics[t].data)]
    if not found:
        names = ", ".join(t for t, _ in ACC_SOURCES)
        raise ZgtoolError(f"{path}: field '{ACC[0]}': no accelerometer in this ULog (none of the topics "
                          f"{names} is logged); zgtool needs one as the time base")
    if found[0][0] == "sensor_combined":
        return found[0]
    return max(found, key=lambda tf: len(topics[tf[0]].data["timestamp"]))


def _clean_times(raw) -> tuple[np.ndarray, np.ndarray]:
    """int64 timestamps and the mask of samples kept (each strictly later than all before it)."""
    t = np.asarray(raw).astype(np.int64)
    keep = np.ones(t.size, bool)
    keep[1:] = t[1:] > np.maximum.accumulate(t)[:-1]
    return t[keep], keep


def _topic_times(dataset, origin: int) -> tuple[np.ndarray, np.ndarray]:
    """Seconds since ``origin`` of a topic's messages (sorted, duplicates dropped) and their order."""
    t = np.asarray(dataset.data["timestamp"]).astype(np.int64)
    order = np.argsort(t, kind="stable")
    t_sorted = t[order]
    first = np.ones(t.size, bool)
    first[1:] = np.diff(t_sorted) > 0
    return (t_sorted[first] - origin) / 1e6, order[first]


def _resample(dataset, fields, valid, kind: str, t_s, origin: int) -> np.ndarray:
    """Topic fields on the time base, (N, k); NaN where the topic does not cover a sample."""
    tt, order = _topic_times(dataset, origin)
    data = dataset.data
    v = np.column_stack([np.asarray(data[f], float)[order] for f in fields])
    if valid is not None:
        for i, flag in enumerate(valid):
            if flag in data:
                v[np.asarray(data[flag])[order] == 0, i] = np.nan
    if "noutputs" in data:          # actuator_outputs.msg: "uint32 noutputs # valid outputs"
        n_out = np.asarray(data["noutputs"])[order]
        v[np.arange(v.shape[1])[None, :] >= n_out[:, None]] = np.nan
    if kind in ("hold", "event"):
        hold = np.inf if kind == "event" else (float(np.median(np.diff(tt))) if tt.size > 1 else 0.0)
        return _zoh(tt, v, t_s, hold)
    if kind == "quat":
        return _interp_quat(tt, v, t_s)
    return np.column_stack([_interp(tt, v[:, i], t_s) for i in range(v.shape[1])])


def _interp(tt, v, t) -> np.ndarray:
    """Linear interpolation inside [tt[0], tt[-1]], NaN outside; exact at the topic's own samples
    (so a NaN neighbour does not spoil a sample that was logged at that very time)."""
    out = np.full(t.size, np.nan)
    inside = (t >= tt[0]) & (t <= tt[-1])
    if tt.size == 1:
        out[inside] = v[0]
        return out
    x = t[inside]
    j = np.clip(np.searchsorted(tt, x, side="right") - 1, 0, tt.size - 2)
    w = (x - tt[j]) / (tt[j + 1] - tt[j])
    with np.errstate(invalid="ignore"):
        out[inside] = np.where(w == 0, v[j], np.where(w == 1, v[j + 1], v[j] + w * (v[j + 1] - v[j])))
    return out


def _interp_quat(tt, q, t) -> np.ndarray:
    """Normalised linear interpolation (nlerp; Dam, Koch & Lillholm 1998, "Quaternions,
    Interpolation and Animation", DIKU-TR-98/5, sec. 6.2) after putting consecutive quaternions in
    one hemisphere (q and -q are the same rotation). Logged samples are returned unchanged."""
    flips = np.ones(len(q))
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips[1:] = np.cumprod(np.where(dots < 0, -1.0, 1.0))
    aligned = q * flips[:, None]
    out = np.column_stack([_interp(tt, aligned[:, i], t) for i in range(4)])
    exact = np.searchsorted(tt, t)
    hit = (exact < tt.size) & (tt[np.minimum(exact, tt.size - 1)] == t)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(hit[:, None], q[np.minimum(exact, tt.size - 1)], out / norm)
    return out


def _zoh(tt, v, t, hold_s: float) -> np.ndarray:
    """Zero-order hold from each message to the next; nothing before the first message and
    nothing later than ``hold_s`` after the last one."""
    j = np.searchsorted(tt, t, side="right") - 1
    ok = (j >= 0) & (t <= tt[-1] + hold_s)
    out = np.full((t.size, v.shape[1]), np.nan)
    out[ok] = v[j[ok]]
    return out


def _mode(topics, info, nav_state, t_s, origin: int, path: Path):
    """Mode per sample from zgtool_mode (exact) or mapped from nav_state; None when incomplete."""
    if MODE_TOPIC in topics:
        table = str(info.get(INFO_MODE_TABLE, ",".join(MODES))).split(",")
        codes = _resample(topics[MODE_TOPIC], ("mode",), None, "event", t_s, origin)[:, 0]
        bad = np.flatnonzero(~np.isfinite(codes) | (codes >= len(table)))
        if bad.size:
            raise ZgtoolError(f"{path}: field '{MODE_TOPIC}.mode', row {bad[0] + 1}: no mode "
                              f"(code {codes[bad[0]]}, table {','.join(table)})")
        return np.array(table, dtype=object)[codes.astype(int)], "zgtool_mode"
    if nav_state is None:
        return None, "no vehicle_status"
    if not np.isfinite(nav_state).all():
        return None, "vehicle_status starts after the first accelerometer sample"
    release = info.get("ver_sw_release")
    names = {int(v): nav_state_name(int(v), release) for v in np.unique(nav_state)}
    unmapped = [f"{v} ({n})" for v, (n, m) in names.items() if m is None]
    if unmapped:
        return None, f"nav_state without a zgtool mode: {', '.join(unmapped)}"
    return np.array([names[int(v)][1] for v in nav_state], dtype=object), "mapped from vehicle_status.nav_state"


def _meta(ulog, topics, used, t_us, origin, channels, dropped, mode_note, parser_output) -> dict:
    info = ulog.msg_info_dict
    rates, spans = {}, {}
    for topic in sorted(set(used.values())):
        t = np.sort(np.asarray(topics[topic].data["timestamp"]).astype(np.int64))
        gap = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        rates[topic] = 1e6 / gap if gap > 0 else None
        spans[topic] = [float((t[0] - origin) / 1e6), float((t[-1] - origin) / 1e6)]
    nav = {}
    if NAV_STATE in channels:
        for v in np.unique(channels[NAV_STATE][np.isfinite(channels[NAV_STATE])]):
            nav[int(v)] = nav_state_name(int(v), info.get("ver_sw_release"))[0]
    return {
        "format": "ulog", "t_origin_us": origin, "first_sample_timestamp_us": int(t_us[0]),
        "topics_used": dict(used), "topic_rates_hz": rates, "topic_spans_s": spans,
        "channels_present": [c for c in STANDARD_CHANNELS if c in channels],
        "channels_lacking": [c for c in STANDARD_CHANNELS if c not in channels],
        "channels_dropped": dropped, "mode_source": mode_note, "nav_states": nav,
        "zgtool_written": INFO_CHANNELS in info,
        "info": {k: info[k] for k in ("sys_name", "ver_hw", "ver_sw", "ver_sw_release") if k in info},
        "file_corruption": bool(ulog.file_corruption), "data_appended": bool(ulog.has_data_appended),
        "dropouts": len(ulog.dropouts), "parser_output": parser_output,
    }
