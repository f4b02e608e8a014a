"""PX4 ULog: the reader and the writer over one format module (``zgtool.io.ulog_format``)."""

from zgtool.io.ulog_format import (ACC_BC, GYRO_BC, MODE_NAV_STATE, NAV_STATE, NAV_STATES, nav_state_name,
                                    param_name)
from zgtool.io.ulog_read import read_ulog, vehicle_params_from_ulog
from zgtool.io.ulog_write import write_ulog

__all__ = ["read_ulog", "write_ulog", "vehicle_params_from_ulog", "nav_state_name", "param_name", "NAV_STATES",
           "MODE_NAV_STATE", "ACC_BC", "GYRO_BC", "NAV_STATE"]
