"""Log and parameter tables of contents (TOC), as the firmware describes them over CRTP.

A TOC item is ``(name, type)`` plus, here, how the simulator reads or writes it. The byte
encodings (type codes, the ``group\\0name\\0`` naming, the CRC that lets cflib cache a TOC) are
the firmware's; the variables are a realistic subset of a Crazyflie 2.1 running the Kalman
estimator and the PID controller.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from swarmtouch_sim.swarm.model import SwarmModel

# Log variable type codes (firmware log.h) and their little-endian struct formats.
LOG_TYPES: dict[int, str] = {1: "<B", 2: "<H", 3: "<I", 4: "<b", 5: "<h", 6: "<i", 7: "<f", 8: "<e"}
LOG_UINT8, LOG_UINT16, LOG_UINT32, LOG_INT8, LOG_INT16, LOG_INT32, LOG_FLOAT, LOG_FP16 = range(1, 9)

# Parameter type codes (firmware param.h); 0x40 marks read-only.
PARAM_TYPES: dict[int, str] = {0x08: "<B", 0x09: "<H", 0x0A: "<I", 0x0B: "<Q", 0x00: "<b",
                               0x01: "<h", 0x02: "<i", 0x03: "<q", 0x05: "<e", 0x06: "<f",
                               0x07: "<d"}
PARAM_UINT8, PARAM_UINT16, PARAM_UINT32, PARAM_FLOAT = 0x08, 0x09, 0x0A, 0x06
PARAM_RONLY = 0x40

_INT_LIMITS = {"<B": (0, 0xFF), "<H": (0, 0xFFFF), "<I": (0, 0xFFFFFFFF),
               "<Q": (0, 2**64 - 1), "<b": (-0x80, 0x7F), "<h": (-0x8000, 0x7FFF),
               "<i": (-2**31, 2**31 - 1), "<q": (-2**63, 2**63 - 1)}


def pack_value(fmt: str, value: float) -> bytes:
    """Pack ``value`` as ``fmt``, saturating integers the way a C cast of a float would not crash.

    Parameters
    ----------
    fmt
        A struct format from :data:`LOG_TYPES` or :data:`PARAM_TYPES`.
    value
        The value; NaN packs as 0 for integer formats.
    """
    if fmt in _INT_LIMITS:
        lo, hi = _INT_LIMITS[fmt]
        as_int = 0 if (isinstance(value, float) and math.isnan(value)) else int(round(value))
        return struct.pack(fmt, min(max(as_int, lo), hi))
    if fmt == "<e":
        value = max(min(float(value), 65504.0), -65504.0)
    return struct.pack(fmt, value)


def _name_bytes(name: str) -> bytes:
    group, var = name.split(".")
    return group.encode("ascii") + b"\0" + var.encode("ascii") + b"\0"


@dataclass(frozen=True)
class LogVariable:
    """One loggable variable: its TOC name, type code and how to read it for drone ``i``."""

    name: str
    type_code: int
    read: Callable[["SwarmModel", int], float]

    def toc_payload(self) -> bytes:
        """Bytes after the item id in a TOC item reply: type, then ``group\\0name\\0``."""
        return bytes([self.type_code]) + _name_bytes(self.name)


@dataclass(frozen=True)
class ParamVariable:
    """One parameter: TOC name, type code (with the read-only flag), default and write hook.

    ``on_write(model, i, value)`` applies a written value to the simulated firmware; parameters
    without one are stored and echoed only.
    """

    name: str
    type_code: int
    default: float
    on_write: Callable[["SwarmModel", int, float], None] | None = None

    @property
    def read_only(self) -> bool:
        """True when the firmware rejects writes."""
        return bool(self.type_code & PARAM_RONLY)

    @property
    def fmt(self) -> str:
        """Struct format of the value."""
        return PARAM_TYPES[self.type_code & 0x0F]

    def toc_payload(self) -> bytes:
        """Bytes after the item id in a TOC item reply: metadata, then ``group\\0name\\0``."""
        return bytes([self.type_code]) + _name_bytes(self.name)


def toc_crc(payloads: list[bytes]) -> int:
    """CRC32 over all item encodings: it changes whenever the TOC does, so cflib's cache is safe."""
    return zlib.crc32(b"".join(payloads)) & 0xFFFFFFFF


def _vec(attr: str, axis: int, scale: float = 1.0) -> Callable[["SwarmModel", int], float]:
    return lambda m, i: float(getattr(m, attr)[i, axis]) * scale


