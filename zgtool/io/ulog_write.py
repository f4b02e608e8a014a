"""FlightLog -> PX4 ULog v1 (SPEC section 4.2), written with ``struct`` and numpy, atomically.

File layout (PX4 "ULog File Format", https://docs.px4.io/main/en/dev_log/ulog_file_format.html):
a 16-byte header (magic ``ULog`` 0x01 0x12 0x35, version byte 1, uint64 timestamp in us), then
messages, each ``uint16 msg_size`` (payload bytes) + ``uint8 msg_type`` + payload, little endian:
'B' flag bits (must come first), 'I' information, 'F' format ("name:type field;..."), 'A'
add-logged subscription (multi_id, msg_id, name), then the data section with 'L' logged strings
and 'D' data messages (msg_id + the packed fields, first field ``uint64_t timestamp``).

Standard channels go to the PX4 topics PX4's own tools know (sensor_combined, vehicle_attitude,
vehicle_local_position, actuator_outputs 16 wide, battery_status, vehicle_status, vehicle_acceleration,
vehicle_angular_velocity), with PX4 field names and float32 values as PX4 logs them. Channels
with no PX4 topic go to ``zgtool_*`` topics (the payload accelerometer to zgtool_payload_accel).
Every topic gets one message per FlightLog sample (same timestamp), so reading back needs no
resampling and returns the written values exactly: float32 channels to float32 precision
(relative 2**-24), ``zgtool_extra`` channels exactly (float64), t_s to 0.5 us (timestamps are
integer microseconds). vehicle_status is the exception: one message per mode change (or per valid
nav_state sample of a log that carries PX4's own nav_state). zgtool's mode -> nav_state /
arming_state mapping and the vehicle parameters (``ZG_*`` ULog parameters, from
``vehicle_params`` or the log's ``meta["vehicle_params"]``) are documented in ulog_format.py.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.io.atomic import atomic_path
from zgtool.io.ulog_format import (ACC_BC, ACTUATOR_OUTPUTS_WIDTH, ARMING_STATE_ARMED, EXTRA_TOPIC, GYRO_BC,
                                    INFO_CHANNELS, INFO_MODE_TABLE, INFO_ORIGIN, INFO_VEHICLE, LOG_LEVEL_INFO,
                                    MAGIC, MODE_NAV_STATE, MODE_TOPIC, NAV_STATE, PAYLOAD_TOPIC, ROTOR_TOPIC,
                                    SERVO_TOPIC, VERSION, encode_vehicle_params)
from zgtool.io.flightlog import (ACC, BATTERY, GYRO, MODES, PAYLOAD_ACC, POS, QUAT, ROTOR_RPM, SERVO_CMD,
                                 SERVO_POS, VEL, FlightLog)


_NUMPY = {"uint64_t": "<u8", "uint32_t": "<u4", "int32_t": "<i4", "uint8_t": "u1", "bool": "u1",
          "float": "<f4", "double": "<f8"}
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class _Field:
    ctype: str            # ULog base type
    name: str
    values: np.ndarray    # (N,) or (N, k) for arrays

    @property
    def count(self) -> int:
        return 1 if self.values.ndim == 1 else self.values.shape[1]

    @property
    def decl(self) -> str:
        return f"{self.ctype}[{self.count}] {self.name}" if self.values.ndim == 2 else f"{self.ctype} {self.name}"


@dataclass(frozen=True)
class _Topic:
    name: str
    fields: tuple[_Field, ...]
    rows: np.ndarray | None = None   # sample indices that get a message; None: every sample


def write_ulog(log: FlightLog, path, vehicle_params=None) -> None:
    """Write ``log`` as a ULog v1 file at ``path`` (whole or nothing). ``vehicle_params`` (default
    ``log.meta["vehicle_params"]``): the vehicle as a SPEC 3 TOML-schema mapping, written as ULog
    parameters (ulog_format.py)."""
    path = Path(path)
    if vehicle_params is None:
        vehicle_params = log.meta.get("vehicle_params")
    params, vehicle_table = encode_vehicle_params(vehicle_params) if vehicle_params else ([], None)
    if log.missing(ACC):
        raise ZgtoolError(f"{path}: field '{log.missing(ACC)[0]}': a ULog needs the accelerometer "
                          f"channels {', '.join(ACC)} (they are its time base)")
    stamps, origin = _timestamps(log, path)
    topics, written = _topics(log, stamps, path)
    mode_table = ",".join(MODES) if log.mode is not None else None
    infos = [("sys_name", "zgtool"), ("zgtool_source", str(log.source)), (INFO_CHANNELS, ",".join(written))]
    if mode_table:
        infos.append((INFO_MODE_TABLE, mode_table))
    if vehicle_table is not None:
        if len(vehicle_table.encode()) > 60000:
            raise ZgtoolError(f"{path}: the vehicle's parameter table ({len(vehicle_table)} bytes) does not "
                              f"fit one ULog info message")
        infos.append((INFO_VEHICLE, vehicle_table))
    blob = b"".join([
        MAGIC + bytes([VERSION]) + struct.pack("<Q", int(stamps[0])),
        _msg("B", bytes(16) + struct.pack("<3Q", 0, 0, 0)),      # no compat/incompat flags, nothing appended
        *(_info_str(k, v) for k, v in infos),
        _msg("I", _info_key("uint64_t", INFO_ORIGIN) + struct.pack("<Q", origin)),
        *(_param_msg(*p) for p in params),
        *(_msg("F", f"{t.name}:uint64_t timestamp;{''.join(f.decl + ';' for f in t.fields)}".encode())
          for t in topics),
        *(_msg("A", struct.pack("<BH", 0, i) + t.name.encode()) for i, t in enumerate(topics)),
        _msg("L", struct.pack("<BQ", LOG_LEVEL_INFO, int(stamps[0]))
             + f"zgtool: {len(log)} samples from {log.source}".encode()),
        _data_section(topics, stamps),
    ])
    with atomic_path(path) as tmp:
        tmp.write_bytes(blob)


def _timestamps(log: FlightLog, path: Path) -> tuple[np.ndarray, int]:
    """Integer-us timestamps ``origin + round(t_s * 1e6)``; refuse samples closer than 1 us."""
    origin = log.meta.get("t_origin_us")
    origin = int(origin) if isinstance(origin, (int, np.integer)) and origin >= 0 else 0
    rel = np.rint(log.t_s * 1e6).astype(np.int64)
    origin = max(origin, int(-rel[0]))          # ULog timestamps are unsigned
    stamps = rel + origin
    bad = np.flatnonzero(np.diff(stamps) <= 0)
    if bad.size:
        raise ZgtoolError(f"{path}: field 't_s', row {bad[0] + 2}: samples closer than 1 us cannot be "
                          f"told apart in a ULog (timestamps are integer microseconds)")
    return stamps.astype(np.uint64), origin


def _f32(log: FlightLog, names, path: Path) -> np.ndarray:
    """Channels as an (N, k) float32 array; absent channels are NaN; refuse float32 overflow."""
    cols = []
    for name in names:
        v = log.channels.get(name)
        if v is None:
            cols.append(np.full(len(log), np.nan, dtype=np.float32))
            continue
        with np.errstate(over="ignore"):
            v32 = v.astype(np.float32)
        over = np.flatnonzero(np.isfinite(v) & ~np.isfinite(v32))
        if over.size:
            raise ZgtoolError(f"{path}: field '{name}', row {over[0] + 1}: {v[over[0]]!r} exceeds the "
                              f"float32 range of a ULog field")
        cols.append(v32)
    return np.column_stack(cols)


def _present(log: FlightLog, names) -> list[str]:
    return [n for n in names if n in log.channels]


def _topics(log: FlightLog, stamps: np.ndarray, path: Path) -> tuple[list[_Topic], list[str]]:
    n = len(log)
    gaps = np.diff(stamps.astype(np.int64))
    # integration period of each sample (us), as PX4 fills it; the first sample gets the median
    dt_us = np.minimum(np.concatenate([[int(np.median(gaps)) if gaps.size else 0], gaps]), 2**32 - 1)
    dt_us = dt_us.astype(np.uint32)
    finite = lambda a: np.isfinite(a).astype(np.uint8)  # noqa: E731 -- PX4 validity flags
    topics = [_Topic("sensor_combined", (
        _Field("float", "gyro_rad", _f32(log, GYRO, path)),
        _Field("uint32_t", "gyro_integral_dt", dt_us),
        _Field("int32_t", "accelerometer_timestamp_relative", np.zeros(n, np.int32)),
        _Field("float", "accelerometer_m_s2", _f32(log, ACC, path)),
        _Field("uint32_t", "accelerometer_integral_dt", dt_us)))]
    written = _present(log, ACC + GYRO)
    if _present(log, QUAT):
        topics.append(_Topic("vehicle_attitude", (_Field("float", "q", _f32(log, QUAT, path)),)))
        written += _present(log, QUAT)
    if _present(log, POS + VEL):
        p, v = _f32(log, POS, path), _f32(log, VEL, path)
        fields = [_Field("float", k, p[:, i]) for i, k in enumerate("xyz")]
        fields += [_Field("float", k, v[:, i]) for i, k in enumerate(("vx", "vy", "vz"))]
        fields += [_Field("bool", "xy_valid", finite(p[:, 0] + p[:, 1])),
                   _Field("bool", "z_valid", finite(p[:, 2])),
                   _Field("bool", "v_xy_valid", finite(v[:, 0] + v[:, 1])),
                   _Field("bool", "v_z_valid", finite(v[:, 2]))]
        topics.append(_Topic("vehicle_local_position", tuple(fields)))
        written += _present(log, POS + VEL)
    simple = [("actuator_outputs", SERVO_CMD, "output"), ("battery_status", BATTERY, "voltage_v"),
              ("vehicle_acceleration", ACC_BC, "xyz"), ("vehicle_angular_velocity", GYRO_BC, "xyz"),
              (SERVO_TOPIC, SERVO_POS, "position_us"), (ROTOR_TOPIC, ROTOR_RPM, "rpm")]
    topics += _payload_topic(log, path)
    written += _present(log, PAYLOAD_ACC)
    for topic, names, field in simple:
        if not _present(log, names):
            continue
        values = _f32(log, names, path)
        head = ()
        if topic == "actuator_outputs":     # PX4: "uint32 noutputs # valid outputs", float32[16] output
            head = (_Field("uint32_t", "noutputs", np.full(n, len(names), np.uint32)),)
            values = np.hstack([values, np.zeros((n, ACTUATOR_OUTPUTS_WIDTH - len(names)), np.float32)])
        body = _Field("float", field, values if values.shape[1] > 1 else values[:, 0])
        topics.append(_Topic(topic, head + (body,)))
        written += _present(log, names)
    topics += _status_and_mode(log, path)
    written += [NAV_STATE] if NAV_STATE in log.channels else []
    extra = _extra_topic(log, set(written), path)
    if extra is not None:
        topics.append(extra)
        written += [f.name for f in extra.fields]
    return topics, written


def _payload_topic(log: FlightLog, path: Path) -> list[_Topic]:
    """The payload accelerometer as zgtool_payload_accel x, y, z (ulog_format.py says why not sensor_accel)."""
    if not _present(log, PAYLOAD_ACC):
        return []
    values = _f32(log, PAYLOAD_ACC, path)
    return [_Topic(PAYLOAD_TOPIC, tuple(_Field("float", k, values[:, i]) for i, k in enumerate("xyz")))]


def _mode_codes(log: FlightLog, path: Path) -> np.ndarray:
    """Index of each sample's mode in MODES; refuse a mode zgtool does not know."""
    index = {m: i for i, m in enumerate(MODES)}
    codes = np.array([index.get(str(m), -1) for m in log.mode])
    bad = np.flatnonzero(codes < 0)
    if bad.size:
        raise ZgtoolError(f"{path}: field 'mode', row {bad[0] + 1}: unknown mode '{log.mode[bad[0]]}' "
                          f"(known: {', '.join(MODES)})")
    return codes


