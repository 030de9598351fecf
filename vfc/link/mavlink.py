"""The MAVLink 2 common dialect and the enum values the services use, imported in one place."""

from __future__ import annotations

import struct

# vfc/link/__init__.py has set MAVLINK20 before this first pymavlink import
from pymavlink.dialects.v20 import common as mav

MAVLink = mav.MAVLink
MAVLinkMessage = mav.MAVLink_message

COMP_AUTOPILOT = mav.MAV_COMP_ID_AUTOPILOT1
UINT16_MAX = 65535
INT16_MAX = 32767
INT32_MAX = 2**31 - 1

# MAV_RESULT
ACCEPTED = mav.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mav.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mav.MAV_RESULT_DENIED
FAILED = mav.MAV_RESULT_FAILED
UNSUPPORTED = mav.MAV_RESULT_UNSUPPORTED
UNSUPPORTED_MAV_FRAME = 9  # MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME (common.xml; pymavlink 2.4.50 lacks it)

# MAV_MISSION_RESULT by name (vfc.mission.MissionError.result holds these names)
MISSION_RESULT = {
    name: value
    for name, value in vars(mav).items()
    if name.startswith("MAV_MISSION_") and isinstance(value, int) and not name.startswith("MAV_MISSION_TYPE")
}
MISSION_RESULT["MAV_MISSION_INVALID_PARAM5"] = mav.MAV_MISSION_INVALID_PARAM5_X  # vfc.mission's short names
MISSION_RESULT["MAV_MISSION_INVALID_PARAM6"] = mav.MAV_MISSION_INVALID_PARAM6_Y


