"""ROS 2's wire format for the MCAP export: little-endian CDR (XCDR1), the ``cdr`` message encoding of MCAP.

A message is the 4-byte encapsulation header ``00 01 00 00`` (CDR, little endian) followed by its fields in
definition order, each primitive aligned to its size (at most 8) counted from the end of that header; a string
is its uint32 length including a terminating NUL, its UTF-8 bytes and the NUL; a sequence is its uint32 length
and its elements (an empty one adds no padding); a fixed array is its elements.

:class:`CdrWriter` writes one message field by field. Written with named slots, it is also the template of many
messages of the same layout (the same strings and sequence lengths, other numbers): :func:`batch` copies it
once per row and fills each slot from an array with numpy, so a channel's messages are built at once (poses,
odometry, wrenches, markers: every message of a channel of the export has one layout).

tests/test_mcap_export.py checks both byte for byte against mcap-ros2-support's encoder, which follows the
schema texts of :mod:`auv_mujoco.sinks.ros2_schemas`.
"""

from __future__ import annotations

import struct

import numpy as np

__all__ = ["ENCAPSULATION", "CdrWriter", "batch", "stamp_parts"]

ENCAPSULATION = b"\x00\x01\x00\x00"
"""CDR_LE: plain CDR, little endian."""

NS_PER_S = 1_000_000_000


def stamp_parts(stamp_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """builtin_interfaces/Time (sec, nanosec) of nanosecond times (floor division: nanosec in [0, 1e9))."""
    ns = np.asarray(stamp_ns, dtype=np.int64)
    return ns // NS_PER_S, ns % NS_PER_S


def _pad(offset: int, size: int) -> int:
    """Bytes of padding before a primitive of ``size`` bytes at body offset ``offset``."""
    return -offset % size


def _string(text: str) -> bytes:
    data = text.encode("utf-8")
    return struct.pack("<I", len(data) + 1) + data + b"\x00"


class CdrWriter:
    """One CDR message, written field by field in definition order (``bytes()`` gives it).

    ``slot=NAME`` on :meth:`time`, :meth:`float64s` and :meth:`float32s` records where the field lies, for
    :func:`batch`: ``slots[NAME]`` is a list of (byte offset, numpy type, count), one per field given that name.
    """

    def __init__(self) -> None:
        self._buf = bytearray(ENCAPSULATION)
        self.slots: dict[str, list[tuple[int, str, int]]] = {}

    def _slot(self, slot: str | None, dtype: str, count: int) -> None:
        if slot is not None:
            self.slots.setdefault(slot, []).append((len(self._buf), dtype, count))

    def __bytes__(self) -> bytes:
        return bytes(self._buf)

    def _align(self, size: int) -> None:
        self._buf += bytes(_pad(len(self._buf) - len(ENCAPSULATION), size))

    def uint8(self, value: int) -> None:
        self._buf.append(value)

    def int32(self, value: int) -> None:
        self._align(4)
        self._buf += struct.pack("<i", value)

    def uint32(self, value: int) -> None:
        self._align(4)
        self._buf += struct.pack("<I", value)

    def string(self, text: str) -> None:
        self._align(4)
        self._buf += _string(text)

    def time(self, stamp_ns: int, slot: str | None = None) -> None:
        """A builtin_interfaces/Time (or a Duration of a non-negative length); its slot's type is ``time``."""
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        self._align(4)
        self._slot(slot, "time", 1)
        self.int32(sec)
        self.uint32(nanosec)

    def float64s(self, values: np.ndarray, slot: str | None = None) -> None:
        """Consecutive float64 fields (a struct of them, or the elements of an array), C order."""
        v = np.ascontiguousarray(values, dtype="<f8")
        if v.size:
            self._align(8)
        self._slot(slot, "<f8", v.size)
        self._buf += v.tobytes()

    def float32s(self, values: np.ndarray, slot: str | None = None) -> None:
        v = np.ascontiguousarray(values, dtype="<f4")
        if v.size:
            self._align(4)
        self._slot(slot, "<f4", v.size)
        self._buf += v.tobytes()


def batch(template: CdrWriter, rows: dict[str, np.ndarray]) -> list[bytes]:
    """Messages of ``template``'s layout, one per row of the arrays: ``rows[NAME]`` fills every field of the slot
    NAME, (K,) nanoseconds for a ``time`` slot, (K, ...) numbers (count of them per row) for the others."""
    data = np.frombuffer(bytes(template), dtype=np.uint8)
    k = len(next(iter(rows.values())))
    raw = np.tile(data, (k, 1))
    for name, values in rows.items():
        for offset, dtype, count in template.slots[name]:
            if dtype == "time":
                sec, nanosec = stamp_parts(values)
                raw[:, offset : offset + 4].view("<i4")[:, 0] = sec
                raw[:, offset + 4 : offset + 8].view("<u4")[:, 0] = nanosec
            elif count:
                size = np.dtype(dtype).itemsize
                raw[:, offset : offset + size * count].view(dtype)[:] = np.asarray(values).reshape(k, count)
    out = raw.tobytes()
    n = len(data)
    return [out[i * n : (i + 1) * n] for i in range(k)]