def _status_from_modes(codes: np.ndarray) -> _Topic:
    """vehicle_status at the first sample and at every mode change: MODE_NAV_STATE, armed."""
    rows = np.flatnonzero(np.concatenate([[True], codes[1:] != codes[:-1]]))
    nav = np.array([MODE_NAV_STATE[MODES[c]] for c in codes[rows]], dtype=np.uint8)
    return _Topic("vehicle_status", (_Field("uint8_t", NAV_STATE, nav),
                                     _Field("uint8_t", "arming_state", np.full(rows.size, ARMING_STATE_ARMED, np.uint8))),
                  rows)


def _status_and_mode(log: FlightLog, path: Path) -> list[_Topic]:
    out = []
    codes = _mode_codes(log, path) if log.mode is not None else None
    if NAV_STATE not in log.channels and codes is not None:
        out.append(_status_from_modes(codes))
    if NAV_STATE in log.channels:
        v = log[NAV_STATE]
        rows = np.flatnonzero(np.isfinite(v))
        bad = rows[(v[rows] < 0) | (v[rows] > 255) | (v[rows] != np.round(v[rows]))]
        if bad.size:
            raise ZgtoolError(f"{path}: field '{NAV_STATE}', row {bad[0] + 1}: {v[bad[0]]} is not a "
                              f"PX4 nav_state (an integer 0..255)")
        out.append(_Topic("vehicle_status", (_Field("uint8_t", NAV_STATE, v[rows].astype(np.uint8)),), rows))
    if codes is not None:
        out.append(_Topic(MODE_TOPIC, (_Field("uint8_t", "mode", codes.astype(np.uint8)),)))
    return out


