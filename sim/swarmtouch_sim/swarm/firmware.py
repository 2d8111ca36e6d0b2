"""The CRTP side of one simulated Crazyflie: decode a packet, act on the model, answer.

:meth:`DroneFirmware.handle` takes one datagram and returns the datagrams to send back; a
strategy table maps ports to handlers. Unknown packets are counted and ignored, malformed ones
(too short, bad values) are counted and ignored: nothing a client sends can crash the drone.
"""

from __future__ import annotations

import logging
import math
import struct
from collections import Counter
from typing import TYPE_CHECKING, Callable

import numpy as np
from cflib.utils.encoding import decompress_quaternion  # the one the firmware mirrors (quatcompress.h)

from swarmtouch_sim.swarm import crtp
from swarmtouch_sim.swarm.commander import (MODE_ABS, MODE_DISABLE, MODE_VELOCITY, NULL_SETPOINT,
                                            Setpoint)
from swarmtouch_sim.swarm.log_service import LogService
from swarmtouch_sim.swarm.param_service import ParamService

if TYPE_CHECKING:
    from swarmtouch_sim.swarm.model import SwarmModel

logger = logging.getLogger(__name__)

#: Protocol version the simulated firmware reports (supervisor port, v2 TOCs, go_to 2).
PROTOCOL_VERSION = 12
FIRMWARE_NAME = b"swarmtouch-sim"
LINK_SOURCE = b"Bitcraze Crazyflie"

_D, _A, _V = MODE_DISABLE, MODE_ABS, MODE_VELOCITY


def _velocity_world(data: bytes, legacy: bool) -> Setpoint:
    vx, vy, vz, yawrate = crtp.unpack("<ffff", data[1:])
    return Setpoint(modes=(_V, _V, _V, _D, _D, _V), vel_mps=(vx, vy, vz),
                    rate_dps=(0.0, 0.0, -yawrate if legacy else yawrate))


def _zdistance(data: bytes, legacy: bool) -> Setpoint:
    roll, pitch, yawrate, z = crtp.unpack("<ffff", data[1:])
    return Setpoint(modes=(_D, _D, _A, _A, _A, _V), pos_m=(0.0, 0.0, z),
                    attitude_deg=(roll, pitch, 0.0),
                    rate_dps=(0.0, 0.0, -yawrate if legacy else yawrate))


def _hover(data: bytes, legacy: bool) -> Setpoint:
    vx, vy, yawrate, z = crtp.unpack("<ffff", data[1:])
    return Setpoint(modes=(_V, _V, _A, _D, _D, _V), pos_m=(0.0, 0.0, z), vel_mps=(vx, vy, 0.0),
                    rate_dps=(0.0, 0.0, -yawrate if legacy else yawrate), velocity_body=True)


def _full_state(data: bytes, _legacy: bool) -> Setpoint:
    values = crtp.unpack("<hhhhhhhhhIhhh", data[1:])
    mm = [v / 1000.0 for v in values[:9]]
    yaw = crtp.yaw_deg_from_quaternion(*decompress_quaternion(values[9]))
    rates = tuple(math.degrees(v / 1000.0) for v in values[10:13])
    return Setpoint(modes=(_A, _A, _A, _D, _D, _A), pos_m=tuple(mm[0:3]), vel_mps=tuple(mm[3:6]),
                    acc_mps2=tuple(mm[6:9]), attitude_deg=(0.0, 0.0, yaw), rate_dps=rates)


def _position(data: bytes, _legacy: bool) -> Setpoint:
    x, y, z, yaw = crtp.unpack("<ffff", data[1:])
    return Setpoint(modes=(_A, _A, _A, _D, _D, _A), pos_m=(x, y, z), attitude_deg=(0.0, 0.0, yaw))


def _manual(data: bytes, _legacy: bool) -> Setpoint:
    roll, pitch, yawrate, thrust, rate = crtp.unpack("<fffHB", data[1:])
    rp_mode = _V if rate else _A
    return Setpoint(modes=(_D, _D, _D, rp_mode, rp_mode, _V), attitude_deg=(roll, pitch, 0.0),
                    rate_dps=(roll, pitch, yawrate) if rate else (0.0, 0.0, yawrate),
                    thrust_pwm=float(thrust))


#: Generic commander setpoint types (``crtp_commander_generic.c``) and their decoders.
SETPOINT_DECODERS: dict[int, Callable[[bytes, bool], Setpoint]] = {
    0: lambda data, legacy: NULL_SETPOINT,
    1: lambda data, legacy: _velocity_world(data, True),
    2: lambda data, legacy: _zdistance(data, True),
    5: lambda data, legacy: _hover(data, True),
    6: _full_state, 7: _position, 8: _velocity_world, 9: _zdistance, 10: _hover, 11: _manual,
}


#: Counter label of every 4-bit port number (built once: looked up per received packet).
_PORT_LABELS = tuple(crtp.PORT_NAMES.get(port, f"port{port}") for port in range(16))