def _log_table() -> tuple[LogVariable, ...]:
    f, i16 = LOG_FLOAT, LOG_INT16
    table = [
        LogVariable("stateEstimate.x", f, _vec("est_pos_m", 0)),
        LogVariable("stateEstimate.y", f, _vec("est_pos_m", 1)),
        LogVariable("stateEstimate.z", f, _vec("est_pos_m", 2)),
        LogVariable("stateEstimate.vx", f, _vec("est_vel_mps", 0)),
        LogVariable("stateEstimate.vy", f, _vec("est_vel_mps", 1)),
        LogVariable("stateEstimate.vz", f, _vec("est_vel_mps", 2)),
        LogVariable("stateEstimate.ax", f, _vec("acc_mps2", 0, 1.0 / 9.81)),
        LogVariable("stateEstimate.ay", f, _vec("acc_mps2", 1, 1.0 / 9.81)),
        LogVariable("stateEstimate.az", f, _vec("acc_mps2", 2, 1.0 / 9.81)),
        LogVariable("stateEstimate.roll", f, _vec("att_deg", 0)),
        LogVariable("stateEstimate.pitch", f, _vec("att_deg", 1)),
        LogVariable("stateEstimate.yaw", f, _vec("att_deg", 2)),
        LogVariable("stateEstimate.qx", f, lambda m, i: float(m.quaternion_xyzw()[i, 0])),
        LogVariable("stateEstimate.qy", f, lambda m, i: float(m.quaternion_xyzw()[i, 1])),
        LogVariable("stateEstimate.qz", f, lambda m, i: float(m.quaternion_xyzw()[i, 2])),
        LogVariable("stateEstimate.qw", f, lambda m, i: float(m.quaternion_xyzw()[i, 3])),
        LogVariable("stateEstimateZ.x", i16, _vec("est_pos_m", 0, 1000.0)),
        LogVariable("stateEstimateZ.y", i16, _vec("est_pos_m", 1, 1000.0)),
        LogVariable("stateEstimateZ.z", i16, _vec("est_pos_m", 2, 1000.0)),
        LogVariable("stateEstimateZ.vx", i16, _vec("est_vel_mps", 0, 1000.0)),
        LogVariable("stateEstimateZ.vy", i16, _vec("est_vel_mps", 1, 1000.0)),
        LogVariable("stateEstimateZ.vz", i16, _vec("est_vel_mps", 2, 1000.0)),
        LogVariable("kalman.varPX", f, _vec("est_var_m2", 0)),
        LogVariable("kalman.varPY", f, _vec("est_var_m2", 1)),
        LogVariable("kalman.varPZ", f, _vec("est_var_m2", 2)),
        LogVariable("stabilizer.roll", f, _vec("att_deg", 0)),
        LogVariable("stabilizer.pitch", f, _vec("att_deg", 1)),
        LogVariable("stabilizer.yaw", f, _vec("att_deg", 2)),
        LogVariable("stabilizer.thrust", f, lambda m, i: float(m.thrust_cmd_pwm[i])),
        LogVariable("ctrltarget.x", f, _vec("target_pos_m", 0)),
        LogVariable("ctrltarget.y", f, _vec("target_pos_m", 1)),
        LogVariable("ctrltarget.z", f, _vec("target_pos_m", 2)),
        LogVariable("ctrltarget.vx", f, _vec("target_vel_mps", 0)),
        LogVariable("ctrltarget.vy", f, _vec("target_vel_mps", 1)),
        LogVariable("ctrltarget.vz", f, _vec("target_vel_mps", 2)),
        LogVariable("ctrltarget.yaw", f, lambda m, i: float(m.yaw_desired_deg[i])),
        LogVariable("controller.cmd_thrust", f, lambda m, i: float(m.thrust_cmd_pwm[i])),
        LogVariable("locSrv.x", f, _vec("extpos_m", 0)),
        LogVariable("locSrv.y", f, _vec("extpos_m", 1)),
        LogVariable("locSrv.z", f, _vec("extpos_m", 2)),
        LogVariable("pm.vbat", f, lambda m, i: float(m.vbat_v[i])),
        LogVariable("pm.vbatMV", LOG_UINT16, lambda m, i: float(m.vbat_v[i]) * 1000.0),
        LogVariable("pm.batteryLevel", LOG_UINT8, lambda m, i: float(m.battery_level_pct(i))),
        LogVariable("pm.state", LOG_INT8, lambda m, i: float(m.power_state(i))),
        LogVariable("supervisor.info", LOG_UINT16, lambda m, i: float(m.supervisor_bits(i))),
        LogVariable("sys.canfly", LOG_UINT8, lambda m, i: float(m.can_fly(i))),
        LogVariable("sys.isFlying", LOG_UINT8, lambda m, i: float(m.flying[i])),
        LogVariable("sys.isTumbled", LOG_UINT8, lambda m, i: float(m.tumbled[i])),
    ]
    table += [LogVariable(f"motor.m{k}", LOG_UINT32, lambda m, i: float(m.thrust_cmd_pwm[i]))
              for k in range(1, 5)]
    return tuple(table)


