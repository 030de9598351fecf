"""The ground station: one MAVLink connection, every vehicle's latest telemetry, and the protocols.

Single-threaded on purpose: every call pumps the connection while it waits, so
telemetry, the GCS heartbeat and the protocol exchanges share one ordered
stream and a recorder sees every frame in the order it crossed the socket. It
speaks plain MAVLink 2 as QGroundControl does and knows nothing of vfc: it
works the same against PX4 SITL.
"""

from __future__ import annotations

import math
import os
import socket
import struct
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from vfc.link.connection import RECV_BUFFER_BYTES, UNSIGNED_ALLOWED, Signing  # noqa: E402

from . import px4  # noqa: E402
from .missionfile import MissionItem  # noqa: E402

mav = mavutil.mavlink

GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER, as QGC
AUTOPILOT_COMPID = 1


class GroundError(Exception):
    """A one-line, user-facing error."""

    exit_code = 1


class LinkTimeout(GroundError):
    exit_code = 4


class VehicleRefused(GroundError):
    exit_code = 3


def enum_name(enum: str, value: int) -> str:
    entry = mav.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}({value})"


@dataclass
class VehicleState:
    """The latest of everything one vehicle (sysid, autopilot component) sent."""

    sysid: int
    compid: int = AUTOPILOT_COMPID
    last_heartbeat: float = 0.0
    armed: bool = False
    custom_mode: int = 0
    base_mode: int = 0
    system_status: int = 0
    autopilot: int = 0
    vehicle_type: int = 0
    messages: dict = field(default_factory=dict)
    statustext: deque = field(default_factory=lambda: deque(maxlen=200))
    reached: list = field(default_factory=list)  # (monotonic time, seq)
    current_seq: int = -1
    mission_state: int = 0
    landed_state: int = 0
    home: tuple[float, float, float] | None = None
    counts: dict = field(default_factory=dict)  # message name -> count since connect
    window: deque = field(default_factory=lambda: deque(maxlen=5000))  # receive times, for msgs/s
    chunks: dict = field(default_factory=dict)  # STATUSTEXT id -> {chunk_seq: text}
    signed: bool = False  # its frames carry a MAVLink 2 signature (it will ignore unsigned commands)

    @property
    def mode(self) -> str:
        return px4.mode_name(self.custom_mode) if self.autopilot == mav.MAV_AUTOPILOT_PX4 else str(self.custom_mode)

    def rate(self, now: float, span: float = 2.0) -> float:
        """Messages per second over the last `span` seconds."""
        n = sum(1 for t in self.window if now - t <= span)
        return n / span

    def last(self, name: str):
        return self.messages.get(name)


FrameHook = Callable[[str, bytes, float], None]  # (direction "rx"/"tx", raw frame bytes, wall time)


