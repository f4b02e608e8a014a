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
of output i+1 (quad-X motor i+1); messages with ``noutputs = 0`` claim no valid output and are
skipped (counted in meta["actuator_outputs_skipped"], with the values they carry, and said in
meta["reader_notes"]); zgtool_payload_accel x/y/z is the payload accelerometer (ulog_format.py).
Float fields that read +-inf are not measurements: they become NaN (counted in
meta["nonfinite_values"]).

Corrupt files: pyulog 1.3 recovers from most damage but loops forever when a damaged message
header in the definitions section declares more bytes than the file still holds (it seeks back
past its own start) and recurses without end on a format that contains itself. ``ulog_format.check_pyulog_terminates`` walks
the definitions section first exactly as pyulog will (message positions only, a linear scan) and
checks the formats' nesting, so such files are refused in one line instead of hanging; whatever
pyulog then raises on a damaged file is a refusal too. The vehicle's ZG_* parameters come back as
meta["vehicle_params"] (``vehicle_params_from_ulog`` reads only the file's definitions).
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import (ACC, BATTERY, GYRO, MODES, PAYLOAD_ACC, POS, QUAT, ROTOR_RPM, SERVO_CMD,
                                 SERVO_POS, STANDARD_CHANNELS, VEL, FlightLog)
from zgtool.io.ulog_format import (ACC_BC, EXTRA_TOPIC, GYRO_BC, INFO_CHANNELS, INFO_MODE_TABLE, INFO_ORIGIN,
                                    INFO_VEHICLE, MODE_TOPIC, NAV_STATE, PAYLOAD_TOPIC, ROTOR_TOPIC, SERVO_TOPIC,
                                    FilePrefix, check_pyulog_terminates, content_length,
                                    decode_vehicle_params, nav_state_name)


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
    ("payload_acc", PAYLOAD_TOPIC, ("x", "y", "z"), PAYLOAD_ACC, "state", None),
)
TOPICS = sorted({t for t, _ in ACC_SOURCES + GYRO_SOURCES} | {m[1] for m in MAPS} | {MODE_TOPIC, EXTRA_TOPIC})

#: A time base that loses more than this share of its samples to non-increasing stamps is corrupt.
_MAX_DROPPED_SHARE = 0.5


def topics_for(columns) -> list[str]:
    """The topics that carry ``columns`` (SPEC 4.1 names), the accelerometer candidates (the time
    base) and the mode's; every topic zgtool maps when ``columns`` is None."""
    if columns is None:
        return TOPICS
    wanted = set(columns)
    known = set(ACC) | set(GYRO) | {n for m in MAPS for n in m[3]}
    topics = {t for t, _ in ACC_SOURCES} | {"vehicle_status", MODE_TOPIC}
    topics |= {t for t, _ in GYRO_SOURCES} if wanted & set(GYRO) else set()
    topics |= {m[1] for m in MAPS if wanted & set(m[3])}
    topics |= {EXTRA_TOPIC} if wanted - known else set()
    return sorted(topics)


def read_ulog(path, columns=None) -> FlightLog:
    """Read a PX4 ULog into a FlightLog (SPEC 4.1 channel names); refuse it without an accelerometer.

    ``columns`` (optional): the channels the caller uses; pyulog then parses only the topics that
    carry them (``topics_for``), and the log holds those (and the mode) alone.
    """
    path = Path(path)
    ulog, parser_output = _parse(path, topics=topics_for(columns))
    topics = {d.name: d for d in ulog.data_list
              if d.multi_id == 0 and "timestamp" in d.data and len(d.data["timestamp"])}
    acc_topic, acc_fields = _pick_accel(topics, ulog, path)
    t_us, keep = _clean_times(topics[acc_topic].data["timestamp"], acc_topic, path)
    info = ulog.msg_info_dict
    keep_empty = INFO_CHANNELS in info      # zgtool wrote it: an all-NaN channel was a channel
    origin = _origin(info, int(t_us[0]), path)
    t_s = (t_us - origin) / 1e6
    channels = {c: _floats(topics[acc_topic].data[f])[keep] for c, f in zip(ACC, acc_fields)}
    if not any(np.isfinite(v).any() for v in channels.values()):
        raise ZgtoolError(f"{path}: field '{ACC[0]}': no finite accelerometer value in {acc_topic} "
                          f"({t_us.size} samples)")
    used, source = {"acc": acc_topic}, dict.fromkeys(ACC, acc_topic)
    for topic, fields in GYRO_SOURCES if columns is None or set(GYRO) & set(columns) else ():
        if topic in topics and set(fields) <= set(topics[topic].data):
            used["gyro"] = topic
            _add(channels, source, {}, topic, GYRO, _resample(topics[topic], fields, None, "state", t_s, origin),
                 keep_empty)
            break
    skipped = _skip_unset_outputs(topics)
    dropped = _map_topics(topics, t_s, origin, keep_empty, channels, source, used,
                          None if columns is None else {*columns, NAV_STATE})
    if skipped and skipped["messages"] == skipped["of"]:
        dropped.update(dict.fromkeys(SERVO_CMD, f"actuator_outputs: all {skipped['of']} messages say noutputs = 0"))
    nav_state = channels.get(NAV_STATE)     # a zgtool file's is derived from its modes, not a channel
    if INFO_CHANNELS in info:       # a zgtool file: NaN fillers of absent channels are not channels
        listed = set(filter(None, str(info[INFO_CHANNELS]).split(",")))
        channels = {k: v for k, v in channels.items() if k in listed}
    mode, mode_note = _mode(topics, info, nav_state, t_s, origin, path)
    if mode is not None and MODE_TOPIC in topics:
        used["mode"] = MODE_TOPIC
    meta = _meta(ulog, topics, used, t_us, origin, channels, dropped, mode_note, parser_output, nav_state)
    meta["channel_topics"] = {k: v for k, v in source.items() if k in channels}
    meta["acc_samples_dropped_nonincreasing"] = int((~keep).sum())
    _note_what_changed(meta, channels, skipped, ulog, path)
    return FlightLog(t_s, channels, mode, source=str(path), meta=meta, copy=False)   # arrays made here


