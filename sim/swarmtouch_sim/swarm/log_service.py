"""The log port of one simulated drone: TOC, log blocks, and their periodic data packets.

Blocks follow the firmware's rules: at most 16 blocks and 128 variables, at most 26 bytes of
values per packet, period in units of 10 ms. Each data packet carries the block id, a 24-bit
millisecond timestamp (simulated time since boot) and the values in their fetch types.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from swarmtouch_sim.swarm import crtp
from swarmtouch_sim.swarm.toc import LOG_TOC, LOG_TOC_CRC, LOG_TYPES, LogVariable, pack_value
from swarmtouch_sim.swarm.toc_service import toc_reply

if TYPE_CHECKING:
    from swarmtouch_sim.swarm.model import SwarmModel

CHAN_TOC, CHAN_SETTINGS, CHAN_DATA = 0, 1, 2
CMD_CREATE, CMD_APPEND, CMD_DELETE, CMD_START, CMD_STOP, CMD_RESET = 0, 1, 2, 3, 4, 5
CMD_CREATE_V2, CMD_APPEND_V2 = 6, 7
MAX_BLOCKS, MAX_VARIABLES, MAX_VALUE_BYTES = 16, 128, 26
_MEMORY_VARIABLE_ID = 0xFFFF


@dataclass
class LogBlock:
    """One configured log block."""

    block_id: int
    variables: list[tuple[LogVariable, str]] = field(default_factory=list)
    period_ms: int = 0
    started: bool = False
    next_due_ms: float = 0.0

    def value_bytes(self) -> int:
        """Size of one sample of this block."""
        return sum(struct.calcsize(fmt) for _, fmt in self.variables)


class LogService:
    """Log TOC, block table and data sampling of one drone."""

    def __init__(self, index: int) -> None:
        self.index = index
        self.blocks: dict[int, LogBlock] = {}
        self.data_packets_sent = 0

    def handle(self, channel: int, data: bytes, now_ms: float) -> bytes | None:
        """Answer a log-port packet; returns the reply payload or None."""
        if channel == CHAN_TOC:
            return toc_reply(LOG_TOC, LOG_TOC_CRC, data)
        if channel != CHAN_SETTINGS:
            return None
        cmd = data[0]
        if cmd == CMD_RESET:
            self.blocks.clear()
            return bytes([cmd, 0, 0])
        block_id = data[1]
        if cmd in (CMD_CREATE, CMD_CREATE_V2, CMD_APPEND, CMD_APPEND_V2):
            return bytes([cmd, block_id, self._configure(cmd, block_id, data[2:])])
        block = self.blocks.get(block_id)
        if cmd == CMD_DELETE:
            status = 0 if self.blocks.pop(block_id, None) is not None else crtp.ENOENT
            return bytes([cmd, block_id, status])
        if cmd == CMD_START:
            if block is None:
                return bytes([cmd, block_id, crtp.ENOENT])
            period_10ms = data[2] if len(data) > 2 else 0
            if period_10ms == 0:
                return bytes([cmd, block_id, crtp.EINVAL])
            block.period_ms = period_10ms * 10
            block.started = True
            block.next_due_ms = now_ms + block.period_ms
            return bytes([cmd, block_id, 0])
        if cmd == CMD_STOP:
            if block is None:
                return bytes([cmd, block_id, crtp.ENOENT])
            block.started = False
            return bytes([cmd, block_id, 0])
        return bytes([cmd, block_id, crtp.ENOEXEC])

    def _configure(self, cmd: int, block_id: int, spec: bytes) -> int:
        v2 = cmd in (CMD_CREATE_V2, CMD_APPEND_V2)
        creating = cmd in (CMD_CREATE, CMD_CREATE_V2)
        if creating and block_id in self.blocks:
            return crtp.EEXIST
        if creating and len(self.blocks) >= MAX_BLOCKS:
            return crtp.ENOMEM
        if not creating and block_id not in self.blocks:
            return crtp.ENOENT
        step = 3 if v2 else 2
        new_vars: list[tuple[LogVariable, str]] = []
        for pos in range(0, len(spec) - step + 1, step):
            type_byte = spec[pos]
            ident = struct.unpack_from("<H", spec, pos + 1)[0] if v2 else spec[pos + 1]
            fetch_fmt = LOG_TYPES.get(type_byte & 0x0F)
            if ident == _MEMORY_VARIABLE_ID or ident >= len(LOG_TOC) or fetch_fmt is None:
                return crtp.ENOENT
            new_vars.append((LOG_TOC[ident], fetch_fmt))
        block = self.blocks.get(block_id) or LogBlock(block_id)
        total_vars = sum(len(b.variables) for b in self.blocks.values()) + len(new_vars)
        if total_vars > MAX_VARIABLES:
            return crtp.ENOMEM
        if block.value_bytes() + sum(struct.calcsize(f) for _, f in new_vars) > MAX_VALUE_BYTES:
            return crtp.E2BIG
        block.variables.extend(new_vars)
        self.blocks[block_id] = block
        return 0

    def next_due_ms(self) -> float:
        """When the earliest started block falls due next (``inf`` with none started).

        Lets the simulator skip drones with nothing due without asking each one every tick.
        """
        return min((b.next_due_ms for b in self.blocks.values() if b.started), default=float("inf"))

    def due_packets(self, model: "SwarmModel", now_ms: float) -> list[bytes]:
        """Sample every started block whose period has elapsed; returns encoded datagrams."""
        out = []
        stamp = int(now_ms) & 0xFFFFFF
        for block in self.blocks.values():
            if not block.started or now_ms + 1e-6 < block.next_due_ms:
                continue
            values = b"".join(pack_value(fmt, var.read(model, self.index))
                              for var, fmt in block.variables)
            payload = bytes([block.block_id]) + stamp.to_bytes(3, "little") + values
            out.append(crtp.encode(crtp.PORT_LOG, CHAN_DATA, payload))
            block.next_due_ms += block.period_ms
            if block.next_due_ms <= now_ms:
                block.next_due_ms = now_ms + block.period_ms
        self.data_packets_sent += len(out)
        return out
