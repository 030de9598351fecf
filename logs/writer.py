"""The MCAP recorder: every MAVLink frame byte-exact, plus the channels a viewer can show straight away.

Layout (see /work/shared/reference/mcap.md): the raw frames on /mavlink/rx and /mavlink/tx as protobuf
`mavlink.RawFrame` (the source of truth, what the replay reads); one JSON channel per (sysid, compid,
message) for plots; foxglove.LocationFix / FrameTransform / PoseInFrame / Log / GeoJSON channels derived
from the vehicle's messages; `recording`, `vehicle`, `mission`, `parameters` and `report` metadata; the
plan and the parameter file as attachments; internal channels of the vehicle side (`write_internal`).
JSON (not protobuf) keeps the package on pymavlink and mcap alone; NaN and Inf are written as null.

log_time is the host receive time in ns since the Unix epoch, advanced by the monotonic clock so that a
clock step cannot send it backwards. Chunks are closed and written out every `flush_interval_s` by a
timer thread, so a killed recorder loses at most that much.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
import uuid
from collections.abc import Callable
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from operator import attrgetter
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mav

from . import params as param_codec
from . import plan, topics
from .enu import euler_to_quat, ned_frd_to_enu_flu, ned_to_enu
from .mcap_writer import McapWriter
from .schemas import (
    FOXGLOVE_SCHEMAS,
    RAW_FRAME_DESCRIPTOR,
    RAW_FRAME_SCHEMA,
    internal_json_schema,
    mavlink_json_schema,
    schema_bytes,
    wrap_frame,
)

RECORDER = "vfc-logs"
DEFAULT_CHUNK_SIZE = 512 * 1024
DEFAULT_FLUSH_INTERVAL_S = 0.5
GCS_SYSIDS = frozenset({255})

# Bulky or opaque messages stay raw only (reference §2).
UNDECODED = frozenset({mav.MAVLINK_MSG_ID_LOGGING_DATA, mav.MAVLINK_MSG_ID_LOGGING_DATA_ACKED,
                       mav.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL, mav.MAVLINK_MSG_ID_GPS_RTCM_DATA,
                       mav.MAVLINK_MSG_ID_TUNNEL, mav.MAVLINK_MSG_ID_ENCAPSULATED_DATA,
                       mav.MAVLINK_MSG_ID_LOG_DATA, mav.MAVLINK_MSG_ID_SERIAL_CONTROL})

# MAV_SEVERITY 0..7 -> foxglove.LogLevel
_LOG_LEVEL = (5, 5, 5, 4, 3, 2, 2, 1)
TF_PERIOD_NS = 33_000_000  # /vehicle/tf at most 30 Hz, on LOCAL_POSITION_NED or ATTITUDE, whichever comes
POSE_PERIOD_NS = 100_000_000  # /vehicle/pose at 10 Hz


def package_version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


class LogClock:
    """Unix-epoch nanoseconds that never go backwards: the wall clock read once, then the monotonic clock."""

    def __init__(self) -> None:
        self._epoch0 = time.time_ns()
        self._mono0 = time.monotonic_ns()

    def now_ns(self) -> int:
        return self._epoch0 + time.monotonic_ns() - self._mono0


def _finite(value: Any) -> Any:
    """NaN/Inf -> None, recursively: JSON.parse rejects NaN."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


_encode = json.JSONEncoder(separators=(",", ":"), check_circular=False, ensure_ascii=False).encode


def to_json(obj: dict[str, Any]) -> bytes:
    try:
        text = _encode(obj)
        if "NaN" in text or "Infinity" in text:  # cheap trigger; the slow path is exact either way
            text = _encode(_finite(obj))
    except TypeError:  # bytes somewhere
        text = _encode(_finite(obj))
    return text.encode()


def _enum_name(enum: str, value: int) -> str:
    entry = mav.enums[enum].get(value)
    return entry.name if entry is not None else str(value)


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


