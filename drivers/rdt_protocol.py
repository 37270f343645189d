"""The raw data transfer (RDT) UDP protocol of ATI Net F/T boxes, spoken by many F/T bridges.

Requests: 8 bytes big-endian (uint16 header 0x1234, uint16 command, uint32 sample count, 0 =
endless) to port 49152. Records: 36 bytes big-endian (uint32 rdt_sequence, uint32 ft_sequence,
uint32 status, six int32 counts Fx Fy Fz Tx Ty Tz).
"""
from __future__ import annotations

import struct

DEFAULT_PORT = 49152
HEADER = 0x1234
CMD_STOP = 0x0000
CMD_START_REALTIME = 0x0002
CMD_SET_SOFTWARE_BIAS = 0x0042
COMMANDS = frozenset({CMD_STOP, CMD_START_REALTIME, CMD_SET_SOFTWARE_BIAS})
SEQUENCE_MODULUS = 1 << 32
INT32_MAX = (1 << 31) - 1

REQUEST = struct.Struct(">HHI")
RECORD = struct.Struct(">III6i")


def encode_request(command: int, sample_count: int = 0) -> bytes:
    return REQUEST.pack(HEADER, command, sample_count)


def decode_request(data: bytes) -> tuple[int, int]:
    """(command, sample count); ValueError if the bytes are not a request."""
    if len(data) != REQUEST.size:
        raise ValueError(f"RDT request must be {REQUEST.size} bytes, got {len(data)}")
    header, command, count = REQUEST.unpack(data)
    if header != HEADER:
        raise ValueError(f"RDT request header must be 0x{HEADER:04x}, got 0x{header:04x}")
    return command, count


def encode_record(rdt_sequence: int, ft_sequence: int, status: int, counts6) -> bytes:
    return RECORD.pack(rdt_sequence % SEQUENCE_MODULUS, ft_sequence % SEQUENCE_MODULUS,
                       status, *(int(c) for c in counts6))


def decode_record(data: bytes) -> tuple[int, int, int, tuple[int, ...]]:
    """(rdt_sequence, ft_sequence, status, six counts) of a 36-byte record."""
    rdt, ft, status, *counts = RECORD.unpack(data)
    return rdt, ft, status, tuple(counts)
