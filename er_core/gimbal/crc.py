"""The two CRCs of the GBL1 frame (the RoboMaster referee-system pair).

* :func:`crc8_dji`: poly 0x31 reflected (0x8C), init 0xFF, no final xor; check value over
  ASCII ``123456789`` is 0x0B. It guards the 4 header bytes (SOF, len, seq).
* :func:`crc16_mcrf4xx`: CRC-16/MCRF4XX, poly 0x1021 reflected (0x8408), init 0xFFFF, no
  final xor; check value 0x6F91 (what MAVLink calls X.25). It guards SOF .. end of payload.

Both are table-driven over reflected registers, so one table lookup per byte.
"""

from __future__ import annotations


def _table(poly_reflected: int, bits: int) -> tuple[int, ...]:
    out = []
    for byte in range(256):
        reg = byte
        for _ in range(8):
            reg = (reg >> 1) ^ poly_reflected if reg & 1 else reg >> 1
        out.append(reg & ((1 << bits) - 1))
    return tuple(out)


CRC8_TABLE = _table(0x8C, 8)  # starts 0x00, 0x5e, 0xbc, 0xe2 (the DJI table)
CRC16_TABLE = _table(0x8408, 16)  # starts 0x0000, 0x1189, 0x2312, 0x329b


def crc8_dji(data: bytes | bytearray | memoryview, init: int = 0xFF) -> int:
    """DJI CRC8 of ``data`` (init 0xFF, no final xor)."""
    crc = init
    table = CRC8_TABLE
    for b in data:
        crc = table[crc ^ b]
    return crc


def crc16_mcrf4xx(data: bytes | bytearray | memoryview, init: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX of ``data`` (init 0xFFFF, no final xor)."""
    crc = init
    table = CRC16_TABLE
    for b in data:
        crc = (crc >> 8) ^ table[(crc ^ b) & 0xFF]
    return crc