class DroneFirmware:
    """Protocol state of one drone (log blocks, parameters, counters) on top of the model."""

    def __init__(self, index: int, model: "SwarmModel") -> None:
        self.index = index
        self.model = model
        self.log = LogService(index)
        self.params = ParamService(index, model)
        self.rx_by_port: Counter[str] = Counter()
        self.setpoints_received = 0
        self.extpos_received = 0
        self.high_level_commands = 0
        self.unknown_packets = 0
        self.malformed_packets = 0
        self.replies_sent = 0
        self._rpyt_thrust_locked = True
        self._handlers: dict[int, Callable[[crtp.Packet], list[bytes]]] = {
            crtp.PORT_CONSOLE: lambda pk: [],
            crtp.PORT_PARAM: self._param,
            crtp.PORT_COMMANDER: self._rpyt,
            crtp.PORT_MEM: self._mem,
            crtp.PORT_LOG: self._log,
            crtp.PORT_LOCALIZATION: self._localization,
            crtp.PORT_GENERIC_SETPOINT: self._generic_setpoint,
            crtp.PORT_HIGH_LEVEL: self._high_level,
            crtp.PORT_SUPERVISOR: self._supervisor,
            crtp.PORT_PLATFORM: self._platform,
            crtp.PORT_LINK: self._link,
        }

    @property
    def now_ms(self) -> float:
        """Simulated time since boot in milliseconds."""
        return self.model.t_s * 1000.0

    def handle(self, raw: bytes) -> list[bytes]:
        """Process one received datagram; returns the datagrams to answer with."""
        try:
            pk = crtp.Packet.decode(raw)
        except ValueError:
            self.malformed_packets += 1
            return []
        self.rx_by_port[_PORT_LABELS[pk.port]] += 1
        handler = self._handlers.get(pk.port)
        if handler is None:
            self.unknown_packets += 1
            return []
        try:
            replies = handler(pk)
        except (struct.error, IndexError, ValueError, UnicodeDecodeError) as exc:
            logger.debug("drone %d: malformed packet on port %d: %s", self.index, pk.port, exc)
            self.malformed_packets += 1
            return []
        self.replies_sent += len(replies)
        return replies

    def _unknown(self) -> list[bytes]:
        self.unknown_packets += 1
        return []

    def _reply(self, pk: crtp.Packet, payload: bytes | None) -> list[bytes]:
        if payload is None:
            return self._unknown()
        return [crtp.encode(pk.port, pk.channel, payload)]

    # ------------------------------------------------------------------------- services
    def _link(self, pk: crtp.Packet) -> list[bytes]:
        if pk.channel == 0:
            return [crtp.encode(crtp.PORT_LINK, 0, pk.data)]
        if pk.channel == 1:
            return [crtp.encode(crtp.PORT_LINK, 1, LINK_SOURCE)]
        if pk.channel == 3:
            # The null packet (0xFF): cflib's UDP scan probes with it and wants any answer.
            return [b"\xff"]
        return []

    def _platform(self, pk: crtp.Packet) -> list[bytes]:
        if pk.channel == 1:
            cmd = pk.data[0]
            if cmd == 0:
                return [crtp.encode(crtp.PORT_PLATFORM, 1, bytes([0, PROTOCOL_VERSION]))]
            if cmd == 1:
                return [crtp.encode(crtp.PORT_PLATFORM, 1, b"\x01" + FIRMWARE_NAME)]
            if cmd == 2:
                return [crtp.encode(crtp.PORT_PLATFORM, 1, b"\x02" + b"CF21SIM")]
            return self._unknown()
        if pk.channel == 0:
            cmd = pk.data[0]
            if cmd == 1:
                self.model.arm(self.index, bool(pk.data[1]))
            elif cmd == 2:
                self.model.recover(self.index)
            return []
        return self._unknown()

    def _mem(self, pk: crtp.Packet) -> list[bytes]:
        if pk.channel == 0 and pk.data[0] == 1:
            return [crtp.encode(crtp.PORT_MEM, 0, bytes([1, 0]))]
        return self._unknown()

    def _log(self, pk: crtp.Packet) -> list[bytes]:
        return self._reply(pk, self.log.handle(pk.channel, pk.data, self.now_ms))

    def _param(self, pk: crtp.Packet) -> list[bytes]:
        return self._reply(pk, self.params.handle(pk.channel, pk.data))

    def _rpyt(self, pk: crtp.Packet) -> list[bytes]:
        roll, pitch, yawrate, thrust = crtp.unpack("<fffH", pk.data)
        # The firmware ignores thrust until it has seen a zero-thrust setpoint (safety lock).
        if thrust == 0:
            self._rpyt_thrust_locked = False
        elif self._rpyt_thrust_locked:
            thrust = 0
        sp = Setpoint(modes=(_D, _D, _D, _A, _A, _V), attitude_deg=(roll, pitch, 0.0),
                      rate_dps=(0.0, 0.0, yawrate), thrust_pwm=float(thrust))
        self.setpoints_received += 1
        self.model.apply_setpoint(self.index, NULL_SETPOINT if thrust == 0 else sp)
        return []

    def _generic_setpoint(self, pk: crtp.Packet) -> list[bytes]:
        if pk.channel == 1:
            meta, remain_ms = crtp.unpack("<BI", pk.data)
            if meta != 0:
                return self._unknown()
            self.model.notify_setpoint_stop(self.index, remain_ms / 1000.0)
            return []
        decoder = SETPOINT_DECODERS.get(pk.data[0])
        if decoder is None:
            return self._unknown()
        sp = decoder(pk.data, False)
        # One sum instead of twelve isfinite calls: every decoder yields float32 or 16-bit values,
        # whose sum cannot overflow a double, so it is finite exactly when all of them are.
        if not math.isfinite(sum(sp.pos_m + sp.vel_mps + sp.attitude_deg + sp.rate_dps)):
            raise ValueError("non-finite setpoint")
        self.setpoints_received += 1
        self.model.apply_setpoint(self.index, sp)
        return []

    def _high_level(self, pk: crtp.Packet) -> list[bytes]:
        data, m, i = pk.data, self.model, self.index
        cmd = data[0]
        ret = 0
        if cmd == 0:
            m.planner.group_mask[i] = data[1]
        elif cmd in (1, 2, 7, 8):
            if cmd in (7, 8):
                mask, height, yaw, use_current, duration = crtp.unpack("<Bff?f", data[1:])
            else:
                mask, height, duration = crtp.unpack("<Bff", data[1:])
                yaw, use_current = 0.0, False
            if m.planner.in_group(i, mask):
                if not (math.isfinite(height) and math.isfinite(duration) and duration > 0):
                    raise ValueError("bad takeoff/land arguments")
                yaw_arg = None if use_current else yaw
                takeoff = cmd in (1, 7)
                ret = (m.hl_takeoff if takeoff else m.hl_land)(i, height, yaw_arg, duration)
        elif cmd == 3:
            if m.planner.in_group(i, data[1]):
                m.hl_stop(i)
        elif cmd in (4, 12):
            if cmd == 12:
                mask, relative, linear, x, y, z, yaw, duration = crtp.unpack("<BBBfffff", data[1:])
            else:
                mask, relative, x, y, z, yaw, duration = crtp.unpack("<BBfffff", data[1:])
                linear = 0
            if m.planner.in_group(i, mask):
                if not all(math.isfinite(v) for v in (x, y, z, yaw, duration)) or duration <= 0:
                    raise ValueError("bad go_to arguments")
                ret = m.hl_go_to(i, np.array([x, y, z]), yaw, duration,
                                 relative=bool(relative), linear=bool(linear))
        else:
            # Uploaded trajectories, spirals: not simulated; the firmware's "not executable".
            ret = crtp.ENOEXEC
            self.unknown_packets += 1
        self.high_level_commands += 1
        return [crtp.encode(crtp.PORT_HIGH_LEVEL, pk.channel, (bytes(data[:3]) + b"\0\0\0")[:3] + bytes([ret]))]

    def _localization(self, pk: crtp.Packet) -> list[bytes]:
        m, i = self.model, self.index
        if pk.channel == 0:
            pos = crtp.unpack("<fff", pk.data)
            if not all(math.isfinite(v) for v in pos):
                raise ValueError("non-finite extpos")
            self.extpos_received += 1
            m.extpos(i, np.array(pos))
            return []
        kind = pk.data[0]
        if kind == 8:
            values = crtp.unpack("<fffffff", pk.data[1:])
            if not all(math.isfinite(v) for v in values):
                raise ValueError("non-finite extpose")
            self.extpos_received += 1
            m.extpos(i, np.array(values[:3]), np.array(values[3:]))
        elif kind == 3:
            m.emergency_stop(i)
        elif kind == 4:
            m.feed_emergency_watchdog(i)
        else:
            return self._unknown()
        return []

    def _supervisor(self, pk: crtp.Packet) -> list[bytes]:
        m, i = self.model, self.index
        cmd = pk.data[0]
        if pk.channel == 0 and cmd == 0x0C:
            return [crtp.encode(crtp.PORT_SUPERVISOR, 0,
                                bytes([0x8C]) + struct.pack("<H", m.supervisor_bits(i)))]
        if pk.channel == 1:
            if cmd == 0x01:
                ok = m.arm(i, bool(pk.data[1]))
                return [crtp.encode(crtp.PORT_SUPERVISOR, 1, bytes([0x81, ok, bool(m.armed[i])]))]
            if cmd == 0x02:
                ok = m.recover(i)
                return [crtp.encode(crtp.PORT_SUPERVISOR, 1, bytes([0x82, ok, ok]))]
            if cmd == 0x03:
                m.emergency_stop(i)
                return []
            if cmd == 0x04:
                m.feed_emergency_watchdog(i)
                return []
        return self._unknown()

    def due_log_packets(self) -> list[bytes]:
        """Log data datagrams due now (call at control-tick boundaries)."""
        return self.log.due_packets(self.model, self.now_ms)