def _extra_topic(log: FlightLog, written: set[str], path: Path) -> _Topic | None:
    """Every channel no other topic took, as a float64 field of ``zgtool_extra`` (exact round trip)."""
    names = [n for n in log.channels if n not in written]
    if not names:
        return None
    for name in names:
        if not _IDENT.match(name) or name == "timestamp":
            raise ZgtoolError(f"{path}: field '{name}': not usable as a ULog field name "
                              f"(letters, digits and '_', not starting with a digit)")
    if 8 + 8 * len(names) + 2 > 65535:
        raise ZgtoolError(f"{path}: {len(names)} extra channels do not fit one ULog message (at most 8190)")
    return _Topic(EXTRA_TOPIC, tuple(_Field("double", n, log[n]) for n in names))


def _msg(kind: str, payload: bytes) -> bytes:
    if len(payload) > 65535:
        raise ZgtoolError(f"ULog '{kind}' message of {len(payload)} bytes exceeds the 65535-byte limit")
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def _info_key(ctype: str, key: str) -> bytes:
    k = f"{ctype} {key}".encode()
    return struct.pack("<B", len(k)) + k


def _param_msg(name: str, ctype: str, value) -> bytes:
    """A ULog 'P' parameter message: same layout as 'I' (PX4 parameters are int32_t or float)."""
    return _msg("P", _info_key(ctype, name) + struct.pack("<i" if ctype == "int32_t" else "<f", value))