def _note_what_changed(meta: dict, channels: dict, skipped: dict | None, ulog, path: Path) -> None:
    """+-inf -> NaN, the vehicle parameters, skipped actuator_outputs, and one-line notes on them."""
    meta["nonfinite_values"] = _inf_to_nan(channels)
    meta.update(_vehicle_meta(ulog, path))
    meta["actuator_outputs_skipped"] = skipped
    meta["reader_notes"] = _notes(skipped, meta)


def vehicle_params_from_ulog(path) -> dict | None:
    """The vehicle mapping (SPEC 3 TOML schema) a zgtool ULog carries as ZG_* parameters, or
    None; reads only the file's definitions section."""
    path = Path(path)
    ulog, _ = _parse(path, header_only=True)
    return _vehicle_meta(ulog, path)["vehicle_params"]


def _vehicle_meta(ulog, path: Path) -> dict:
    table = ulog.msg_info_dict.get(INFO_VEHICLE)
    if table is None:
        return {"vehicle_params": None, "vehicle_param_notes": []}
    try:
        mapping, notes = decode_vehicle_params(ulog.initial_parameters, table)
    except ZgtoolError as exc:
        raise ZgtoolError(f"{path}: {exc}") from None
    return {"vehicle_params": mapping, "vehicle_param_notes": notes}


def _notes(skipped: dict | None, meta: dict) -> list[str]:
    """One-line notes for ``log info`` on what the reader left out or changed."""
    notes = list(meta.get("vehicle_param_notes", []))
    if skipped:
        lo, hi = skipped["carried_us"]
        notes.append(f"actuator_outputs: {skipped['messages']} of {skipped['of']} messages skipped: they say "
                     f"noutputs = 0 (no valid output)" + (f" yet carry {lo:g}..{hi:g} us on outputs 1-4"
                                                          if lo is not None else ""))
    if meta["nonfinite_values"]:
        notes.append(f"{sum(meta['nonfinite_values'].values())} +-inf values read as NaN "
                     f"({', '.join(meta['nonfinite_values'])})")
    return notes


def _origin(info, first_us: int, path: Path) -> int:
    """t_s = 0 in microseconds: zgtool's stored origin when present, else the first sample."""
    if INFO_ORIGIN not in info:
        return first_us
    value = info[INFO_ORIGIN]
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= int(value) < 2 ** 62:
        raise ZgtoolError(f"{path}: field '{INFO_ORIGIN}': {str(value)[:40]!r} is not a timestamp in us")
    return int(value)


def _floats(raw) -> np.ndarray:
    """A field as float64; a signalling-NaN bit pattern (a damaged float) is a quiet NaN, silently."""
    with np.errstate(invalid="ignore"):
        return np.asarray(raw, dtype=float)


def _inf_to_nan(channels: dict) -> dict:
    """+-inf in a float field is no measurement: NaN, counted per channel."""
    counts = {}
    for name, col in channels.items():
        inf = np.isinf(col)
        if inf.any():
            channels[name] = np.where(inf, np.nan, col)
            counts[name] = int(inf.sum())
    return counts


