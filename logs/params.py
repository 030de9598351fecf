"""PARAM_VALUE encoding: PX4 (and QGC for PX4/generic vehicles) carry integer parameters byte-wise in the
float field (mavlink_param_union_t), so the wire float of an INT32 is its four bytes reinterpreted."""

from __future__ import annotations

import struct

REAL32, REAL64 = 9, 10
_INT_FORMATS = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}  # MAV_PARAM_TYPE -> struct format


def decode(wire: float, ptype: int) -> float | int:
    """The parameter's value from the float field of PARAM_VALUE."""
    fmt = _INT_FORMATS.get(ptype)
    if fmt is None:
        return wire
    raw = struct.pack("<f", wire)
    return struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0]


def encode(value: float, ptype: int) -> float:
    """The float field of PARAM_VALUE for a value of this type."""
    fmt = _INT_FORMATS.get(ptype)
    if fmt is None:
        return float(value)
    raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
    return struct.unpack("<f", raw)[0]