class Station:
    def __init__(self, url: str = "udpin:0.0.0.0:14550", sysid: int = GCS_SYSID, compid: int = GCS_COMPID,
                 on_frame: FrameHook | None = None, heartbeat_hz: float = 1.0, signing_key: bytes | None = None):
        self.url = url
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                                   autoreconnect=True)
        except (OSError, ValueError) as exc:
            raise GroundError(f"{url}: cannot open the connection: {exc}") from None
        self.conn.mav.robust_parsing = True
        sock = getattr(self.conn, "port", None)  # a UDP connection's socket: room for a burst of telemetry
        if hasattr(sock, "setsockopt"):
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
            except OSError:
                pass
        self.signing = Signing(signing_key) if signing_key is not None else None
        if self.signing is not None:
            self.signing.install(self.conn.mav, 0, lambda _mav, msg_id: msg_id in UNSIGNED_ALLOWED)
        self.vehicles: dict[int, VehicleState] = {}
        self.on_frame = on_frame
        self.heartbeat_period = 1.0 / heartbeat_hz if heartbeat_hz > 0 else math.inf
        self._next_heartbeat = 0.0
        self._listeners: list[Callable] = []

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> "Station":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- the wire ---------------------------------------------------------------------------
    def send(self, msg) -> None:
        """Send one message (and show its bytes to the recorder)."""
        if self.signing is not None:
            self.conn.mav.signing.timestamp = self.signing.next_timestamp()
        buf = msg.pack(self.conn.mav)
        self.conn.write(buf)
        self.conn.mav.seq = (self.conn.mav.seq + 1) % 256
        if self.on_frame is not None:
            self.on_frame("tx", bytes(buf), time.time())

    def pump(self, timeout: float = 0.0, max_messages: int = 1000) -> int:
        """Read what has arrived (waiting up to `timeout` for the first), update the state."""
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + self.heartbeat_period
            self.send(self.conn.mav.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID,
                                                     mav.MAV_MODE_MANUAL_ARMED, 0, mav.MAV_STATE_ACTIVE))
        n = 0
        deadline = now + timeout
        while n < max_messages:
            remaining = deadline - time.monotonic()
            msg = self.conn.recv_match(blocking=remaining > 0 and n == 0, timeout=max(remaining, 0.0))
            if msg is None:
                break
            n += 1
            self._handle(msg)
        return n

    def subscribe(self, listener: Callable) -> Callable[[], None]:
        """Call listener(vehicle_state, msg) for every message from a vehicle; returns the unsubscribe."""
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener)

    def listen(self, seconds: float) -> int:
        """Pump for `seconds` (pump() returns as soon as the first batch has arrived)."""
        end = time.monotonic() + seconds
        n = 0
        while time.monotonic() < end:
            n += self.pump(min(0.05, end - time.monotonic()))
        return n

    def _handle(self, msg) -> None:
        name = msg.get_type()
        if name == "BAD_DATA":
            return
        if self.on_frame is not None:
            self.on_frame("rx", bytes(msg.get_msgbuf()), time.time())
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if name == "HEARTBEAT" and msg.type in (mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER):
            return
        if src not in self.vehicles:
            if name != "HEARTBEAT" or comp != AUTOPILOT_COMPID:
                return
            self.vehicles[src] = VehicleState(src, comp)
        v = self.vehicles[src]
        now = time.monotonic()
        if not v.signed:
            buf = msg.get_msgbuf()
            v.signed = bool(buf) and buf[0] == 0xFD and bool(buf[2] & 0x01)
        v.messages[name] = msg
        v.counts[name] = v.counts.get(name, 0) + 1
        v.window.append(now)
        if name == "HEARTBEAT" and comp == v.compid:
            v.last_heartbeat = now
            v.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            v.custom_mode, v.base_mode = msg.custom_mode, msg.base_mode
            v.system_status, v.autopilot, v.vehicle_type = msg.system_status, msg.autopilot, msg.type
        elif name == "STATUSTEXT":
            text = self._statustext(v, msg)
            if text is not None:
                v.statustext.append((now, msg.severity, text))
        elif name == "MISSION_ITEM_REACHED":
            v.reached.append((now, msg.seq))
        elif name == "MISSION_CURRENT":
            v.current_seq = msg.seq
            v.mission_state = getattr(msg, "mission_state", 0)
        elif name == "EXTENDED_SYS_STATE":
            v.landed_state = msg.landed_state
        elif name == "HOME_POSITION":
            v.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        for listener in self._listeners:
            listener(v, msg)

    def _statustext(self, v: VehicleState, msg) -> str | None:
        """The whole text, reassembling MAVLink 2 chunks (same id, chunk_seq 0, 1, ...; a chunk
        shorter than 50 characters ends the text); None while a text is incomplete."""
        chunk_id = getattr(msg, "id", 0)
        if not chunk_id:
            return msg.text
        parts = v.chunks.setdefault(chunk_id, {})
        parts[getattr(msg, "chunk_seq", 0)] = msg.text
        if len(msg.text) < 50:
            text = "".join(parts[k] for k in sorted(parts))
            del v.chunks[chunk_id]
            return text
        return None

    def request_rates(self, rates_hz: dict[str, float], sysid: int | None = None) -> None:
        """SET_MESSAGE_INTERVAL for each message name (as QGC and MAVSDK do for what they plot)."""
        for name, hz in rates_hz.items():
            msg_id = getattr(mav, f"MAVLINK_MSG_ID_{name}")
            self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 1e6 / hz), sysid)

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkTimeout(f"{what}: no answer within {timeout:g} s on {self.url} "
                                  f"(is the vehicle running and sending to this address?)")
            self.pump(min(left, 0.05))

    def wait_vehicle(self, timeout: float = 10.0, sysid: int | None = None) -> VehicleState:
        """The first vehicle whose heartbeat arrives (or the one with `sysid`)."""
        self.wait_for(lambda: (sysid in self.vehicles) if sysid else bool(self.vehicles), timeout,
                      "waiting for a vehicle heartbeat")
        return self.vehicles[sysid] if sysid else next(iter(self.vehicles.values()))

    def vehicle(self, sysid: int | None = None) -> VehicleState:
        if sysid is not None:
            if sysid not in self.vehicles:
                return self.wait_vehicle(sysid=sysid)
            return self.vehicles[sysid]
        return self.wait_vehicle() if not self.vehicles else next(iter(self.vehicles.values()))

    def _expect(self, v: VehicleState, name: str | tuple[str, ...], match: Callable, timeout: float):
        """Pump until a message of `name` (or one of the names) from v satisfies match(msg); None on timeout."""
        names = (name,) if isinstance(name, str) else name
        found = []

        def listener(src, msg):
            if not found and src is v and msg.get_type() in names and match(msg):
                found.append(msg)

        self._listeners.append(listener)
        try:
            deadline = time.monotonic() + timeout
            while not found and time.monotonic() < deadline:
                self.pump(min(0.05, max(deadline - time.monotonic(), 0.0)))
        finally:
            self._listeners.remove(listener)
        return found[0] if found else None

    def _recent_text(self, v: VehicleState, since: float) -> str:
        texts = [t for (ts, sev, t) in v.statustext if ts >= since and sev <= mav.MAV_SEVERITY_WARNING]
        return texts[-1] if texts else ""

    # ---- commands (MAVLink command protocol) -----------------------------------------------
    def command(self, command: int, params=(0, 0, 0, 0, 0, 0, 0), sysid: int | None = None,
                timeout: float = 1.0, retries: int = 3, use_int: bool = False,
                frame: int = mav.MAV_FRAME_GLOBAL) -> int:
        """Send a command until it is acknowledged; raise VehicleRefused unless ACCEPTED.

        Resends carry `confirmation` 1, 2, ... as the spec says; IN_PROGRESS extends the
        wait without resending.
        """
        v = self.vehicle(sysid)
        p = [float(x) if x is not None else math.nan for x in params] + [0.0] * (7 - len(params))
        name = enum_name("MAV_CMD", command)
        started = time.monotonic()
        for attempt in range(retries + 1):
            if use_int:
                msg = self.conn.mav.command_int_encode(v.sysid, v.compid, frame, command, 0, 0, p[0], p[1], p[2],
                                                       p[3], int(p[4]), int(p[5]), p[6])
            else:
                msg = self.conn.mav.command_long_encode(v.sysid, v.compid, command, attempt, *p)
            self.send(msg)
            ack = self._expect(v, "COMMAND_ACK", lambda m: m.command == command, timeout)
            while ack is not None and ack.result == mav.MAV_RESULT_IN_PROGRESS:
                ack = self._expect(v, "COMMAND_ACK", lambda m: m.command == command, max(timeout, 5.0))
            if ack is None:
                continue
            if ack.result == mav.MAV_RESULT_ACCEPTED:
                return ack.result
            reason = self._recent_text(v, started)
            raise VehicleRefused(f"{name}: {enum_name('MAV_RESULT', ack.result)}" + (f": {reason}" if reason else ""))
        raise LinkTimeout(f"{name}: no COMMAND_ACK after {retries + 1} tries ({timeout:g} s each) on {self.url}")

    def arm(self, force: bool = False, sysid: int | None = None) -> None:
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, (1, 21196 if force else 0), sysid)

    def disarm(self, force: bool = False, sysid: int | None = None) -> None:
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196 if force else 0), sysid)

    def set_mode(self, name: str, sysid: int | None = None) -> None:
        main, sub = px4.mode_numbers(name)
        self.command(mav.MAV_CMD_DO_SET_MODE, (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub), sysid)

    def home(self, sysid: int | None = None, timeout: float = 3.0) -> tuple[float, float, float]:
        v = self.vehicle(sysid)
        if v.home is None:
            self.command(mav.MAV_CMD_REQUEST_MESSAGE, (mav.MAVLINK_MSG_ID_HOME_POSITION,), sysid)
            self.wait_for(lambda: v.home is not None, timeout, "HOME_POSITION")
        return v.home

    def takeoff(self, altitude: float | None = None, sysid: int | None = None) -> None:
        """Take off to `altitude` m above home (None: the vehicle's MIS_TAKEOFF_ALT)."""
        amsl = math.nan if altitude is None else self.home(sysid)[2] + altitude
        self.command(mav.MAV_CMD_NAV_TAKEOFF, (-1, 0, 0, math.nan, math.nan, math.nan, amsl), sysid)

    def land(self, sysid: int | None = None) -> None:
        self.command(mav.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan), sysid)

    def rtl(self, sysid: int | None = None) -> None:
        self.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, (), sysid)

    def hold(self, sysid: int | None = None) -> None:
        self.set_mode("Hold", sysid)

    def goto(self, lat: float, lon: float, altitude: float, sysid: int | None = None) -> None:
        """Fly to lat/lon (deg) at `altitude` m above home and hold there (DO_REPOSITION)."""
        amsl = self.home(sysid)[2] + altitude
        self.command(mav.MAV_CMD_DO_REPOSITION, (-1, mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.nan,
                                                 round(lat * 1e7), round(lon * 1e7), amsl), sysid, use_int=True)

    def mission_start(self, sysid: int | None = None) -> None:
        self.command(mav.MAV_CMD_MISSION_START, (0, 0), sysid)

    # ---- parameters (MAVLink parameter protocol) ---------------------------------------------
    def param_list(self, sysid: int | None = None, timeout: float = 20.0) -> dict[str, tuple[float, int]]:
        """Every parameter as name -> (value, MAV_PARAM_TYPE); missing indices re-read by index."""
        v = self.vehicle(sysid)
        got: dict[int, tuple[str, float, int]] = {}
        total = [None]

        def listener(src, msg):
            if src is v and msg.get_type() == "PARAM_VALUE":
                total[0] = msg.param_count
                got[msg.param_index] = (msg.param_id, decode_param(msg.param_value, msg.param_type), msg.param_type)

        self._listeners.append(listener)
        try:
            self.send(self.conn.mav.param_request_list_encode(v.sysid, v.compid))
            deadline = time.monotonic() + timeout
            last = len(got)
            quiet = time.monotonic()
            while total[0] is None or len(got) < total[0]:
                if time.monotonic() > deadline:
                    raise LinkTimeout(f"parameter list: {len(got)} of {total[0] or '?'} after {timeout:g} s")
                self.pump(0.05)
                if len(got) != last:
                    last, quiet = len(got), time.monotonic()
                elif total[0] is not None and time.monotonic() - quiet > 0.5:
                    for index in [i for i in range(total[0]) if i not in got][:20]:
                        self.send(self.conn.mav.param_request_read_encode(v.sysid, v.compid, b"", index))
                    quiet = time.monotonic()
        finally:
            self._listeners.remove(listener)
        return {name: (value, ptype) for name, value, ptype in got.values()}

    def param_get(self, name: str, sysid: int | None = None, timeout: float = 1.0, retries: int = 3):
        v = self.vehicle(sysid)
        for _ in range(retries + 1):
            self.send(self.conn.mav.param_request_read_encode(v.sysid, v.compid, name.encode(), -1))
            msg = self._expect(v, "PARAM_VALUE", lambda m: m.param_id == name, timeout)
            if msg is not None:
                return decode_param(msg.param_value, msg.param_type), msg.param_type
        raise LinkTimeout(f"{name}: no PARAM_VALUE after {retries + 1} tries on {self.url}")

    def param_set(self, name: str, value: float, sysid: int | None = None, timeout: float = 1.0,
                  retries: int = 3) -> float:
        """Set and confirm; a vehicle that keeps another value raises VehicleRefused."""
        v = self.vehicle(sysid)
        _, ptype = self.param_get(name, sysid)
        if ptype in INT_TYPES and not float(value).is_integer():
            raise GroundError(f"{name}: {value} is not an integer")
        for _ in range(retries + 1):
            self.send(self.conn.mav.param_set_encode(v.sysid, v.compid, name.encode(), encode_param(value, ptype),
                                                     ptype))
            msg = self._expect(v, "PARAM_VALUE", lambda m: m.param_id == name, timeout)
            if msg is None:
                continue
            got = decode_param(msg.param_value, msg.param_type)
            if not _same(got, value, ptype):
                reason = self._recent_text(v, time.monotonic() - timeout - 0.5)
                raise VehicleRefused(f"{name}: the vehicle kept {got:g}" + (f": {reason}" if reason else ""))
            return got
        raise LinkTimeout(f"{name}: no PARAM_VALUE echo after {retries + 1} tries on {self.url}")

    # ---- missions (MAVLink mission protocol) --------------------------------------------------
    def mission_upload(self, items: list[MissionItem], mission_type: int = 0, sysid: int | None = None,
                       timeout: float = 1.5, retries: int = 5) -> None:
        v = self.vehicle(sysid)
        count = len(items)
        last = self.conn.mav.mission_count_encode(v.sysid, v.compid, count, mission_type)
        self.send(last)
        tries = 0
        last_seq = -1
        while True:
            msg = self._mission_reply(v, mission_type, timeout)
            if msg is None:
                tries += 1
                if tries > retries:
                    raise LinkTimeout(f"mission upload: no answer after item {last_seq} ({retries} retries) "
                                      f"on {self.url}")
                self.send(last)
                continue
            tries = 0
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mav.MAV_MISSION_ACCEPTED:
                    return
                reason = self._recent_text(v, time.monotonic() - 2.0)
                where = f"item {last_seq}" if last_seq >= 0 else "mission"
                raise VehicleRefused(f"mission upload refused at {where}: {enum_name('MAV_MISSION_RESULT', msg.type)}"
                                     + (f": {reason}" if reason else ""))
            seq = msg.seq
            if not 0 <= seq < count:
                continue
            it = items[seq]
            x, y = it.to_int_fields()
            last = self.conn.mav.mission_item_int_encode(v.sysid, v.compid, seq, it.frame, it.command,
                                                         1 if seq == 0 else 0, it.autocontinue, it.param1,
                                                         it.param2, it.param3, it.param4, x, y, it.z, mission_type)
            last_seq = seq
            self.send(last)

    def _mission_reply(self, v: VehicleState, mission_type: int, timeout: float):
        return self._expect(v, ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"),
                            lambda m: getattr(m, "mission_type", mav.MAV_MISSION_TYPE_MISSION) == mission_type, timeout)

    def mission_download(self, mission_type: int = 0, sysid: int | None = None, timeout: float = 1.5,
                         retries: int = 5) -> list[MissionItem]:
        v = self.vehicle(sysid)
        count_msg = None
        for _ in range(retries + 1):
            self.send(self.conn.mav.mission_request_list_encode(v.sysid, v.compid, mission_type))
            count_msg = self._expect(v, "MISSION_COUNT", lambda m: getattr(m, "mission_type", mav.MAV_MISSION_TYPE_MISSION) == mission_type,
                                     timeout)
            if count_msg is not None:
                break
        if count_msg is None:
            raise LinkTimeout(f"mission download: no MISSION_COUNT after {retries + 1} tries on {self.url}")
        items: list[MissionItem] = []
        for seq in range(count_msg.count):
            msg = None
            for _ in range(retries + 1):
                self.send(self.conn.mav.mission_request_int_encode(v.sysid, v.compid, seq, mission_type))
                msg = self._expect(v, "MISSION_ITEM_INT", lambda m, s=seq: m.seq == s and
                                   getattr(m, "mission_type", mav.MAV_MISSION_TYPE_MISSION) == mission_type, timeout)
                if msg is not None:
                    break
            if msg is None:
                raise LinkTimeout(f"mission download: item {seq} not received after {retries + 1} tries")
            items.append(MissionItem.from_message(msg))
        self.send(self.conn.mav.mission_ack_encode(v.sysid, v.compid, mav.MAV_MISSION_ACCEPTED, mission_type))
        return items

    def mission_clear(self, mission_type: int = 0, sysid: int | None = None, timeout: float = 1.5,
                      retries: int = 3) -> None:
        v = self.vehicle(sysid)
        for _ in range(retries + 1):
            self.send(self.conn.mav.mission_clear_all_encode(v.sysid, v.compid, mission_type))
            ack = self._expect(v, "MISSION_ACK", lambda m: getattr(m, "mission_type", mav.MAV_MISSION_TYPE_MISSION) == mission_type, timeout)
            if ack is None:
                continue
            if ack.type != mav.MAV_MISSION_ACCEPTED:
                raise VehicleRefused(f"mission clear: {enum_name('MAV_MISSION_RESULT', ack.type)}")
            return
        raise LinkTimeout(f"mission clear: no MISSION_ACK after {retries + 1} tries on {self.url}")


INT_TYPES = {mav.MAV_PARAM_TYPE_INT8, mav.MAV_PARAM_TYPE_UINT8, mav.MAV_PARAM_TYPE_INT16,
             mav.MAV_PARAM_TYPE_UINT16, mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_UINT32}


def encode_param(value: float, ptype: int) -> float:
    """PX4's byte-wise encoding: an INT32's four bytes carried in the float field."""
    if ptype == mav.MAV_PARAM_TYPE_INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    if ptype == mav.MAV_PARAM_TYPE_UINT32:
        return struct.unpack("<f", struct.pack("<I", int(value)))[0]
    return float(value)


def decode_param(value: float, ptype: int) -> float:
    if ptype == mav.MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    if ptype == mav.MAV_PARAM_TYPE_UINT32:
        return float(struct.unpack("<I", struct.pack("<f", value))[0])
    return float(value)


def _same(a: float, b: float, ptype: int) -> bool:
    if ptype in INT_TYPES:
        return int(a) == int(b)
    return a == struct.unpack("<f", struct.pack("<f", b))[0]
