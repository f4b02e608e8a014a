"""The ULog format as zgtool writes and reads it: file constants, zgtool's own topics and info
keys, PX4's ``vehicle_status`` tables, and the vehicle's parameters as ULog parameters. One module,
so the writer and the reader cannot drift apart (ULog format:
https://docs.px4.io/main/en/dev_log/ulog_file_format.html).

What zgtool writes beyond the standard sensor/state topics (ulog_write.py's docstring has the rest):

- ``vehicle_status`` (PX4 msg/vehicle_status.msg): ``nav_state`` and ``arming_state`` from the
  zgtool mode, one message at the first sample and one at each mode change (PX4 logs it on change).
  zgtool mode -> nav_state (MODE_NAV_STATE): manual -> 2 POSCTL (the pilot flies, holding
  position), countdown / ascent / microgravity / braking -> 14 OFFBOARD (the flight computer
  commands PX4; PX4 has no parabolic-flight mode), hold -> 4 AUTO_LOITER, abort -> 5 AUTO_RTL (back
  over the launch point, then hold), terminate -> 13 TERMINATION. arming_state is 2 ARMED in every
  phase (the rotors turn at constant speed for the whole log; PX4 stays armed through flight
  termination). nav_state cannot tell the four OFFBOARD phases apart, so the exact mode travels in
  ``zgtool_mode`` (index into the ``zgtool_mode_table`` info) and the reader takes it from there.
- ``actuator_outputs`` 16 wide as PX4 writes it (NUM_ACTUATOR_OUTPUTS = 16): ``noutputs`` = 4,
  output[0..3] the servo commands (us), output[4..15] zero.
- The payload accelerometer (SPEC 3/4.1 ``payload_acc_*``) in topic ``zgtool_payload_accel``
  (fields x, y, z: float32 m/s^2, body FRD, as in PX4's sensor_accel). Not a ``sensor_accel``
  instance: in PX4 logs sensor_accel instances 1, 2 are redundant IMUs, and a reader that took an
  instance for the payload sensor would mislabel every multi-IMU flight.
- The vehicle (SPEC 3 TOML schema, a plain mapping ``{section: {key: value}}``, effects as
  ``{"effects": {name: {key: value}}}``) as ULog parameters, named ``ZG_<SECTION>_<KEY>`` in upper
  case with SECTION_CODES (``[airframe] mass_kg`` -> ``ZG_AF_MASS_KG``, list items get ``_1``,
  ``_2``... : ``[rotor] spin`` -> ``ZG_ROT_SPIN_1``..``_4``, ``[effects.body_drag] x`` ->
  ``ZG_EF_BODY_DRAG_X``). Floats are PX4 ``float`` (float32) parameters, integers and booleans
  ``int32_t``. The info ``zgtool_vehicle`` (JSON) maps each name back to section, key and list
  index, keeps the float64 value (float32 would move e.g. us_per_rad = 4444.444 by 2e-4) and the
  string keys (file paths), which ULog parameters cannot hold. The reader returns the mapping
  (FlightLog.meta["vehicle_params"]); zgtool.vehicle builds the vehicle from it.
"""

from __future__ import annotations

import json
import math
import mmap
import struct
from pathlib import Path
from typing import Mapping

import numpy as np

from zgtool.errors import ZgtoolError

MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
ACC_BC = ("acc_bc_x_mps2", "acc_bc_y_mps2", "acc_bc_z_mps2")      # PX4 vehicle_acceleration
GYRO_BC = ("gyro_bc_x_radps", "gyro_bc_y_radps", "gyro_bc_z_radps")  # PX4 vehicle_angular_velocity
NAV_STATE = "nav_state"
#: Info keys zgtool writes so that its own files read back unchanged.
INFO_ORIGIN = "zgtool_t_origin_us"      # absolute timestamp (us) of t_s = 0
INFO_CHANNELS = "zgtool_channels"       # comma-separated channels actually written
INFO_MODE_TABLE = "zgtool_mode_table"   # comma-separated mode names, index = zgtool_mode.mode
INFO_VEHICLE = "zgtool_vehicle"         # JSON: parameter name -> (section, key, index, kind, float64 value)
MODE_TOPIC, SERVO_TOPIC, ROTOR_TOPIC, EXTRA_TOPIC = "zgtool_mode", "zgtool_servo", "zgtool_rotor", "zgtool_extra"
PAYLOAD_TOPIC = "zgtool_payload_accel"  # payload accelerometer x, y, z (see the module docstring)
ACTUATOR_OUTPUTS_WIDTH = 16             # PX4 actuator_outputs.msg: float32[16] output
LOG_LEVEL_INFO = ord("6")               # ULog 'L' levels are ASCII '0'..'7' (syslog)


