"""The parameter port of one simulated drone: TOC, reads, writes (echoed) and misc commands."""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

from swarmtouch_sim.swarm import crtp
from swarmtouch_sim.swarm.toc import (PARAM_INDEX, PARAM_TOC, PARAM_TOC_CRC, PARAM_TYPES,
                                      ParamVariable, pack_value)
from swarmtouch_sim.swarm.toc_service import toc_reply

if TYPE_CHECKING:
    from swarmtouch_sim.swarm.model import SwarmModel

CHAN_TOC, CHAN_READ, CHAN_WRITE, CHAN_MISC = 0, 1, 2, 3
MISC_SET_BY_NAME, MISC_GET_EXTENDED_TYPE, MISC_GET_DEFAULT = 0, 2, 6
MISC_PERSISTENT_STORE, MISC_PERSISTENT_GET_STATE, MISC_PERSISTENT_CLEAR = 3, 4, 5
MISC_GET_EXTENDED_TYPE_V2, MISC_GET_DEFAULT_V2 = 7, 8


class ParamService:
    """Parameter values of one drone, and the firmware's answers about them."""

    def __init__(self, index: int, model: "SwarmModel") -> None:
        self.index = index
        self.model = model
        self.values: list[float] = [p.default for p in PARAM_TOC]
        self.writes = 0

    def value(self, name: str) -> float:
        """Current value of a parameter by ``group.name``."""
        return self.values[PARAM_INDEX[name]]

    def _write(self, ident: int, value: float) -> None:
        param: ParamVariable = PARAM_TOC[ident]
        self.values[ident] = value
        self.writes += 1
        if param.on_write is not None:
            param.on_write(self.model, self.index, value)

    def handle(self, channel: int, data: bytes) -> bytes | None:
        """Answer a parameter-port packet; returns the reply payload or None."""
        if channel == CHAN_TOC:
            return toc_reply(PARAM_TOC, PARAM_TOC_CRC, data)
        if channel == CHAN_MISC:
            return self._misc(data)
        (ident,) = struct.unpack_from("<H", data)
        if ident >= len(PARAM_TOC):
            return bytes(data[:2]) + bytes([crtp.ENOENT]) if channel == CHAN_READ else None
        param = PARAM_TOC[ident]
        if channel == CHAN_READ:
            return bytes(data[:2]) + b"\0" + pack_value(param.fmt, self.values[ident])
        if channel == CHAN_WRITE:
            if param.read_only:
                return None
            (value,) = struct.unpack_from(param.fmt, data, 2)
            self._write(ident, value)
            return bytes(data[:2]) + pack_value(param.fmt, self.values[ident])
        return None

    def _misc(self, data: bytes) -> bytes | None:
        cmd = data[0]
        if cmd == MISC_SET_BY_NAME:
            group_end = data.index(b"\0", 1)
            name_end = data.index(b"\0", group_end + 1)
            name = f"{data[1:group_end].decode('ascii')}.{data[group_end + 1:name_end].decode('ascii')}"
            ident = PARAM_INDEX.get(name)
            head = bytes(data[:name_end + 1])
            if ident is None:
                return head + bytes([crtp.ENOENT])
            param = PARAM_TOC[ident]
            type_code = data[name_end + 1]
            if param.read_only or (type_code & 0x0F) != (param.type_code & 0x0F):
                return head + bytes([crtp.EINVAL])
            (value,) = struct.unpack_from(PARAM_TYPES[type_code & 0x0F], data, name_end + 2)
            self._write(ident, value)
            return head + b"\0"
        (ident,) = struct.unpack_from("<H", data, 1)
        head = bytes(data[:3])
        if ident >= len(PARAM_TOC):
            return head + bytes([crtp.ENOENT])
        param = PARAM_TOC[ident]
        if cmd == MISC_GET_DEFAULT_V2:
            return head + b"\0" + pack_value(param.fmt, param.default)
        if cmd == MISC_GET_DEFAULT:
            return head + pack_value(param.fmt, param.default)
        if cmd == MISC_GET_EXTENDED_TYPE_V2:
            return head + b"\0\0"
        if cmd == MISC_GET_EXTENDED_TYPE:
            return head + b"\0"
        if cmd in (MISC_PERSISTENT_STORE, MISC_PERSISTENT_GET_STATE, MISC_PERSISTENT_CLEAR):
            return head + bytes([crtp.ENOENT])
        return None
