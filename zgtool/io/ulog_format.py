"""The ULog format as zgtool writes and reads it: file constants, zgtool's own topics and info
keys, and PX4's ``vehicle_status.nav_state`` table. One module, so the writer and the reader
cannot drift apart (ULog format: https://docs.px4.io/main/en/dev_log/ulog_file_format.html)."""

from __future__ import annotations

MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
ACC_BC = ("acc_bc_x_mps2", "acc_bc_y_mps2", "acc_bc_z_mps2")      # PX4 vehicle_acceleration
GYRO_BC = ("gyro_bc_x_radps", "gyro_bc_y_radps", "gyro_bc_z_radps")  # PX4 vehicle_angular_velocity
NAV_STATE = "nav_state"
#: Info keys zgtool writes so that its own files read back unchanged.
INFO_ORIGIN = "zgtool_t_origin_us"      # absolute timestamp (us) of t_s = 0
INFO_CHANNELS = "zgtool_channels"       # comma-separated channels actually written
INFO_MODE_TABLE = "zgtool_mode_table"   # comma-separated mode names, index = zgtool_mode.mode
MODE_TOPIC, SERVO_TOPIC, ROTOR_TOPIC, EXTRA_TOPIC = "zgtool_mode", "zgtool_servo", "zgtool_rotor", "zgtool_extra"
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