#: PX4 vehicle_status.nav_state (msg/vehicle_status.msg; values 6-9 and 16 were re-used as
#: release 1.13 dropped the old failsafe states) -> (PX4 name, zgtool mode or None).
#: zgtool modes: pilot in control -> manual; loiter -> hold; failsafe returns and descents ->
#: abort; flight termination -> terminate. Autonomous missions, take-off, landing and offboard
#: have no zgtool counterpart (the phase of a zgtool mission is only known from zgtool_mode).
NAV_STATES = {0: ("MANUAL", "manual"), 1: ("ALTCTL", "manual"), 2: ("POSCTL", "manual"),
              3: ("AUTO_MISSION", None), 4: ("AUTO_LOITER", "hold"), 5: ("AUTO_RTL", "abort"),
              7: ("AUTO_RTGS", "abort"), 8: ("AUTO_LANDENGFAIL", "abort"), 9: ("AUTO_LANDGPSFAIL", "abort"),
              10: ("ACRO", "manual"), 12: ("DESCEND", "abort"), 13: ("TERMINATION", "terminate"),
              14: ("OFFBOARD", None), 15: ("STAB", "manual"), 16: ("RATTITUDE", "manual"),
              17: ("AUTO_TAKEOFF", None), 18: ("AUTO_LAND", None), 19: ("AUTO_FOLLOW_TARGET", None),
              20: ("AUTO_PRECLAND", None), 21: ("ORBIT", None), 22: ("AUTO_VTOL_TAKEOFF", None)}
RELEASE_1_13 = 0x010D0000   # ver_sw_release is 0xMMmmppTT (major, minor, patch, type)


def nav_state_name(value: int, release: int | None = None) -> tuple[str, str | None]:
    """PX4 name and zgtool mode of a nav_state; 6 means RCRECOVER before 1.13, POSITION_SLOW after."""
    if value == 6:
        if release and release < RELEASE_1_13:
            return "AUTO_RCRECOVER", "abort"
        if release:
            return "POSITION_SLOW", "manual"
        return "AUTO_RCRECOVER|POSITION_SLOW", None
    if 23 <= value <= 30:
        return f"EXTERNAL{value - 22}", None
    return NAV_STATES.get(value, (f"UNKNOWN_{value}", None))


#: zgtool mode -> PX4 nav_state written to vehicle_status (the module docstring says why).
MODE_NAV_STATE = {"manual": 2, "countdown": 14, "ascent": 14, "microgravity": 14, "braking": 14,
                  "hold": 4, "abort": 5, "terminate": 13}
#: PX4 vehicle_status.arming_state: 1 STANDBY (DISARMED from 1.14), 2 ARMED in every release.
ARMING_STATE_ARMED = 2

#: Vehicle sections (SPEC 3) -> the short code in parameter names; other sections: upper case.
SECTION_CODES = {"airframe": "AF", "rotor": "ROT", "servo": "SRV", "thrust_curve": "TC", "imu": "IMU",
                 "payload_accelerometer": "PAY", "mission": "MIS", "geofence": "GF", "effects": "EF"}
PARAM_PREFIX = "ZG_"
_INT32 = 2 ** 31


def param_name(section: str, key: str, index: int | None = None) -> str:
    """ULog parameter name of ``[section] key`` (item ``index`` of a list), e.g. ZG_AF_MASS_KG."""
    parts = [SECTION_CODES.get(p, p.upper()) if i == 0 else p.upper() for i, p in enumerate(section.split("."))]
    name = PARAM_PREFIX + "_".join([*parts, key.upper()])
    return name if index is None else f"{name}_{index + 1}"


def _leaves(mapping: Mapping, prefix: str = ""):
    """(section path, key, value) of every leaf; nested tables (effects.NAME) become dotted paths."""
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            yield from _leaves(value, f"{prefix}.{key}" if prefix else str(key))
        elif prefix:
            yield prefix, str(key), value