class ProtocolVersionMessage(mav.MAVLink_message):
    """PROTOCOL_VERSION (300, common.xml), which pymavlink 2.4.50's common dialect lacks; QGC asks for it."""

    id = 300
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict[str, str] = {}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(
        self,
        version: int,
        min_version: int,
        max_version: int,
        spec_version_hash: list[int],
        library_version_hash: list[int],
    ):
        mav.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = None
        self._instance_offset = -1
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash = spec_version_hash
        self.library_version_hash = library_version_hash

    def pack(self, mavobj, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(
            self.version,
            self.min_version,
            self.max_version,
            *self.spec_version_hash,
            *self.library_version_hash,
        )
        return self._pack(mavobj, self.crc_extra, payload, force_mavlink1=force_mavlink1)


MSG_ID_PROTOCOL_VERSION = ProtocolVersionMessage.id
mav.mavlink_map.setdefault(
    MSG_ID_PROTOCOL_VERSION, ProtocolVersionMessage
)  # so pymavlink clients decode it too


def _with_extensions(base: type, extra: list[tuple[str, str, str]]) -> type:
    """`base` with MAVLink 2 extension fields appended (name, struct char, C type), every one defaulting
    to 0. The wire layout and CRC-extra are common.xml's: extensions follow the base fields unsorted and
    do not enter CRC-extra. Registered for decoding, so pymavlink clients in this process read them too."""
    names = [n for n, _, _ in extra]
    chars = "".join(c for _, c, _ in extra)

    class Extended(base):  # type: ignore[misc, valid-type]
        fieldnames = base.fieldnames + names
        ordered_fieldnames = base.ordered_fieldnames + names
        fieldtypes = base.fieldtypes + [t for _, _, t in extra]
        native_format = bytearray(bytes(base.native_format) + chars.encode())
        orders = base.orders + list(range(len(base.orders), len(base.orders) + len(extra)))
        lengths = base.lengths + [1] * len(extra)
        array_lengths = base.array_lengths + [0] * len(extra)
        unpacker = struct.Struct(base.unpacker.format + chars)

        def __init__(self, *args, **kwargs):
            n = len(base.fieldnames)
            base.__init__(self, *args[:n], **{k: v for k, v in kwargs.items() if k not in names})
            self._fieldnames = self.fieldnames
            for i, name in enumerate(names):
                setattr(self, name, args[n + i] if len(args) > n + i else kwargs.get(name, 0))

        def pack(self, mavobj, force_mavlink1: bool = False) -> bytes:
            payload = self.unpacker.pack(*(getattr(self, f) for f in self.ordered_fieldnames))
            return self._pack(mavobj, self.crc_extra, payload, force_mavlink1=force_mavlink1)

    Extended.__name__ = Extended.__qualname__ = base.__name__
    mav.mavlink_map[base.id] = Extended
    return Extended


# the plan's opaque ids (common.xml, 2023; pymavlink 2.4.50 lacks them): PX4 sends the plan's CRC32 here
MissionAck = _with_extensions(mav.MAVLink_mission_ack_message, [("opaque_id", "I", "uint32_t")])
MissionCount = _with_extensions(mav.MAVLink_mission_count_message, [("opaque_id", "I", "uint32_t")])
MissionCurrent = _with_extensions(
    mav.MAVLink_mission_current_message,
    [("mission_id", "I", "uint32_t"), ("fence_id", "I", "uint32_t"), ("rally_points_id", "I", "uint32_t")],
)


def _define(msg_id: int, name: str, crc_extra: int, fields: list[tuple[str, str, str, int]]) -> type:
    """A common.xml message pymavlink 2.4.50 lacks: fields (name, C type, struct code, array length) in
    wire order (largest type first, as mavgen sorts them); registered for decoding like the built-ins."""
    names = [f[0] for f in fields]

    class Message(mav.MAVLink_message):
        id = msg_id
        msgname = name
        fieldnames = names
        ordered_fieldnames = names
        fieldtypes = [f[1] for f in fields]
        fielddisplays_by_name: dict[str, str] = {}
        fieldenums_by_name: dict[str, str] = {}
        fieldunits_by_name: dict[str, str] = {}
        native_format = bytearray("<" + "".join(f[2] if f[3] == 0 else "c" for f in fields), "ascii")
        orders = list(range(len(fields)))
        lengths = [1] * len(fields)
        array_lengths = [f[3] for f in fields]
        unpacker = struct.Struct("<" + "".join(f[2] for f in fields))
        instance_field = None
        instance_offset = -1

        def __init__(self, *args):
            mav.MAVLink_message.__init__(self, msg_id, name)
            self._fieldnames = names
            self._instance_field = None
            self._instance_offset = -1
            for n, v in zip(names, args):
                setattr(self, n, v)

        def pack(self, mavobj, force_mavlink1: bool = False) -> bytes:
            values = [getattr(self, n) for n in names]
            values = [v.encode() if isinstance(v, str) else v for v in values]
            return self._pack(mavobj, crc_extra, self.unpacker.pack(*values), force_mavlink1=force_mavlink1)

    Message.crc_extra = crc_extra
    Message.__name__ = Message.__qualname__ = f"MAVLink_{name.lower()}_message"
    mav.mavlink_map.setdefault(msg_id, Message)
    return Message


# PX4 >= 1.15 standard modes (common.xml 2023): the list of modes, and the one flown now
AvailableModes = _define(435, "AVAILABLE_MODES", 134, [
    ("custom_mode", "uint32_t", "I", 0),
    ("properties", "uint32_t", "I", 0),
    ("number_modes", "uint8_t", "B", 0),
    ("mode_index", "uint8_t", "B", 0),
    ("standard_mode", "uint8_t", "B", 0),
    ("mode_name", "char", "35s", 35),
])
CurrentMode = _define(436, "CURRENT_MODE", 193, [
    ("custom_mode", "uint32_t", "I", 0),
    ("intended_custom_mode", "uint32_t", "I", 0),
    ("standard_mode", "uint8_t", "B", 0),
])
MSG_ID_AVAILABLE_MODES = AvailableModes.id
MSG_ID_CURRENT_MODE = CurrentMode.id
# MAV_STANDARD_MODE and MAV_MODE_PROPERTY (pymavlink 2.4.50 lacks them)
STANDARD_NON_STANDARD, STANDARD_POSITION_HOLD, STANDARD_ORBIT, STANDARD_ALTITUDE_HOLD = 0, 1, 2, 4
STANDARD_SAFE_RECOVERY, STANDARD_MISSION, STANDARD_LAND, STANDARD_TAKEOFF = 5, 6, 7, 8
MODE_PROPERTY_NOT_USER_SELECTABLE = 2
