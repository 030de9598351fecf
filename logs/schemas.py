"""Schemas of the log's own channels: the raw-frame protobuf wrapper and JSON Schemas of decoded MAVLink
messages (generated from pymavlink's message classes). The foxglove.* schemas are not here: they are the
official ones foxglove-sdk ships (logs.viewer encodes its messages with the SDK's classes).

The raw frame is wrapped as protobuf `mavlink.RawFrame { bytes frame = 1; }` (2-3 bytes of overhead, a
well-known encoding, so viewers raise no "unsupported encoding" error). Its FileDescriptorSet is encoded
here by hand so that the package needs no protobuf runtime.
"""

from __future__ import annotations

import json
from typing import Any

RAW_FRAME_SCHEMA = "mavlink.RawFrame"


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _field(number: int, payload: bytes | str | int) -> bytes:
    """One protobuf field: length-delimited for bytes/str, varint for int."""
    if isinstance(payload, int):
        return _varint(number << 3) + _varint(payload)
    data = payload.encode() if isinstance(payload, str) else payload
    return _varint(number << 3 | 2) + _varint(len(data)) + data


def _raw_frame_descriptor_set() -> bytes:
    # FieldDescriptorProto: name=1, number=3, label=4 (1 optional), type=5 (12 bytes), json_name=10
    field = _field(1, "frame") + _field(3, 1) + _field(4, 1) + _field(5, 12) + _field(10, "frame")
    message = _field(1, "RawFrame") + _field(2, field)  # DescriptorProto: name=1, field=2
    file = (_field(1, "mavlink/RawFrame.proto") + _field(2, "mavlink") + _field(4, message)
            + _field(12, "proto3"))  # FileDescriptorProto: name=1, package=2, message_type=4, syntax=12
    return _field(1, file)  # FileDescriptorSet: file=1


RAW_FRAME_DESCRIPTOR = _raw_frame_descriptor_set()


def wrap_frame(frame: bytes) -> bytes:
    """RawFrame{frame} in protobuf wire format."""
    n = len(frame)
    return (b"\x0a" + bytes((n,)) if n < 128 else b"\x0a" + _varint(n)) + frame


def unwrap_frame(data: bytes) -> bytes:
    """The frame inside a RawFrame message (field 1; other fields are skipped as protobuf requires)."""
    if data[:1] == b"\x0a":
        n, i = data[1], 2
        if n & 0x80:
            n, shift = n & 0x7F, 7
            while True:
                b = data[i]
                i += 1
                n |= (b & 0x7F) << shift
                shift += 7
                if not b & 0x80:
                    break
        if i + n == len(data):
            return data[i:i + n]
    raise ValueError("not a mavlink.RawFrame message")


_INT_TYPES = {"int8_t", "uint8_t", "int16_t", "uint16_t", "int32_t", "uint32_t", "int64_t", "uint64_t",
              "uint8_t_mavlink_version"}


def _field_schema(ctype: str, length: int, unit: str | None, enum: str | None) -> dict[str, Any]:
    if ctype == "char":
        schema: dict[str, Any] = {"type": "string"}
    else:
        scalar: dict[str, Any] = ({"type": "integer"} if ctype in _INT_TYPES
                                  else {"type": ["number", "null"]})  # NaN/Inf are written as null
        schema = {"type": "array", "items": scalar, "maxItems": length} if length else scalar
    notes = [s for s in (f"unit {unit}" if unit else "", f"enum {enum}" if enum else "") if s]
    if notes:
        schema["description"] = ", ".join(notes)
    return schema


def mavlink_json_schema(cls: type) -> dict[str, Any]:
    """JSON Schema of one pymavlink message class; the fields in pymavlink's (XML) order."""
    props = {}
    for i, name in enumerate(cls.fieldnames):
        length = cls.array_lengths[cls.orders[i]]
        props[name] = _field_schema(cls.fieldtypes[i], length, cls.fieldunits_by_name.get(name),
                                    cls.fieldenums_by_name.get(name))
    return {"title": f"mavlink.common.{cls.msgname}", "type": "object", "properties": props,
            "required": list(cls.fieldnames)}


def _json_type(value: Any) -> dict[str, Any]:
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, int):
        return {"type": "integer"}
    if isinstance(value, float):
        return {"type": ["number", "null"]}
    if isinstance(value, str):
        return {"type": "string"}
    if isinstance(value, (list, tuple)):
        return {"type": "array", "items": _json_type(value[0]) if value else {}}
    if isinstance(value, dict):
        return {"type": "object", "properties": {k: _json_type(v) for k, v in value.items()}}
    return {}


def internal_json_schema(title: str, example: dict[str, Any]) -> dict[str, Any]:
    """A JSON Schema inferred from the first message of an internal channel."""
    return {"title": title, "type": "object", "properties": {k: _json_type(v) for k, v in example.items()}}


def schema_bytes(schema: dict[str, Any]) -> bytes:
    return json.dumps(schema, separators=(",", ":")).encode()
