"""Dynamixel wire formats: Protocol 1.0 checksum, Protocol 2.0 CRC-16 and byte stuffing, packets.

The host side talks through ``dynamixel-sdk``; these functions serve the emulator (which must parse
what the SDK sends and answer as servos do) and the tests (the e-manual's example packets).

Protocol 1.0: ``FF FF ID LEN INST params CHK`` with ``LEN = nparams + 2`` and
``CHK = ~(ID + LEN + INST + sum(params)) & 0xFF``. Protocol 2.0:
``FF FF FD 00 ID LEN_L LEN_H INST params CRC_L CRC_H`` with ``LEN = nparams + 3`` counted after
stuffing, and the CRC-16 (polynomial 0x8005, initial 0, not reflected, no final XOR) over
everything before it, as transmitted.
"""

from __future__ import annotations

import dataclasses

__all__ = ["checksum_p1", "crc16", "stuff", "unstuff", "encode_packet", "Packet", "PacketParser",
           "INST_PING", "INST_READ", "INST_WRITE", "INST_REG_WRITE", "INST_ACTION", "INST_RESET",
           "INST_REBOOT", "INST_STATUS", "INST_SYNC_READ", "INST_SYNC_WRITE", "INST_BULK_READ",
           "BROADCAST_ID"]

INST_PING, INST_READ, INST_WRITE, INST_REG_WRITE, INST_ACTION, INST_RESET = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
INST_REBOOT, INST_STATUS = 0x08, 0x55
INST_SYNC_READ, INST_SYNC_WRITE, INST_BULK_READ = 0x82, 0x83, 0x92
BROADCAST_ID = 0xFE

_HEADER_P1 = b"\xff\xff"
_HEADER_P2 = b"\xff\xff\xfd\x00"


def checksum_p1(body: bytes) -> int:
    """Protocol 1.0 checksum of ``ID LEN INST params`` (everything between header and checksum)."""
    return ~sum(body) & 0xFF


def _crc_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, MSB first, no final XOR), as Protocol 2.0 uses it."""
    for byte in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(payload: bytes) -> bytes:
    """Byte stuffing of the instruction/parameter field: every ``FF FF FD`` gets an extra ``FD``.

    ``payload`` starts at the instruction byte. The preceding header bytes matter for the pattern
    only through the payload itself, because the header ends in ``00 ID LEN_L LEN_H``.
    """
    out = bytearray()
    for byte in payload:
        out.append(byte)
        if byte == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(payload: bytes) -> bytes:
    """Inverse of :func:`stuff`: every ``FF FF FD FD`` loses its last ``FD``."""
    out = bytearray()
    i = 0
    while i < len(payload):
        out.append(payload[i])
        if (payload[i] == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF
                and i + 1 < len(payload) and payload[i + 1] == 0xFD):
            i += 1          # skip the stuffing byte
        i += 1
    return bytes(out)


def encode_packet(protocol: float, dxl_id: int, inst_or_error: int, params: bytes = b"",
                  *, status: bool = False) -> bytes:
    """One complete packet.

    For Protocol 1.0 a status packet carries the error byte where an instruction packet carries
    the instruction, so ``inst_or_error`` is either. For Protocol 2.0 a status packet
    (``status=True``) is ``INST 0x55`` followed by the error byte ``inst_or_error``; the payload
    is stuffed, as devices do.
    """
    params = bytes(params)
    if protocol == 1.0:
        body = bytes([dxl_id, len(params) + 2, inst_or_error]) + params
        return _HEADER_P1 + body + bytes([checksum_p1(body)])
    if protocol == 2.0:
        payload = (bytes([INST_STATUS, inst_or_error]) + params) if status else \
            (bytes([inst_or_error]) + params)
        payload = stuff(payload)
        length = len(payload) + 2
        head = _HEADER_P2 + bytes([dxl_id, length & 0xFF, length >> 8])
        crc = crc16(head + payload)
        return head + payload + bytes([crc & 0xFF, crc >> 8])
    raise ValueError(f"Dynamixel protocol must be 1.0 or 2.0, got {protocol!r}")


@dataclasses.dataclass(frozen=True)
class Packet:
    """A parsed instruction packet: ``params`` de-stuffed; ``valid`` is False on a bad checksum/CRC."""

    id: int
    instruction: int
    params: bytes
    valid: bool
    raw: bytes


class PacketParser:
    """Incremental parser of instruction packets from a byte stream (garbage is skipped).

    Protocol 2.0 packets are accepted stuffed or unstuffed: dynamixel-sdk 3.8-4.1 computes the
    CRC over the unstuffed packet and sends it unstuffed (it drops the result of its stuffing),
    while a conforming host stuffs. The CRC is checked over the bytes as received, then the
    payload is de-stuffed; an unstuffed payload contains no ``FF FF FD FD``, so de-stuffing leaves
    it unchanged.
    """

    def __init__(self, protocol: float):
        if protocol not in (1.0, 2.0):
            raise ValueError(f"Dynamixel protocol must be 1.0 or 2.0, got {protocol!r}")
        self.protocol = protocol
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[Packet]:
        """Add received bytes; return the complete packets found, in order."""
        self._buf.extend(data)
        packets = []
        while True:
            packet = self._next()
            if packet is None:
                return packets
            packets.append(packet)

    def pending(self) -> int:
        """Bytes held while waiting for the rest of a packet."""
        return len(self._buf)

    def _next(self) -> Packet | None:
        header = _HEADER_P1 if self.protocol == 1.0 else _HEADER_P2[:3]
        while True:
            start = self._buf.find(header)
            if start < 0:
                # keep a possible partial header at the end
                keep = len(header) - 1
                del self._buf[:max(0, len(self._buf) - keep)]
                return None
            del self._buf[:start]
            if self.protocol == 1.0:
                if len(self._buf) < 4:
                    return None
                if self._buf[2] == 0xFF:        # FF FF FF ...: the header starts one byte later
                    del self._buf[0]
                    continue
                length = self._buf[3]
                if length < 2:
                    del self._buf[0]
                    continue
                total = 4 + length
                if len(self._buf) < total:
                    return None
                raw = bytes(self._buf[:total])
                del self._buf[:total]
                valid = raw[-1] == checksum_p1(raw[2:-1])
                return Packet(raw[2], raw[4], raw[5:-1], valid, raw)
            if len(self._buf) < 7:
                return None
            if self._buf[3] != 0x00:
                del self._buf[0]
                continue
            length = self._buf[5] | (self._buf[6] << 8)
            if length < 3:
                del self._buf[0]
                continue
            total = 7 + length
            if len(self._buf) < total:
                return None
            raw = bytes(self._buf[:total])
            del self._buf[:total]
            crc = raw[-2] | (raw[-1] << 8)
            valid = crc == crc16(raw[:-2])
            payload = unstuff(raw[7:-2])
            return Packet(raw[4], payload[0], payload[1:], valid, raw)
