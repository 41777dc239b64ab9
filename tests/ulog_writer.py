"""A minimal PX4 ULog writer for tests: known topics at known values, no dependency on real logs.

The format (PX4 "ULog file format" docs, pyulog's parser): a 16-byte header
``ULog`` 0x01 0x12 0x35, version, uint64 start time (µs); then messages, each
uint16 size, uint8 type, payload. The definitions section holds 'B' flag bits,
'F' formats, 'I' info and 'P' parameters; the data section 'A' subscriptions
and 'D' data (uint16 msg_id + the packed fields, little-endian, unaligned).
"""

from __future__ import annotations

import struct

_PACK = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i",
         "uint32_t": "I", "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d",
         "bool": "?", "char": "c"}


def _field_pack(type_str: str) -> str:
    if "[" in type_str:
        base, n = type_str[:-1].split("[")
        return _PACK[base] * int(n)
    return _PACK[type_str]


class ULogWriter:
    """Build a .ulg in memory: definitions first, then subscriptions and data in call order."""

    def __init__(self, start_us: int = 0) -> None:
        self._defs = bytearray(b"ULog\x01\x12\x35\x01" + struct.pack("<Q", start_us))
        self._defs += self._msg("B", bytes(40))  # flag bits: no compat / incompat flags, nothing appended
        self._data = bytearray()
        self._packs: dict[int, str] = {}
        self._next_id = 0

    @staticmethod
    def _msg(kind: str, payload: bytes) -> bytes:
        return struct.pack("<HB", len(payload), ord(kind)) + payload

    def info(self, key: str, value: str) -> None:
        raw = value.encode()
        k = f"char[{len(raw)}] {key}".encode()
        self._defs += self._msg("I", bytes([len(k)]) + k + raw)

    def param(self, name: str, value: int | float) -> None:
        kind, pack = ("int32_t", "<i") if isinstance(value, int) else ("float", "<f")
        k = f"{kind} {name}".encode()
        self._defs += self._msg("P", bytes([len(k)]) + k + struct.pack(pack, value))

    def topic(self, name: str, fields: list[tuple[str, str]], multi_id: int = 0) -> int:
        """Define a format (``timestamp`` first) and subscribe to it; returns the msg_id for :meth:`data`."""
        fmt = f"{name}:" + "".join(f"{t} {n};" for t, n in fields)
        self._defs += self._msg("F", fmt.encode())
        msg_id = self._next_id
        self._next_id += 1
        self._data += self._msg("A", struct.pack("<BH", multi_id, msg_id) + name.encode())
        self._packs[msg_id] = "<" + "".join(_field_pack(t) for t, _ in fields)
        return msg_id

    def data(self, msg_id: int, *values: float) -> None:
        """One sample: the values of the fields in format order (arrays flattened)."""
        self._data += self._msg("D", struct.pack("<H", msg_id) + struct.pack(self._packs[msg_id], *values))

    def raw(self, kind: str, payload: bytes, definitions: bool = False) -> None:
        """Any message, as given (hostile formats, unknown types)."""
        (self._defs if definitions else self._data).extend(self._msg(kind, payload))

    def bytes(self) -> bytes:
        return bytes(self._defs + self._data)