def _param(section: str, key: str, index, value) -> tuple[str, str, int | float, list]:
    """(name, ULog type, value, table row) of one numeric item; refuse what a parameter cannot hold."""
    where = f"vehicle [{section}] {key}"
    if isinstance(value, bool):
        kind, ctype, stored = "bool", "int32_t", int(value)
    elif isinstance(value, int):
        if not -_INT32 <= value < _INT32:
            raise ZgtoolError(f"{where}: {value} does not fit a ULog int32 parameter")
        kind, ctype, stored = "int", "int32_t", value
    elif isinstance(value, float):
        if not math.isfinite(value):
            raise ZgtoolError(f"{where}: {value} is not finite")
        kind, ctype, stored = "float", "float", value
    else:
        raise ZgtoolError(f"{where}: {type(value).__name__} cannot be a ULog parameter")
    name = param_name(section, key, index)
    return name, ctype, stored, [name, section, key, index, kind, stored]


def encode_vehicle_params(mapping: Mapping) -> tuple[list[tuple[str, str, int | float]], str]:
    """The vehicle mapping as ULog parameters ``(name, type, value)`` and the INFO_VEHICLE JSON."""
    params, rows, strings, seen = [], [], [], set()
    for section, key, value in _leaves(mapping):
        if value is None:
            continue
        if isinstance(value, (str, bytes)) or hasattr(value, "__fspath__"):
            strings.append([section, key, str(value)])
            continue
        items = list(enumerate(value)) if isinstance(value, (list, tuple)) else [(None, value)]
        for index, item in items:
            name, ctype, stored, row = _param(section, key, index, item)
            if name in seen:
                raise ZgtoolError(f"vehicle [{section}] {key}: parameter name {name} is used twice")
            seen.add(name)
            params.append((name, ctype, stored))
            rows.append(row)
    return params, json.dumps({"params": rows, "strings": strings}, separators=(",", ":"))


def decode_vehicle_params(params: Mapping, table_json) -> tuple[dict, list[str]]:
    """The vehicle mapping back from ULog parameters and the INFO_VEHICLE table, and notes on
    anything that did not match (a parameter missing or changed from the table's value)."""
    try:
        table = json.loads(table_json)
        rows, strings = table["params"], table["strings"]
        out, notes, lists = {}, [], {}
        for name, section, key, index, kind, exact in rows:
            if name not in params:
                notes.append(f"vehicle parameter {name} listed but not in the log")
                continue
            value = _decoded(params[name], kind, exact)
            if index is None:
                _table(out, section)[key] = value
            else:
                lists.setdefault((section, key), {})[int(index)] = value
        for (section, key), items in lists.items():
            _table(out, section)[key] = [items[i] for i in sorted(items)]
        for section, key, value in strings:
            _table(out, section)[key] = str(value)
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise ZgtoolError(f"info '{INFO_VEHICLE}': not a zgtool vehicle table ({type(exc).__name__})") from None
    return out, notes


def _decoded(stored, kind: str, exact):
    """A parameter's value as the schema type; the table's float64 when it is the same float32."""
    if kind == "bool":
        return bool(stored)
    if kind == "int":
        return int(stored)
    exact = float(exact)
    return exact if np.float32(exact) == np.float32(stored) else float(stored)


def _table(out: dict, section: str) -> dict:
    for part in str(section).split("."):
        out = out.setdefault(part, {})
    return out


#: pyulog 1.3's definitions loop (ULog._read_file_definitions): message types it parses there,
#: types that end the section, and its test for a damaged header (_check_packet_corruption).
_DEFINITION_TYPES = frozenset(b"IMFPQB")
_DATA_START_TYPES = frozenset(b"ALC")
_PYULOG_MAX_SANE_SIZE = 10000
_BASIC_TYPES = frozenset(("int8_t", "uint8_t", "int16_t", "uint16_t", "int32_t", "uint32_t", "int64_t",
                          "uint64_t", "float", "double", "bool", "char"))
#: Bounds on a format's nesting depth and flattened field count; PX4's largest messages flatten to
#: a few hundred fields, three levels deep.
_MAX_FORMAT_DEPTH, _MAX_FORMAT_FIELDS = 32, 100_000


#: No ULog message reaches further than this past its header's first byte (uint16 size + 3).
_MAX_MESSAGE_SPAN = 3 + 0xFFFF


def content_length(path: Path) -> int:
    """The file's length without the zero bytes at its end that no message can reach (loggers
    pre-allocate files; pyulog would step over a zero run one byte at a time, ~3 s per MB). Every
    message header holds a non-zero byte, so all messages end within _MAX_MESSAGE_SPAN of the
    last non-zero byte."""
    with open(path, "rb") as fh:
        size = end = fh.seek(0, 2)
        while end > 0:
            start = max(end - (1 << 20), 0)
            fh.seek(start)
            chunk = fh.read(end - start).rstrip(b"\0")
            if chunk:
                return min(size, start + len(chunk) + _MAX_MESSAGE_SPAN)
            end = start
    return 0