def _skip_unset_outputs(topics: dict) -> dict | None:
    """Drop the actuator_outputs messages that say noutputs = 0 (PX4: "valid outputs"); some PX4
    1.12 logs interleave them, carrying values, with another publisher's messages on one instance."""
    ds = topics.get("actuator_outputs")
    if ds is None or "noutputs" not in ds.data:
        return None
    unset = np.asarray(ds.data["noutputs"]) == 0
    if not unset.any():
        return None
    fields = [f for f in _arr("output", 4) if f in ds.data]
    carried = np.column_stack([_floats(ds.data[f])[unset] for f in fields]) if fields else np.empty((0, 0))
    carried = carried[np.isfinite(carried) & (carried != 0)]
    report = {"messages": int(unset.sum()), "of": int(unset.size), "reason": "noutputs = 0",
              "carried_us": [float(carried.min()), float(carried.max())] if carried.size else [None, None]}
    if unset.all():
        del topics["actuator_outputs"]
    else:
        topics["actuator_outputs"] = _Subset(ds, ~unset)
    return report


class _Subset:
    """A pyulog dataset restricted to some of its messages (same name, instance and fields)."""

    def __init__(self, dataset, keep: np.ndarray):
        self.name, self.multi_id = dataset.name, dataset.multi_id
        self.data = {k: np.asarray(v)[keep] for k, v in dataset.data.items()}


def _map_topics(topics, t_s, origin: int, keep_empty: bool, channels: dict, source: dict, used: dict,
                wanted: set | None = None) -> dict:
    """Resample every mapped topic (MAPS, then zgtool_extra) that carries a ``wanted`` channel
    (None: all); return the channels dropped, why."""
    dropped, time_base_topics = {}, set(used.values())
    for group, topic, fields, names, kind, valid in MAPS:
        # vehicle_acceleration / _angular_velocity become acc_bc / gyro_bc only when not the main source
        if topic not in topics or topic in time_base_topics or (wanted is not None and not wanted & set(names)):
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


def _parse(path: Path, header_only: bool = False, topics=TOPICS):
    from pyulog import ULog
    from pyulog.core import ULogException

    if not path.is_file():
        raise ZgtoolError(f"{path}: no such file" if not path.exists() else f"{path}: not a regular file")
    size = content_length(path)
    check_pyulog_terminates(path, size)
    # pyulog reads a path through its own buffered file; the Python wrapper that hides a trailing
    # run of zero bytes costs two calls per message (half of the parse), so only such files get it.
    source = str(path) if size == path.stat().st_size else FilePrefix(path, size)
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):   # pyulog prints its corruption notes
            ulog = ULog(source, None if header_only else topics, parse_header_only=header_only)
    except ULogException as exc:
        raise ZgtoolError(f"{path}: not a readable ULog file: {exc}") from None
    except MemoryError:
        raise ZgtoolError(f"{path}: not a readable ULog file (its messages do not fit in memory)") from None
    except Exception as exc:    # noqa: BLE001 -- any failure of the parser on a damaged file is a refusal
        raise ZgtoolError(f"{path}: not a readable ULog file ({type(exc).__name__}: {str(exc)[:80]})") from None
    return ulog, out.getvalue().strip()


def _pick_accel(topics, ulog, path: Path) -> tuple[str, tuple[str, ...]]:
    found = [(t, f) for t, f in ACC_SOURCES if t in topics and set(f) <= set(topics[t].data)]
    if not found:
        names = ", ".join(t for t, _ in ACC_SOURCES)
        logged = {d.name: d for d in ulog.data_list if d.multi_id == 0}
        for topic, fields in ACC_SOURCES:
            if topic in logged:     # logged, but its format lost the fields (a damaged 'F' message)
                lacking = [f for f in ("timestamp", *fields) if f not in logged[topic].data]
                raise ZgtoolError(f"{path}: field '{ACC[0]}': the accelerometer topic {topic} has no field "
                                  f"{lacking[0] if lacking else 'timestamp'!r} (a damaged format?); zgtool "
                                  f"needs it as the time base")
        damaged = "; pyulog found the file damaged" if ulog.file_corruption else ""
        raise ZgtoolError(f"{path}: field '{ACC[0]}': no accelerometer in this ULog (none of the topics "
                          f"{names} is logged{damaged}); zgtool needs one as the time base")
    if found[0][0] == "sensor_combined":
        return found[0]
    return max(found, key=lambda tf: len(topics[tf[0]].data["timestamp"]))


def _stamps(raw) -> np.ndarray:
    """Timestamps as int64 us; a value no uint64 clock reaches in 146 000 years (>= 2**62, a
    damaged high byte) or a non-integer one is -1 (never kept)."""
    raw = np.asarray(raw)
    if raw.dtype.kind not in "iu":
        return np.full(raw.size, -1, dtype=np.int64)
    big = raw.astype(np.uint64) >= np.uint64(2 ** 62) if raw.dtype.kind == "u" else (raw < 0) | (raw >= 2 ** 62)
    return np.where(big, -1, raw.astype(np.int64, casting="unsafe"))


