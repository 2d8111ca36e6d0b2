"""TOC download (info and items, v1 and v2), shared by the log and parameter ports."""

from __future__ import annotations

import struct
from typing import Protocol, Sequence

CMD_TOC_ELEMENT_V1, CMD_TOC_INFO_V1, CMD_TOC_ITEM_V2, CMD_TOC_INFO_V2 = 0, 1, 2, 3
LOG_MAX_PACKET, LOG_MAX_OPS = 16, 128


class TocItem(Protocol):
    """Anything with a TOC encoding."""

    def toc_payload(self) -> bytes: ...


def toc_reply(items: Sequence[TocItem], crc: int, data: bytes) -> bytes | None:
    """Answer a TOC request on channel 0, or None when the request is not understood.

    Parameters
    ----------
    items
        The TOC, in id order.
    crc
        The TOC's CRC32 (cflib caches TOCs by it).
    data
        The request payload: command byte, then the item id for item requests.
    """
    cmd = data[0]
    count = len(items)
    if cmd == CMD_TOC_INFO_V2:
        return struct.pack("<BHIBB", cmd, count, crc, LOG_MAX_PACKET, LOG_MAX_OPS)
    if cmd == CMD_TOC_INFO_V1:
        return struct.pack("<BBIBB", cmd, min(count, 255), crc, LOG_MAX_PACKET, LOG_MAX_OPS)
    if cmd == CMD_TOC_ITEM_V2:
        (ident,) = struct.unpack_from("<H", data, 1)
        if ident >= count:
            return None
        return struct.pack("<BH", cmd, ident) + items[ident].toc_payload()
    if cmd == CMD_TOC_ELEMENT_V1:
        ident = data[1]
        if ident >= count:
            return None
        return bytes([cmd, ident]) + items[ident].toc_payload()
    return None