def _set_gain(attr: str, axis: int | None = None) -> Callable[["SwarmModel", int, float], None]:
    def write(model: "SwarmModel", i: int, value: float) -> None:
        target = getattr(model.gains, attr)
        if axis is None:
            target[i] = value
        else:
            target[i, axis] = value
    return write


def _param_table() -> tuple[ParamVariable, ...]:
    u8, f = PARAM_UINT8, PARAM_FLOAT
    return (
        ParamVariable("commander.enHighLevel", u8, 1),
        ParamVariable("stabilizer.estimator", u8, 2),
        ParamVariable("stabilizer.controller", u8, 1),
        ParamVariable("stabilizer.stop", u8, 0, lambda m, i, v: m.set_stabilizer_stop(i, bool(v))),
        ParamVariable("kalman.resetEstimation", u8, 0,
                      lambda m, i, v: m.reset_estimator(i) if v else None),
        ParamVariable("locSrv.extPosStdDev", f, 0.01),
        ParamVariable("locSrv.extQuatStdDev", f, 4.5e-3),
        ParamVariable("posCtlPid.xKp", f, 2.0, _set_gain("pos_kp", 0)),
        ParamVariable("posCtlPid.yKp", f, 2.0, _set_gain("pos_kp", 1)),
        ParamVariable("posCtlPid.zKp", f, 2.0, _set_gain("pos_kp", 2)),
        ParamVariable("posCtlPid.zKi", f, 0.5, _set_gain("pos_ki", 2)),
        ParamVariable("posCtlPid.thrustBase", PARAM_UINT16, 36000, _set_gain("thrust_base_pwm")),
        ParamVariable("posCtlPid.thrustMin", PARAM_UINT16, 20000, _set_gain("thrust_min_pwm")),
        ParamVariable("posCtlPid.xVelMax", f, 1.0, _set_gain("vel_max_mps", 0)),
        ParamVariable("posCtlPid.yVelMax", f, 1.0, _set_gain("vel_max_mps", 1)),
        ParamVariable("posCtlPid.zVelMax", f, 1.0, _set_gain("vel_max_mps", 2)),
        ParamVariable("velCtlPid.vxKp", f, 25.0, _set_gain("vel_kp", 0)),
        ParamVariable("velCtlPid.vxKi", f, 1.0, _set_gain("vel_ki", 0)),
        ParamVariable("velCtlPid.vyKp", f, 25.0, _set_gain("vel_kp", 1)),
        ParamVariable("velCtlPid.vyKi", f, 1.0, _set_gain("vel_ki", 1)),
        ParamVariable("velCtlPid.vzKp", f, 25.0, _set_gain("vel_kp", 2)),
        ParamVariable("velCtlPid.vzKi", f, 15.0, _set_gain("vel_ki", 2)),
        ParamVariable("pid_attitude.roll_kp", f, 6.0, _set_gain("att_kp", 0)),
        ParamVariable("pid_attitude.pitch_kp", f, 6.0, _set_gain("att_kp", 1)),
        ParamVariable("pid_attitude.yaw_kp", f, 6.0, _set_gain("att_kp", 2)),
        ParamVariable("pm.lowVoltage", f, 3.2),
        ParamVariable("pm.criticalLowVoltage", f, 3.0),
        ParamVariable("supervisor.tmblChckEn", u8, 1),
        ParamVariable("firmware.revision0", PARAM_UINT32 | PARAM_RONLY, 0x53574D54),
        ParamVariable("firmware.revision1", PARAM_UINT16 | PARAM_RONLY, 0),
        ParamVariable("firmware.modified", u8 | PARAM_RONLY, 0),
    )


#: The log TOC every simulated drone serves, in id order.
LOG_TOC: tuple[LogVariable, ...] = _log_table()
#: The parameter TOC every simulated drone serves, in id order.
PARAM_TOC: tuple[ParamVariable, ...] = _param_table()
LOG_TOC_CRC = toc_crc([v.toc_payload() for v in LOG_TOC])
PARAM_TOC_CRC = toc_crc([p.toc_payload() for p in PARAM_TOC])
PARAM_INDEX: dict[str, int] = {p.name: k for k, p in enumerate(PARAM_TOC)}