def _clean_times(raw, topic: str, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """int64 timestamps of the time base and the mask of samples kept: an isolated stamp later than
    its successor (a damaged byte) is dropped, then every sample not later than all before it."""
    t = _stamps(raw)
    keep = t >= 0
    spike = np.zeros(t.size, bool)
    spike[1:-1] = (t[1:-1] > t[2:]) & (t[:-2] < t[2:])
    keep &= ~spike
    idx = np.flatnonzero(keep)
    later = np.ones(idx.size, bool)
    later[1:] = t[idx[1:]] > np.maximum.accumulate(t[idx])[:-1]
    keep[idx[~later]] = False
    kept = int(keep.sum())
    if t.size < 2:
        raise ZgtoolError(f"{path}: field 'timestamp': {topic} has {t.size} sample; a flight log needs at least 2")
    if kept < 2 or kept < (1 - _MAX_DROPPED_SHARE) * t.size:
        raise ZgtoolError(f"{path}: field 'timestamp': {t.size - kept} of {t.size} {topic} samples have a "
                          f"timestamp that is not increasing; the time base is unusable")
    return t[keep], keep


def _topic_times(dataset, origin: int) -> tuple[np.ndarray, np.ndarray]:
    """Seconds since ``origin`` of a topic's messages (sorted, duplicates dropped) and their order."""
    t = _stamps(dataset.data["timestamp"])
    order = np.argsort(t, kind="stable")
    order = order[t[order] >= 0]
    t_sorted = t[order]
    first = np.ones(t_sorted.size, bool)
    first[1:] = np.diff(t_sorted) > 0
    return (t_sorted[first] - origin) / 1e6, order[first]


def _resample(dataset, fields, valid, kind: str, t_s, origin: int) -> np.ndarray:
    """Topic fields on the time base, (N, k); NaN where the topic does not cover a sample."""
    tt, order = _topic_times(dataset, origin)
    if tt.size == 0:
        return np.full((t_s.size, len(fields)), np.nan)
    data = dataset.data
    v = np.column_stack([_floats(data[f])[order] for f in fields])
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
    if MODE_TOPIC in topics and "mode" in topics[MODE_TOPIC].data:
        table = _mode_table(info, path)
        codes = _resample(topics[MODE_TOPIC], ("mode",), None, "event", t_s, origin)[:, 0]
        with np.errstate(invalid="ignore"):
            bad = np.flatnonzero(~np.isfinite(codes) | (codes >= len(table)) | (codes < 0) | (codes % 1 != 0))
        if bad.size:
            raise ZgtoolError(f"{path}: field '{MODE_TOPIC}.mode', row {bad[0] + 1}: no mode "
                              f"(code {codes[bad[0]]}, table {','.join(table)})")
        return np.array(table, dtype=object)[codes.astype(int)], "zgtool_mode"
    if nav_state is None:
        return None, "no vehicle_status"
    if not np.isfinite(nav_state).all():
        return None, "vehicle_status starts after the first accelerometer sample"
    release = _release(info)
    names = {int(v): nav_state_name(int(v), release) for v in np.unique(nav_state)}
    unmapped = [f"{v} ({n})" for v, (n, m) in names.items() if m is None]
    if unmapped:
        return None, f"nav_state without a zgtool mode: {', '.join(unmapped)}"
    return np.array([names[int(v)][1] for v in nav_state], dtype=object), "mapped from vehicle_status.nav_state"


def _mode_table(info, path: Path) -> list[str]:
    """The mode names of zgtool_mode's codes; refuse names zgtool does not know."""
    table = str(info.get(INFO_MODE_TABLE, ",".join(MODES))).split(",")
    unknown = [m for m in table if m not in MODES]
    if unknown:
        raise ZgtoolError(f"{path}: field '{INFO_MODE_TABLE}': unknown mode {unknown[0][:40]!r} "
                          f"(known: {', '.join(MODES)})")
    return table


def _release(info) -> int | None:
    """PX4's ver_sw_release word, when the file carries it as an integer."""
    value = info.get("ver_sw_release")
    return int(value) if isinstance(value, (int, np.integer)) and not isinstance(value, bool) else None


def _meta(ulog, topics, used, t_us, origin, channels, dropped, mode_note, parser_output, nav_state) -> dict:
    info = ulog.msg_info_dict
    rates, spans = {}, {}
    for topic in sorted(set(used.values())):
        t = np.sort(_stamps(topics[topic].data["timestamp"]))
        t = t[t >= 0]
        gap = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        rates[topic] = 1e6 / gap if gap > 0 else None
        spans[topic] = [float((t[0] - origin) / 1e6), float((t[-1] - origin) / 1e6)]
    nav = {}
    if nav_state is not None:
        for v in np.unique(nav_state[np.isfinite(nav_state)]):
            nav[int(v)] = nav_state_name(int(v), _release(info))[0]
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