class _Decoded:
    """A decoded channel: its id and how to turn a message into a dict fast."""

    __slots__ = ("channel_id", "get", "names")

    def __init__(self, channel_id: int, names: list[str]):
        self.channel_id = channel_id
        self.names = names
        self.get = attrgetter(*names) if len(names) > 1 else (lambda m, g=attrgetter(names[0]): (g(m),))


class Recorder:
    """Writes one MCAP flight log. Thread-safe; use as a context manager or call close().

    `side` says which end of the link records: "gcs" (the vehicle's frames are received, rx) or
    "vehicle" (its own frames are sent, tx). Times are Unix-epoch nanoseconds; None means now.
    """

    def __init__(self, path: str | Path, *, side: str = "gcs", link: str = "",
                 recording: dict[str, str] | None = None, flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, clock: LogClock | None = None):
        if side not in ("gcs", "vehicle"):
            raise ValueError(f"side must be 'gcs' or 'vehicle', not {side!r}")
        self.path = Path(path)
        self.side = side
        self.clock = clock or LogClock()
        self._vehicle_dir = topics.vehicle_direction(side)
        self._file = open(self.path, "wb")
        self._w = McapWriter(self._file, chunk_size=chunk_size, profile="",
                             library=f"{RECORDER}/{package_version('vfc')} mcap/{package_version('mcap')}")
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._raw_schema = self._w.register_schema(RAW_FRAME_SCHEMA, "protobuf", RAW_FRAME_DESCRIPTOR)
        self._raw = {d: self._w.register_channel(topics.RAW_TOPICS[d], "protobuf", self._raw_schema,
                                                 {"direction": d, "side": side, "link": link,
                                                  "dialect": "common", "framing": "one frame per message"})
                     for d in ("rx", "tx")}
        self._bad: int | None = None
        self._decoded: dict[tuple[int, int, int], _Decoded | None] = {}
        self._foxglove: dict[str, int] = {}
        self._internal: dict[str, int] = {}
        self._parsers = {d: self._parser() for d in ("rx", "tx")}
        self._derive: dict[int, Callable[[Any, int], None]] = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._on_global_position,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._on_local_position,
            mav.MAVLINK_MSG_ID_ATTITUDE: self._on_attitude,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._on_attitude_quaternion,
            mav.MAVLINK_MSG_ID_STATUSTEXT: self._on_statustext,
            mav.MAVLINK_MSG_ID_PARAM_VALUE: self._on_param_value,
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._on_autopilot_version,
        }
        self._vehicle_sysid: int | None = None
        self._vehicle: dict[str, str] = {}
        self._params: dict[str, tuple[float, int]] = {}
        self._params_written = False
        self._position: tuple[float, float, float] | None = None
        self._attitude: tuple[float, float, float, float] | None = None
        self._last_tf = -TF_PERIOD_NS
        self._last_pose = -POSE_PERIOD_NS
        self._dirty = False
        self._closed = False
        self.frames_written = 0
        start = self.clock.now_ns()
        self._w.add_metadata("recording", {
            "recorder": RECORDER, "version": package_version("vfc"),
            "pymavlink": package_version("pymavlink"), "mcap": package_version("mcap"),
            "dialect": "common", "mavlink_version": "2", "side": side, "link": link,
            "clock": "log_time = host receive time, ns since the Unix epoch, advanced by the monotonic clock",
            "start_time_utc": datetime.fromtimestamp(start / 1e9, UTC).isoformat(),
            "start_time_ns": str(start), "session": uuid.uuid4().hex,
            "signing": "signed frames kept as received, key not stored",
            **(recording or {})})
        self._flush_locked()
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, args=(flush_interval_s,), daemon=True,
                                         name="mcap-flush")
        self._flusher.start()

    # ---- frames --------------------------------------------------------------------------
    @staticmethod
    def _parser() -> mav.MAVLink:
        p = mav.MAVLink(None)
        p.robust_parsing = True
        return p

    def record_datagram(self, data: bytes, direction: str = "rx", t_ns: int | None = None) -> list[Any]:
        """Parse one datagram on its own (a truncated frame cannot spoil the next), record every frame in it
        with one log_time, and return the parsed pymavlink messages for the caller to use."""
        p = self._parsers[direction]
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mav.HEADER_LEN_V1 + 2
        p.have_prefix_error = False
        msgs = p.parse_buffer(data) or []
        if t_ns is None:
            t_ns = self.clock.now_ns()
        with self._lock:
            for m in msgs:
                self._write_locked(m, direction, t_ns)
        return msgs

    def record_message(self, msg: Any, direction: str = "tx", t_ns: int | None = None) -> None:
        """Record a message already parsed or packed by pymavlink (its get_msgbuf() is the frame)."""
        if t_ns is None:
            t_ns = self.clock.now_ns()
        with self._lock:
            self._write_locked(msg, direction, t_ns)

    def _write_locked(self, m: Any, direction: str, t_ns: int) -> None:
        frame = bytes(m.get_msgbuf())
        mid = m.get_msgId()
        self._dirty = True
        if mid == mav.MAVLINK_MSG_ID_BAD_DATA:
            if self._bad is None:
                self._bad = self._w.register_channel("/mavlink/bad", "protobuf", self._raw_schema,
                                                     {"content": "bytes pymavlink could not parse"})
            self._w.add_message(self._bad, t_ns, wrap_frame(frame))
            return
        self._w.add_message(self._raw[direction], t_ns, wrap_frame(frame))
        self.frames_written += 1
        if mid < 0:  # MAVLink_unknown: kept raw only
            return
        sysid, compid = m.get_srcSystem(), m.get_srcComponent()
        key = (sysid, compid, mid)
        dec = self._decoded.get(key, False)
        if dec is False:
            dec = self._decoded[key] = self._new_decoded(m, sysid, compid, mid)
        if dec is not None:
            self._w.add_message(dec.channel_id, t_ns, to_json(dict(zip(dec.names, dec.get(m)))))
        if direction == self._vehicle_dir and compid == mav.MAV_COMP_ID_AUTOPILOT1:
            derive = self._derive.get(mid)
            if derive is not None and (self._vehicle_sysid in (None, sysid)):
                derive(m, t_ns)

    def _new_decoded(self, m: Any, sysid: int, compid: int, mid: int) -> _Decoded | None:
        if mid in UNDECODED:
            return None
        cls = type(m)
        schema_name = f"mavlink.common.{cls.msgname}"
        sid = self._schemas.get(schema_name)
        if sid is None:
            sid = self._schemas[schema_name] = self._w.register_schema(
                schema_name, "jsonschema", schema_bytes(mavlink_json_schema(cls)))
        cid = self._w.register_channel(topics.decoded_topic(sysid, compid, cls.msgname), "json", sid,
                                       {"sysid": str(sysid), "compid": str(compid), "msgid": str(mid)})
        return _Decoded(cid, list(cls.fieldnames))

    # ---- derived viewer channels --------------------------------------------------------
    def _emit(self, topic: str, schema_name: str, t_ns: int, obj: dict[str, Any]) -> None:
        cid = self._foxglove.get(topic)
        if cid is None:
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self._schemas[schema_name] = self._w.register_schema(
                    schema_name, "jsonschema", schema_bytes(FOXGLOVE_SCHEMAS[schema_name]))
            cid = self._foxglove[topic] = self._w.register_channel(topic, "json", sid, {"derived_from": "mavlink"})
        self._w.add_message(cid, t_ns, to_json(obj))

    def _on_heartbeat(self, m: Any, t_ns: int) -> None:
        if m.type in (mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_TYPE_GIMBAL, mav.MAV_TYPE_ADSB):
            return
        if self._vehicle_sysid is None:
            self._vehicle_sysid = m.get_srcSystem()
            self._vehicle.update(sysid=str(m.get_srcSystem()), compid=str(m.get_srcComponent()),
                                 autopilot=_enum_name("MAV_AUTOPILOT", m.autopilot),
                                 type=_enum_name("MAV_TYPE", m.type))

    def _on_autopilot_version(self, m: Any, t_ns: int) -> None:
        v = m.flight_sw_version
        self._vehicle.update(firmware=f"{v >> 24 & 255}.{v >> 16 & 255}.{v >> 8 & 255}", uid=str(m.uid),
                             capabilities=str(m.capabilities), board=str(m.board_version))

    def _on_global_position(self, m: Any, t_ns: int) -> None:
        fix: dict[str, Any] = {"timestamp": _stamp(t_ns), "frame_id": "base_link", "latitude": m.lat * 1e-7,
                               "longitude": m.lon * 1e-7, "altitude": m.alt * 1e-3,
                               "position_covariance": [0.0] * 9, "position_covariance_type": 0,
                               "velocity": {"x": m.vy * 0.01, "y": m.vx * 0.01, "z": -m.vz * 0.01}}
        if m.hdg != 65535:
            fix["heading"] = math.radians(m.hdg * 0.01)
        self._emit(topics.GPS, "foxglove.LocationFix", t_ns, fix)

    def _on_local_position(self, m: Any, t_ns: int) -> None:
        self._position = ned_to_enu(m.x, m.y, m.z)
        self._emit_transform(t_ns)

    def _on_attitude(self, m: Any, t_ns: int) -> None:
        self._attitude = ned_frd_to_enu_flu(euler_to_quat(m.roll, m.pitch, m.yaw))
        self._emit_transform(t_ns)

    def _on_attitude_quaternion(self, m: Any, t_ns: int) -> None:
        self._attitude = ned_frd_to_enu_flu((m.q1, m.q2, m.q3, m.q4))

    def _emit_transform(self, t_ns: int) -> None:
        if self._position is None or self._attitude is None or t_ns - self._last_tf < TF_PERIOD_NS:
            return
        self._last_tf = t_ns
        (x, y, z), (qw, qx, qy, qz) = self._position, self._attitude
        translation, rotation = {"x": x, "y": y, "z": z}, {"x": qx, "y": qy, "z": qz, "w": qw}
        self._emit(topics.TF, "foxglove.FrameTransform", t_ns,
                   {"timestamp": _stamp(t_ns), "parent_frame_id": "map", "child_frame_id": "base_link",
                    "translation": translation, "rotation": rotation})
        if t_ns - self._last_pose >= POSE_PERIOD_NS:
            self._last_pose = t_ns
            self._emit(topics.POSE, "foxglove.PoseInFrame", t_ns,
                       {"timestamp": _stamp(t_ns), "frame_id": "map",
                        "pose": {"position": translation, "orientation": rotation}})

    def _on_statustext(self, m: Any, t_ns: int) -> None:
        self._emit(topics.LOG, "foxglove.Log", t_ns,
                   {"timestamp": _stamp(t_ns), "level": _LOG_LEVEL[m.severity & 7], "message": m.text,
                    "name": f"mavlink/{m.get_srcSystem()}/{m.get_srcComponent()}", "file": "", "line": 0})

    def _on_param_value(self, m: Any, t_ns: int) -> None:
        self._params[m.param_id] = (param_codec.decode(m.param_value, m.param_type), m.param_type)

    # ---- metadata, attachments, internal channels ---------------------------------------
    def write_metadata(self, name: str, data: dict[str, Any]) -> None:
        with self._lock:
            self._w.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def set_vehicle(self, **info: Any) -> None:
        """Vehicle facts the recorder cannot see on the link (e.g. battery_capacity_j, vehicle file name);
        merged with what HEARTBEAT and AUTOPILOT_VERSION say, written at close."""
        with self._lock:
            self._vehicle.update({k: str(v) for k, v in info.items()})

    def attach_mission(self, plan_text: str, name: str = "mission.plan", t_ns: int | None = None) -> None:
        """The mission as uploaded, in QGC .plan JSON: an attachment, a `mission` record, the route on the map."""
        t_ns = self.clock.now_ns() if t_ns is None else t_ns
        items = plan.plan_items(plan_text)
        route = [[it.lon, it.lat] for it in items if it.has_position]
        with self._lock:
            self._w.add_attachment(t_ns, t_ns, name, "application/json", plan_text.encode())
            self._w.add_metadata("mission", {"name": name, "item_count": str(len(items)),
                                             "uploaded_at_ns": str(t_ns), "plan_attachment": name})
            if route:
                geo = {"type": "Feature", "properties": {"name": name},
                       "geometry": {"type": "LineString", "coordinates": route}}
                self._emit(topics.MISSION, "foxglove.GeoJSON", t_ns, {"geojson": json.dumps(geo)})
            self._dirty = True

    def write_parameters(self, params: dict[str, tuple[float, int]], t_ns: int | None = None) -> None:
        """A parameter snapshot NAME -> (value, MAV_PARAM_TYPE), values decoded (ints as ints): a `parameters`
        record ("value:type" strings) and the same as a QGC .params attachment."""
        t_ns = self.clock.now_ns() if t_ns is None else t_ns
        sysid = self._vehicle.get("sysid", "1")
        compid = self._vehicle.get("compid", "1")
        lines = ["# Onboard parameters (vfc log snapshot)", "# Vehicle-Id Component-Id Name Value Type"]
        record = {}
        for name, (value, ptype) in sorted(params.items()):
            text = repr(float(value)) if ptype in (param_codec.REAL32, param_codec.REAL64) else str(int(value))
            record[name] = f"{text}:{ptype}"
            lines.append(f"{sysid}\t{compid}\t{name}\t{text}\t{ptype}")
        with self._lock:
            self._w.add_metadata("parameters", record)
            self._w.add_attachment(t_ns, t_ns, "parameters.params", "text/plain", ("\n".join(lines) + "\n").encode())
            self._params_written = True

    def write_report(self, report: dict[str, Any]) -> None:
        """The mission report (as `vfc fly --json` prints it); `log info` shows its verdicts."""
        self.write_metadata("report", {"json": json.dumps(_finite(report))})

    def write_internal(self, topic: str, t_ns: int, values: dict[str, Any]) -> None:
        """One message on an internal channel of the vehicle side (true state, set-points, motors, power,
        load); its JSON Schema is inferred from the first message. See logs.topics for the names plots read."""
        with self._lock:
            cid = self._internal.get(topic)
            if cid is None:
                title = "vfc." + topic.strip("/").replace("/", ".")
                sid = self._w.register_schema(title, "jsonschema",
                                              schema_bytes(internal_json_schema(title, values)))
                cid = self._internal[topic] = self._w.register_channel(topic, "json", sid, {"source": "vehicle"})
            self._w.add_message(cid, t_ns, to_json(values))
            self._dirty = True

    # ---- flushing and closing -----------------------------------------------------------
    def _flush_locked(self) -> None:
        self._w.flush()  # closes the chunk in progress and flushes the file object
        self._dirty = False

    def flush(self) -> None:
        with self._lock:
            if not self._closed:
                self._flush_locked()

    def _flush_loop(self, interval: float) -> None:
        while not self._stop.wait(interval):
            with self._lock:
                if self._dirty and not self._closed:
                    self._flush_locked()

    def close(self) -> None:
        """Write the vehicle and parameter records, the summary and the footer."""
        if self._closed:
            return
        self._stop.set()
        self._flusher.join()
        if self._params and not self._params_written:
            self.write_parameters(self._params)
        with self._lock:
            if self._vehicle:
                self._w.add_metadata("vehicle", dict(self._vehicle))
            self._w.finish()
            self._closed = True
            self._file.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
