"""CRC-16/XMODEM, the checksum of every UMCI frame and image object.

Polynomial 0x1021, initial value 0, no reflection, no final xor, sent high byte
first; check("123456789") = 0x31C3 and the residue over data plus its CRC is 0.
The standard library's ``binascii.crc_hqx`` is exactly this CRC (in C), so there is
no table of our own to get wrong.
"""

from __future__ import annotations

import binascii

CRC_SIZE = 2


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/XMODEM of ``data``."""
    return binascii.crc_hqx(data, 0)


def crc16_bytes(data: bytes | bytearray | memoryview) -> bytes:
    """CRC-16/XMODEM of ``data`` as the two bytes sent after it (high byte first)."""
    return binascii.crc_hqx(data, 0).to_bytes(CRC_SIZE, "big")


def crc16_ok(data_and_crc: bytes | bytearray | memoryview) -> bool:
    """True when the last two bytes are the CRC of the rest (residue zero)."""
    return len(data_and_crc) >= CRC_SIZE and binascii.crc_hqx(data_and_crc, 0) == 0
