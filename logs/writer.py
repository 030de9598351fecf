"""The MCAP recorder: every MAVLink frame byte-exact, plus the channels a viewer can show straight away.

Layout (see docs/logs.md): the raw frames on /mavlink/rx and /mavlink/tx as protobuf `mavlink.RawFrame`
(the source of truth, what the replay reads); one JSON channel per (sysid, compid, message) for plots; the
viewer channels of logs.viewer (foxglove.LocationFix / FrameTransform / PoseInFrame / SceneUpdate / Log /
GeoJSON in the official protobuf schemas of foxglove-sdk, and /vehicle/state, /vehicle/attitude,
/vehicle/setpoint as JSON); `recording`, `vehicle`, `mission`, `parameters` and `report` metadata; the plan
and the parameter file as attachments; internal channels of the vehicle side (`write_internal`).

Time: `log_time` is the vehicle's time (its boot clock on the Unix epoch, logs.vehicletime; on the vehicle
side the simulated time), so Foxglove's timeline, plots and `log info` read the flight at its own pace at
any speed factor; `publish_time` is the reception (or, on the vehicle side, writing) time from the
recorder's clock: the Unix epoch read once, then the monotonic clock. The replay uses publish_time for the
wall schedule and log_time with --vehicle-time.

Durability: a chunk is closed when it reaches `chunk_size` or has been open `chunk_age_s` of wall time,
whichever comes first, and the file is flushed with it, so a killed recorder loses at most about that much;
metadata (the vehicle's identity first) is flushed as soon as it is known. With `chunk_age_s=None` no thread
watches the age: the owner closes old chunks itself (close_old_chunk with its own now), as a simulated flight
on its own clock does so that the same flight gives the same bytes.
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
from .enu import euler_to_quat
from .mcap_writer import McapWriter, rechunk
from .schemas import RAW_FRAME_DESCRIPTOR, RAW_FRAME_SCHEMA, internal_json_schema, mavlink_json_schema, \
    schema_bytes, wrap_frame
from .vehicletime import VehicleClock, boot_ns
from .viewer import JSON_SCHEMAS, LOG_LEVEL, Names, Viewer

RECORDER = "vfc-logs"
DEFAULT_CHUNK_SIZE = 1024 * 1024
DEFAULT_CHUNK_AGE_S = 1.5  # with the 0.25 s check below: at most ~1.75 s lost to a SIGKILL
FLUSH_CHECK_S = 0.25
GCS_SYSIDS = frozenset({255})
NOT_VEHICLES = frozenset({mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_TYPE_GIMBAL, mav.MAV_TYPE_ADSB,
                          mav.MAV_TYPE_CAMERA, mav.MAV_TYPE_ANTENNA_TRACKER})
LANDED_STATE = {mav.MAV_LANDED_STATE_UNDEFINED: "undefined", mav.MAV_LANDED_STATE_ON_GROUND: "on ground",
                mav.MAV_LANDED_STATE_IN_AIR: "in air", mav.MAV_LANDED_STATE_TAKEOFF: "taking off",
                mav.MAV_LANDED_STATE_LANDING: "landing"}

# Bulky or opaque messages stay raw only (reference §2).
UNDECODED = frozenset({mav.MAVLINK_MSG_ID_LOGGING_DATA, mav.MAVLINK_MSG_ID_LOGGING_DATA_ACKED,
                       mav.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL, mav.MAVLINK_MSG_ID_GPS_RTCM_DATA,
                       mav.MAVLINK_MSG_ID_TUNNEL, mav.MAVLINK_MSG_ID_ENCAPSULATED_DATA,
                       mav.MAVLINK_MSG_ID_LOG_DATA, mav.MAVLINK_MSG_ID_SERIAL_CONTROL})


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


class _Decoded:
    """A decoded channel: its id and how to turn a message into a dict fast."""

    __slots__ = ("channel_id", "get", "names")

    def __init__(self, channel_id: int, names: list[str]):
        self.channel_id = channel_id
        self.names = names
        self.get = attrgetter(*names) if len(names) > 1 else (lambda m, g=attrgetter(names[0]): (g(m),))


class _Tee:
    """The MCAP writer and the live server behind one writer-like face (ids mapped per sink)."""

    def __init__(self, sinks: list[Any]):
        self.sinks = sinks
        self._schemas: list[list[int]] = []
        self._channels: list[list[tuple[Any, int]]] = []

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._schemas.append([s.register_schema(name, encoding, data) for s in self.sinks])
        return len(self._schemas)

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None, live: bool = True) -> int:
        ids = self._schemas[schema_id - 1]
        self._channels.append([(s, s.register_channel(topic, message_encoding, sid, metadata))
                               for s, sid in zip(self.sinks, ids) if live or isinstance(s, McapWriter)])
        return len(self._channels)

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None,
                    now_ns: int = 0) -> None:
        for sink, cid in self._channels[channel_id - 1]:
            sink.add_message(cid, log_time, data, publish_time, now_ns)

    def has_sinks(self, channel_id: int) -> bool:
        """Whether anyone takes this channel: a file always, a live server while a client subscribes."""
        return any(isinstance(s, McapWriter) or s.has_sinks(cid) for s, cid in self._channels[channel_id - 1])


class Recorder:
    """Writes one MCAP flight log (and/or feeds a live Foxglove server). Thread-safe; use as a context
    manager or call close().

    `side` says which end of the link records: "gcs" (the vehicle's frames are received, rx) or "vehicle"
    (its own frames are sent, tx). `path=None` records nothing and only serves `live`. `derive=False` keeps
    the viewer channels from being derived from MAVLink (the vehicle side feeds them from its true state).
    Times are Unix-epoch nanoseconds; None means now.
    """

    def __init__(self, path: str | Path | None, *, side: str = "gcs", link: str = "",
                 recording: dict[str, str] | None = None, chunk_age_s: float | None = DEFAULT_CHUNK_AGE_S,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, clock: LogClock | None = None, live: Any = None,
                 derive: bool = True):
        if side not in ("gcs", "vehicle"):
            raise ValueError(f"side must be 'gcs' or 'vehicle', not {side!r}")
        if path is None and live is None:
            raise ValueError("a Recorder needs a path, a live server or both")
        self.path = Path(path) if path is not None else None
        self.side = side
        self.clock = clock or LogClock()
        self.live = live
        self.derive = derive
        self._vehicle_dir = topics.vehicle_direction(side)
        self._chunk_size = chunk_size
        self._file = open(self.path, "wb") if self.path is not None else None
        self._w = McapWriter(self._file, chunk_size=chunk_size, profile="",
                             library=f"{RECORDER}/{package_version('vfc')} mcap/{package_version('mcap')} "
                                     f"foxglove-sdk/{package_version('foxglove-sdk')}") \
            if self._file is not None else None
        sinks = [s for s in (self._w, live) if s is not None]
        self._out: Any = self._w if live is None else _Tee(sinks)
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._raw_schema = self._out.register_schema(RAW_FRAME_SCHEMA, "protobuf", RAW_FRAME_DESCRIPTOR)
        self._raw = {d: self._channel(topics.RAW_TOPICS[d], "protobuf", self._raw_schema,
                                      {"direction": d, "side": side, "link": link, "dialect": "common",
                                       "framing": "one frame per message"}, live=False)
                     for d in ("rx", "tx")}
        self._bad: int | None = None
        self._decoded: dict[tuple[int, int, int], _Decoded | None] = {}
        self._viewer_channels: dict[str, int] = {}
        self._internal: dict[str, int] = {}
        self._parsers = {d: self._parser() for d in ("rx", "tx")}
        self._derive: dict[int, Callable[[Viewer, Any, int], None]] = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._on_global_position,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._on_local_position,
            mav.MAVLINK_MSG_ID_ATTITUDE: self._on_attitude,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._on_attitude_quaternion,
            mav.MAVLINK_MSG_ID_STATUSTEXT: self._on_statustext,
            mav.MAVLINK_MSG_ID_MISSION_CURRENT: self._on_mission_current,
            mav.MAVLINK_MSG_ID_MISSION_ITEM_REACHED: self._on_item_reached,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._on_extended_sys_state,
            mav.MAVLINK_MSG_ID_HOME_POSITION: self._on_home_position,
            mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self._on_nav_controller_output,
            mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self._on_position_target,
        }
        self.vclock = VehicleClock()
        self._viewers: dict[int, Viewer] = {}
        self._primary: Viewer | None = None
        self._route: tuple[list[tuple[float, float, float]], str, tuple[float, float, float] | None] | None = None
        self._vehicle_sysid: int | None = None
        self._vehicle: dict[str, str] = {}
        self._vehicle_written: dict[str, str] = {}
        self._params: dict[str, tuple[float, int]] = {}
        self._params_written = False
        self._pub = 0
        self._closed = False
        self.frames_written = 0
        start = self.clock.now_ns()
        if self._w is not None:
            self._w.add_metadata("recording", {
                "recorder": RECORDER, "version": package_version("vfc"),
                "pymavlink": package_version("pymavlink"), "mcap": package_version("mcap"),
                "foxglove_sdk": package_version("foxglove-sdk"),
                "dialect": "common", "mavlink_version": "2", "side": side, "link": link,
                "clock": "log_time = vehicle time (boot clock on the Unix epoch; vehicle side: simulated time), "
                         "publish_time = reception time (Unix epoch read once, then the monotonic clock), ns",
                "start_time_utc": datetime.fromtimestamp(start / 1e9, UTC).isoformat(),
                "start_time_ns": str(start), "session": uuid.uuid4().hex,
                "signing": "signed frames kept as received, key not stored",
                **(recording or {})})
        self._flush_locked()
        self._stop = threading.Event()
        self._flusher = None
        if chunk_age_s is not None:
            self._flusher = threading.Thread(target=self._flush_loop, args=(chunk_age_s,), daemon=True,
                                             name="mcap-flush")
            self._flusher.start()

    def _channel(self, topic: str, encoding: str, schema_id: int, metadata: dict[str, str],
                 live: bool = True) -> int:
        if isinstance(self._out, _Tee):
            return self._out.register_channel(topic, encoding, schema_id, metadata, live=live)
        return self._out.register_channel(topic, encoding, schema_id, metadata)

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._schemas[name] = self._out.register_schema(name, encoding, data)
        return sid

    # ---- frames --------------------------------------------------------------------------
    @staticmethod
    def _parser() -> mav.MAVLink:
        p = mav.MAVLink(None)
        p.robust_parsing = True
        return p

    def record_datagram(self, data: bytes, direction: str = "rx", t_ns: int | None = None,
                        vehicle_ns: int | None = None) -> list[Any]:
        """Parse one datagram on its own (a truncated frame cannot spoil the next), record every frame in it,
        and return the parsed pymavlink messages for the caller to use. `t_ns` is the reception time
        (default now), `vehicle_ns` the vehicle time if the caller knows it (default: from the frames)."""
        p = self._parsers[direction]
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mav.HEADER_LEN_V1 + 2
        p.have_prefix_error = False
        msgs = p.parse_buffer(data) or []
        with self._lock:
            recv = self.clock.now_ns() if t_ns is None else t_ns
            for m in msgs:
                self._write_locked(m, direction, recv, vehicle_ns)
        return msgs

    def wanted(self, sysid: int, compid: int, msgid: int) -> bool:
        """Whether a frame from (sysid, compid) of type msgid would reach anyone: always with a file; live only,
        when its decoded channel is still to be advertised or a client subscribes to it."""
        if self._w is not None:
            return True
        dec = self._decoded.get((sysid, compid, msgid), False)
        if dec is False:
            return True
        return dec is not None and self._out.has_sinks(dec.channel_id)

    def record_message(self, msg: Any, direction: str = "tx", t_ns: int | None = None,
                       vehicle_ns: int | None = None) -> None:
        """Record a message already parsed or packed by pymavlink (its get_msgbuf() is the frame)."""
        with self._lock:
            self._write_locked(msg, direction, self.clock.now_ns() if t_ns is None else t_ns, vehicle_ns)

    def _write_locked(self, m: Any, direction: str, recv: int, vehicle_ns: int | None) -> None:
        if self._closed:
            return
        frame = bytes(m.get_msgbuf())
        mid = m.get_msgId()
        out = self._out
        self._pub = recv
        if mid == mav.MAVLINK_MSG_ID_BAD_DATA:
            t = self.vclock.stamp((-1, -1), None, recv) if vehicle_ns is None else vehicle_ns
            if self._bad is None:
                self._bad = self._channel("/mavlink/bad", "protobuf", self._raw_schema,
                                          {"content": "bytes pymavlink could not parse"}, live=False)
            out.add_message(self._bad, t, wrap_frame(frame), recv, recv)
            return
        sysid, compid = m.get_srcSystem(), m.get_srcComponent()
        t = self.vclock.stamp((sysid, compid), boot_ns(m) if mid >= 0 else None, recv) \
            if vehicle_ns is None else vehicle_ns
        out.add_message(self._raw[direction], t, wrap_frame(frame), recv, recv)
        self.frames_written += 1
        if mid < 0:  # MAVLink_unknown: kept raw only
            return
        key = (sysid, compid, mid)
        dec = self._decoded.get(key, False)
        if dec is False:
            dec = self._decoded[key] = self._new_decoded(m, sysid, compid, mid)
        if dec is not None:
            out.add_message(dec.channel_id, t, to_json(dict(zip(dec.names, dec.get(m)))), recv, recv)
        if direction == self._vehicle_dir and compid == mav.MAV_COMP_ID_AUTOPILOT1:
            if mid == mav.MAVLINK_MSG_ID_PARAM_VALUE:
                self._params[m.param_id] = (param_codec.decode(m.param_value, m.param_type), m.param_type)
            elif mid == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                self._on_autopilot_version(m)
            elif mid == mav.MAVLINK_MSG_ID_HEARTBEAT and m.type not in NOT_VEHICLES:
                self._identify(m)
            if self.derive:
                derive = self._derive.get(mid)
                viewer = self._viewers.get(sysid)
                if derive is not None and viewer is not None:
                    derive(viewer, m, t)

    def _new_decoded(self, m: Any, sysid: int, compid: int, mid: int) -> _Decoded | None:
        if mid in UNDECODED:
            return None
        cls = type(m)
        schema_name = f"mavlink.common.{cls.msgname}"
        sid = self._schema(schema_name, "jsonschema", schema_bytes(mavlink_json_schema(cls)))
        cid = self._channel(topics.decoded_topic(sysid, compid, cls.msgname), "json", sid,
                            {"sysid": str(sysid), "compid": str(compid), "msgid": str(mid)})
        return _Decoded(cid, list(cls.fieldnames))

    # ---- vehicles and their viewer channels ---------------------------------------------
    def _emit(self, topic: str, kind: Any, t_ns: int, msg: Any) -> None:
        """One viewer message: `kind` is a foxglove-sdk message class (protobuf, its official schema) or the
        title of one of logs.viewer's JSON schemas."""
        cid = self._viewer_channels.get(topic)
        if cid is None:
            if isinstance(kind, str):
                sid = self._schema(kind, "jsonschema", schema_bytes(JSON_SCHEMAS[kind]))
                cid = self._channel(topic, "json", sid, {"derived_from": self._source()})
            else:
                schema = kind.get_schema()
                sid = self._schema(schema.name, schema.encoding, bytes(schema.data))
                cid = self._channel(topic, "protobuf", sid, {"derived_from": self._source()})
            self._viewer_channels[topic] = cid
        data = to_json(msg) if isinstance(kind, str) else msg.encode()
        self._out.add_message(cid, t_ns, data, self._pub, self._pub)

    def _source(self) -> str:
        return "mavlink" if self.derive else "vehicle state"

    def viewer(self, sysid: int | None = None) -> Viewer:
        """The viewer channels of one vehicle (the first one gets the plain /vehicle/* names and base_link).
        Call its methods under `with recorder.locked():`."""
        if sysid is None and self._primary is not None:
            return self._primary
        key = sysid if sysid is not None else -1
        v = self._viewers.get(key)
        if v is None:
            primary = self._primary is None
            arm = float(self._vehicle.get("arm_m", 0.0)) or None
            v = Viewer(self._emit, Names.of(key, primary), **({"arm_m": arm} if arm else {}))
            self._viewers[key] = v
            if primary:
                self._primary = v
                if self._route is not None:
                    points, name, home = self._route
                    if home is not None:
                        v.set_home(*home)
                    v.set_route(points, name, self._pub or self.clock.now_ns())
            elif self._primary is not None and self._primary.origin is not None:
                v.origin = self._primary.origin
        return v

    def locked(self) -> threading.Lock:
        return self._lock

    def _identify(self, m: Any) -> None:
        sysid = m.get_srcSystem()
        if self.derive and sysid not in self._viewers:
            self.viewer(sysid)
        if self._vehicle_sysid is None:
            self._vehicle_sysid = sysid
            self._vehicle.update(sysid=str(sysid), compid=str(m.get_srcComponent()),
                                 autopilot=_enum_name("MAV_AUTOPILOT", m.autopilot),
                                 type=_enum_name("MAV_TYPE", m.type))
            self._write_vehicle_locked()

    def _write_vehicle_locked(self) -> None:
        """The `vehicle` record as soon as something new is known, flushed: a killed log names its vehicle.
        Readers take the last record of a name."""
        if self._w is not None and self._vehicle and self._vehicle != self._vehicle_written:
            self._w.add_metadata("vehicle", dict(self._vehicle))
            self._vehicle_written = dict(self._vehicle)
            self._file.flush()

    def _on_autopilot_version(self, m: Any) -> None:
        v = m.flight_sw_version
        self._vehicle.update(firmware=f"{v >> 24 & 255}.{v >> 16 & 255}.{v >> 8 & 255}", uid=str(m.uid),
                             capabilities=str(m.capabilities), board=str(m.board_version))
        self._write_vehicle_locked()

    def _on_heartbeat(self, v: Viewer, m: Any, t: int) -> None:
        if m.type in NOT_VEHICLES:
            return
        v.status(t, mode=mode_name(m), armed=bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED))

    def _on_global_position(self, v: Viewer, m: Any, t: int) -> None:
        v.fix(t, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, (m.vx * 0.01, m.vy * 0.01, m.vz * 0.01),
              math.radians(m.hdg * 0.01) if m.hdg != 65535 else None)

    def _on_local_position(self, v: Viewer, m: Any, t: int) -> None:
        v.position_ned(t, m.x, m.y, m.z, (m.vx, m.vy, m.vz))

    def _on_attitude(self, v: Viewer, m: Any, t: int) -> None:
        v.attitude_ned(t, euler_to_quat(m.roll, m.pitch, m.yaw))

    def _on_attitude_quaternion(self, v: Viewer, m: Any, t: int) -> None:
        v.q_ned = (m.q1, m.q2, m.q3, m.q4)

    def _on_statustext(self, v: Viewer, m: Any, t: int) -> None:
        v.text(t, LOG_LEVEL[m.severity & 7], m.text, f"mavlink/{m.get_srcSystem()}/{m.get_srcComponent()}")

    def _on_mission_current(self, v: Viewer, m: Any, t: int) -> None:
        v.status(t, mission_seq=m.seq)

    def _on_item_reached(self, v: Viewer, m: Any, t: int) -> None:
        v.text(t, LOG_LEVEL[mav.MAV_SEVERITY_INFO], f"Mission item {m.seq} reached", "mission")

    def _on_extended_sys_state(self, v: Viewer, m: Any, t: int) -> None:
        v.status(t, landed_state=LANDED_STATE.get(m.landed_state, str(m.landed_state)))

    def _on_home_position(self, v: Viewer, m: Any, t: int) -> None:
        home = (m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)
        if v.home != home:
            v.set_home(*home, origin=None if v is self._primary else
                       (self._primary.origin if self._primary else None))

    def _on_nav_controller_output(self, v: Viewer, m: Any, t: int) -> None:
        v.setpoint(t, {"roll_sp_deg": m.nav_roll, "pitch_sp_deg": m.nav_pitch, "bearing_sp_deg": m.nav_bearing,
                       "target_bearing_deg": m.target_bearing, "wp_dist_m": m.wp_dist, "alt_error_m": m.alt_error,
                       "xtrack_error_m": m.xtrack_error})

    def _on_position_target(self, v: Viewer, m: Any, t: int) -> None:
        v.setpoint(t, {"north_sp_m": m.x, "east_sp_m": m.y, "up_sp_m": -m.z, "vn_sp_m_s": m.vx,
                       "ve_sp_m_s": m.vy, "vup_sp_m_s": -m.vz, "yaw_sp_deg": math.degrees(m.yaw)})

    # ---- metadata, attachments, internal channels ---------------------------------------
    def write_metadata(self, name: str, data: dict[str, Any]) -> None:
        with self._lock:
            if self._w is not None:
                self._w.add_metadata(name, {str(k): str(v) for k, v in data.items()})
                self._file.flush()

    def set_vehicle(self, **info: Any) -> None:
        """Vehicle facts the recorder cannot see on the link (e.g. battery_capacity_j, vehicle file name);
        merged with what HEARTBEAT and AUTOPILOT_VERSION say, written at once (and again when more is known)."""
        with self._lock:
            self._vehicle.update({k: str(v) for k, v in info.items()})
            self._write_vehicle_locked()

    def attach_mission(self, plan_text: str, name: str = "mission.plan", t_ns: int | None = None) -> None:
        """The mission as uploaded, in QGC .plan JSON: an attachment, a `mission` record, the route on the map
        and in 3D."""
        items = plan.plan_items(plan_text)
        home = plan.planned_home(plan_text)
        route = [(it.lat, it.lon, it.z if it.frame in plan.RELATIVE_FRAMES or home is None else it.z - home[2])
                 for it in items if it.has_position]
        with self._lock:
            t = self.vclock.stamp((-1, -1), None, self.clock.now_ns()) if t_ns is None else t_ns
            self._pub = self.clock.now_ns()
            if self._w is not None:
                self._w.add_attachment(t, t, name, "application/json", plan_text.encode())
                self._w.add_metadata("mission", {"name": name, "item_count": str(len(items)),
                                                 "uploaded_at_ns": str(t), "plan_attachment": name})
            self._route = (route, name, home)
            if self._primary is not None:
                if home is not None and self._primary.home is None:
                    self._primary.set_home(*home)
                self._primary.set_route(route, name, t)
            elif not self.derive or self.side == "vehicle":
                self.viewer()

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
            if self._w is not None:
                self._w.add_metadata("parameters", record)
                self._w.add_attachment(t_ns, t_ns, "parameters.params", "text/plain",
                                       ("\n".join(lines) + "\n").encode())
            self._params_written = True

    def write_report(self, report: dict[str, Any]) -> None:
        """The mission report (as `vfc fly --json` prints it); `log info` shows its verdicts."""
        self.write_metadata("report", {"json": json.dumps(_finite(report))})

    def write_internal(self, topic: str, t_ns: int, values: dict[str, Any]) -> None:
        """One message on an internal channel of the vehicle side (true state, set-points, motors, power,
        load) at vehicle time t_ns; its JSON Schema is inferred from the first message. See logs.topics for
        the names plots read."""
        with self._lock:
            if self._closed:
                return
            cid = self._internal.get(topic)
            if cid is None:
                title = topic.strip("/").replace("/", ".")
                sid = self._schema(title, "jsonschema", schema_bytes(internal_json_schema(title, values)))
                cid = self._internal[topic] = self._channel(topic, "json", sid, {"source": "vehicle"})
            pub = self.clock.now_ns()
            self._out.add_message(cid, t_ns, to_json(values), pub, pub)

    # ---- flushing and closing -----------------------------------------------------------
    def _flush_locked(self) -> None:
        if self._w is not None:
            self._w.flush()  # closes the chunk in progress and flushes the file object

    def flush(self) -> None:
        with self._lock:
            if not self._closed:
                self._flush_locked()

    def close_old_chunk(self, max_age_ns: int, now_ns: int | None = None) -> bool:
        """Close (and flush) the chunk in progress if it has been open max_age_ns; True if it did. The flush
        thread calls this every FLUSH_CHECK_S; a benchmark replaying a live flight calls it with its own now."""
        with self._lock:
            now = self.clock.now_ns() if now_ns is None else now_ns
            if not self._closed and self._w is not None and self._w.chunk_age_ns(now) >= max_age_ns:
                self._flush_locked()
                return True
        return False

    def _flush_loop(self, max_age_s: float) -> None:
        max_age = int(max_age_s * 1e9)
        while not self._stop.wait(FLUSH_CHECK_S):
            self.close_old_chunk(max_age)

    def close(self) -> None:
        """Write the vehicle and parameter records, the summary and the footer; then, if the live recording
        closed small chunks, re-chunk the file into chunk_size chunks (atomically: a crash meanwhile leaves the
        finished file as it was)."""
        if self._closed:
            return
        self._stop.set()
        if self._flusher is not None:
            self._flusher.join()
        if self._params and not self._params_written:
            self.write_parameters(self._params)
        with self._lock:
            self._write_vehicle_locked()
            sync = self.vclock.summary()
            if self._w is not None and sync:
                self._w.add_metadata("time_sync", sync)
            if self._w is not None:
                self._w.finish()
                self._file.close()
                if self._w.chunk_count > 1 and self._w.small_chunks > self._w.chunk_count // 4:
                    tmp = self.path.with_name(self.path.name + ".rechunk")
                    try:
                        rechunk(str(self.path), str(tmp), self._chunk_size)
                        os.replace(tmp, self.path)
                    except OSError:
                        tmp.unlink(missing_ok=True)  # the live-chunked file stays, complete and valid
            self._closed = True

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def mode_name(m: Any) -> str:
    """The flight mode of a HEARTBEAT by name: PX4's as QGC shows them, else pymavlink's names."""
    if m.autopilot == mav.MAV_AUTOPILOT_PX4:
        from ground.px4 import mode_name as px4_mode
        return px4_mode(m.custom_mode)
    from pymavlink import mavutil
    return mavutil.mode_string_v10(m)