class FilePrefix:
    """The first ``limit`` bytes of a file, read-only, as the file object pyulog reads from."""

    def __init__(self, path: Path, limit: int):
        self._fh, self._limit = open(path, "rb"), limit

    def read(self, n: int = -1) -> bytes:
        left = max(self._limit - self._fh.tell(), 0)
        return self._fh.read(left if n is None or n < 0 else min(n, left))

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._fh.seek(self._limit + offset) if whence == 2 else self._fh.seek(offset, whence)

    def tell(self) -> int:
        return self._fh.tell()

    def close(self) -> None:
        self._fh.close()


def check_pyulog_terminates(path: Path, size: int | None = None) -> None:
    """Refuse the files on which pyulog 1.3 would not terminate. Its definitions loop steps back
    ``2 + msg_size`` bytes after a damaged header (type 0, size 0 or > 10000) to retry one byte on;
    when the header declared more bytes than remain, that step goes backwards and the walk can
    cycle for ever. This walks the section the same way (positions only: linear) and refuses a
    revisited position; it also refuses formats that contain themselves (pyulog recurses without
    end) or flatten to absurd sizes (pyulog builds one object per flattened field)."""
    with open(path, "rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            return                      # pyulog refuses it itself: not a ULog header
        size = fh.seek(0, 2) if size is None else size
        if size < 16:
            return
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            formats = _walk_definitions(buf, size, path)
    depth_of = {}
    for name in formats:
        _flat_fields(name, formats, depth_of, (), path)


def _walk_definitions(buf, size: int, path: Path) -> dict:
    """Walk the definitions section as pyulog does; return its formats {name: [(type, count)]}."""
    pos, seen, formats = 16, set(), {}
    while size - pos >= 3:
        if pos in seen:
            raise ZgtoolError(f"{path}: not a readable ULog file: a damaged message header declares more bytes "
                              f"than the file holds, and pyulog would loop back to byte {pos} forever")
        seen.add(pos)
        msg_size, msg_type = struct.unpack_from("<HB", buf, pos)
        end = min(pos + 3 + msg_size, size)
        if msg_type in _DATA_START_TYPES:
            break
        if msg_type == ord("F"):
            formats.update(_format(bytes(buf[pos + 3:end])))
        if msg_type not in _DEFINITION_TYPES and (msg_type == 0 or msg_size == 0 or msg_size > _PYULOG_MAX_SANE_SIZE):
            if end - 2 - msg_size < 0:  # pyulog would seek before the start of the file
                raise ZgtoolError(f"{path}: not a readable ULog file: the message header at byte {pos} "
                                  f"declares {msg_size} bytes, more than the file holds")
            pos = end - 2 - msg_size    # pyulog steps back to retry one byte further on
        else:
            pos = end
    return formats


def _format(data: bytes) -> dict:
    """One 'F' message as pyulog reads it ("name:type[n] field;..."); {} where pyulog drops it."""
    parts = data.decode("utf-8", "ignore").split(":")
    if len(parts) < 2:
        return {}
    fields = []
    for item in filter(None, parts[1].split(";")):
        words = item.split(" ")
        if len(words) < 2:
            return {}
        ctype, _, rest = words[0].partition("[")
        try:
            count = int(rest[:rest.find("]")]) if rest else 0
        except ValueError:
            return {}
        if not 0 <= count <= 0xFFFF:
            return {}
        fields.append((ctype, max(count, 1)))
    return {parts[0]: fields}


def _flat_fields(name: str, formats: dict, memo: dict, stack: tuple, path: Path) -> int:
    """Fields of format ``name`` once nested types are flattened (pyulog flattens them recursively);
    refuse a format that contains itself, nests too deep or flattens to too many fields."""
    if name in memo:
        return memo[name]
    if name in stack or len(stack) > _MAX_FORMAT_DEPTH:
        raise ZgtoolError(f"{path}: not a readable ULog file: format '{(stack or (name,))[0][:40]}' contains "
                          f"itself or nests deeper than {_MAX_FORMAT_DEPTH} levels")
    total = 0
    for ctype, count in formats[name]:
        inner = 1 if ctype in _BASIC_TYPES or ctype not in formats else \
            _flat_fields(ctype, formats, memo, (*stack, name), path)
        total += count * inner
        if total > _MAX_FORMAT_FIELDS:
            raise ZgtoolError(f"{path}: not a readable ULog file: format '{name[:40]}' flattens to more "
                              f"than {_MAX_FORMAT_FIELDS} fields")
    memo[name] = total
    return total