def _info_str(key: str, value: str) -> bytes:
    raw = value.encode("utf-8")[:60000]   # strings carry no terminating NUL in ULog
    return _msg("I", _info_key(f"char[{len(raw)}]", key) + raw)


def _rows(topic: _Topic, msg_id: int, stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sample index, (n, L) uint8 bytes of complete 'D' messages) for one topic."""
    idx = np.arange(stamps.size) if topic.rows is None else topic.rows
    dtype = [("size", "<u2"), ("type", "u1"), ("msg_id", "<u2"), ("timestamp", "<u8")]
    dtype += [(f.name, _NUMPY[f.ctype], (f.count,)) if f.values.ndim == 2 else (f.name, _NUMPY[f.ctype])
              for f in topic.fields]
    rec = np.zeros(idx.size, dtype=np.dtype(dtype))     # packed: no alignment padding, as ULog wants
    rec["size"] = rec.dtype.itemsize - 3
    rec["type"] = ord("D")
    rec["msg_id"] = msg_id
    rec["timestamp"] = stamps[idx]
    for f in topic.fields:
        values = f.values if topic.rows is None or f.values.shape[0] == idx.size else f.values[idx]
        rec[f.name] = values
    return idx, rec.view(np.uint8).reshape(idx.size, rec.dtype.itemsize)


def _data_section(topics: list[_Topic], stamps: np.ndarray) -> bytes:
    """All 'D' messages, in time order and, within one sample, in topic order (as a logger would)."""
    parts = [_rows(t, i, stamps) for i, t in enumerate(topics)]
    keys = np.concatenate([idx * len(topics) + k for k, (idx, _) in enumerate(parts)])
    lengths = np.concatenate([np.full(idx.size, b.shape[1]) for idx, b in parts])
    order = np.argsort(keys, kind="stable")
    offsets = np.empty(keys.size, dtype=np.int64)
    offsets[order] = np.concatenate([[0], np.cumsum(lengths[order])[:-1]])
    out = np.empty(int(lengths.sum()), dtype=np.uint8)
    start = 0
    for idx, block in parts:
        off = offsets[start:start + idx.size]
        out[off[:, None] + np.arange(block.shape[1])] = block
        start += idx.size
    return out.tobytes()
