"""Replay a log over UDP as if the vehicle were live, and answer a ground station's connect handshake.

The vehicle's recorded frames are sent byte-exact, one per datagram, on an absolute schedule on
time.monotonic (due = start + (t - t0) / speed), so lateness never accumulates; late frames go at once.
t is the recorded wall schedule (publish_time, when each frame arrived) by default, or the vehicle's clock
(log_time) with `vehicle_time=True`: a flight recorded at 5x then replays at its own pace at speed 1. The window is preloaded, so no chunk is decompressed while sending. Requests arriving on the same
socket are answered from the recording (QGC's sequence, /work/shared/reference/qgc.md §2 and §5):
REQUEST_MESSAGE / REQUEST_AUTOPILOT_CAPABILITIES / REQUEST_PROTOCOL_VERSION with a COMMAND_ACK and the
message, PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET from the recorded PARAM_VALUEs (or the
`parameters` record), MISSION_REQUEST_LIST / MISSION_REQUEST_INT from the mission (the plan attachment or
the recorded MISSION_ITEM_INTs); any other command gets MAV_RESULT_UNSUPPORTED.
"""

from __future__ import annotations

import math
import os
import select
import socket
import statistics
import struct
import time
from dataclasses import dataclass, field
from typing import Any

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mav

from . import params as param_codec
from . import plan
from .reader import Frame, LogError, LogReader

CAPABILITIES = 57373  # MISSION_FLOAT|MISSION_INT|COMMAND_INT|PARAM_ENCODE_BYTEWISE|MAVLINK2|FENCE|RALLY
FLIGHT_SW_VERSION = 0x010F00FF  # 1.15.0 official: QGC's PX4 plugin refuses anything below 1.4.1
PROTOCOL_VERSION_ID = 300


def parse_target(url: str) -> tuple[str, int]:
    """udpout:HOST:PORT, udp:HOST:PORT or HOST:PORT -> (host, port)."""
    text = url.split(":", 1)[1] if url.startswith(("udpout:", "udp:")) else url
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--to: expected udpout:HOST:PORT, got {url!r}")
    return host or "127.0.0.1", int(port)


@dataclass
class ReplayStats:
    sent: int = 0
    lateness_s: list[float] = field(default_factory=list)  # send time minus due time, per frame
    answered: dict[str, int] = field(default_factory=dict)

    def _pct(self, q: float) -> float:
        xs = sorted(abs(x) for x in self.lateness_s)
        return xs[min(len(xs) - 1, int(q * len(xs)))] * 1e3 if xs else 0.0

    @property
    def median_ms(self) -> float:
        return statistics.median(abs(x) for x in self.lateness_s) * 1e3 if self.lateness_s else 0.0

    @property
    def p99_ms(self) -> float:
        return self._pct(0.99)


class _ProtocolVersion(mav.MAVLink_message):
    """PROTOCOL_VERSION (300) = MAVLink 2, which pymavlink 2.4.50's common dialect lacks; without it QGC
    stable falls back to MAVLink 1."""

    def __init__(self) -> None:
        mav.MAVLink_message.__init__(self, 300, "PROTOCOL_VERSION")

    def pack(self, mavobj: mav.MAVLink, force_mavlink1: bool = False) -> bytes:
        return self._pack(mavobj, 217, struct.pack("<HHH16x", 200, 100, 200))


class Responder:
    """What the recording knows about the vehicle, as answers to a ground station's requests."""

    def __init__(self, reader: LogReader):
        vehicle = reader.metadata.get("vehicle", {})
        beats = reader.vehicle_messages("HEARTBEAT")
        self.sysid = int(vehicle.get("sysid", 1))
        self.compid = int(vehicle.get("compid", 1))
        self.mav = mav.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self.autopilot_version = self._autopilot_version(reader)
        self.params = self._params(reader)
        self.mission = self._mission(reader)
        self.beat = beats[0][1] if beats else None

    @staticmethod
    def _autopilot_version(reader: LogReader) -> dict[str, Any]:
        recorded = reader.vehicle_messages("AUTOPILOT_VERSION")
        if recorded:
            return recorded[-1][1]
        return {"capabilities": CAPABILITIES, "flight_sw_version": FLIGHT_SW_VERSION, "middleware_sw_version": 0,
                "os_sw_version": 0, "board_version": 0, "flight_custom_version": [0] * 8,
                "middleware_custom_version": [0] * 8, "os_custom_version": [0] * 8, "vendor_id": 0,
                "product_id": 0, "uid": 0x5646430000000001, "uid2": [0] * 18}

    @staticmethod
    def _params(reader: LogReader) -> list[tuple[str, float, int]]:
        """(name, wire value, type) in index order."""
        table: dict[str, tuple[float, int]] = {}
        index: dict[str, int] = {}
        for _, m in reader.vehicle_messages("PARAM_VALUE"):
            table[m["param_id"]] = (m["param_value"] if m["param_value"] is not None else math.nan, m["param_type"])
            if m["param_index"] != 65535:
                index.setdefault(m["param_id"], m["param_index"])
        if not table:
            for name, text in reader.metadata.get("parameters", {}).items():
                value, _, ptype = text.rpartition(":")
                table[name] = (param_codec.encode(float(value) if int(ptype) >= 9 else int(value), int(ptype)),
                               int(ptype))
        names = sorted(table, key=lambda n: (index.get(n, 1 << 30), n))
        return [(n, *table[n]) for n in names]

    @staticmethod
    def _mission(reader: LogReader) -> list[dict[str, Any]]:
        """MISSION_ITEM_INT fields per seq."""
        text = reader.attachment("mission.plan")
        if text is not None:
            return [{"seq": it.seq, "frame": it.frame, "command": it.command, "current": int(it.seq == 0),
                     "autocontinue": it.autocontinue, "param1": it.params[0], "param2": it.params[1],
                     "param3": it.params[2], "param4": it.params[3], "x": it.int_xy()[0], "y": it.int_xy()[1],
                     "z": it.z} for it in plan.plan_items(text.decode())]
        items: dict[int, dict[str, Any]] = {}
        for topic in reader.decoded_topics("MISSION_ITEM_INT"):
            for _, m in reader.json_messages(topic):
                if m.get("mission_type", mav.MAV_MISSION_TYPE_MISSION) == mav.MAV_MISSION_TYPE_MISSION:
                    items[m["seq"]] = m
        return [items[s] for s in sorted(items)]

    # ---- answers --------------------------------------------------------------------------
    def _pack(self, msg: mav.MAVLink_message) -> bytes:
        return bytes(msg.pack(self.mav))

    def _av(self) -> bytes:
        a = self.autopilot_version
        return self._pack(mav.MAVLink_autopilot_version_message(
            a["capabilities"], a["flight_sw_version"], a["middleware_sw_version"], a["os_sw_version"],
            a["board_version"], bytes(a["flight_custom_version"]), bytes(a["middleware_custom_version"]),
            bytes(a["os_custom_version"]), a["vendor_id"], a["product_id"], a["uid"], a.get("uid2", [0] * 18)))

    def _pv(self) -> bytes:
        return self._pack(_ProtocolVersion())

    def _ack(self, command: int, result: int, m: Any) -> bytes:
        return self._pack(mav.MAVLink_command_ack_message(command, result, 0, 0, m.get_srcSystem(),
                                                          m.get_srcComponent()))

    def _param(self, i: int) -> bytes:
        name, value, ptype = self.params[i]
        return self._pack(mav.MAVLink_param_value_message(name.encode(), value, ptype, len(self.params), i))

    def _item(self, seq: int, mission_type: int, m: Any) -> bytes:
        it = self.mission[seq]
        p = [math.nan if it[k] is None else it[k] for k in ("param1", "param2", "param3", "param4", "z")]
        return self._pack(mav.MAVLink_mission_item_int_message(
            m.get_srcSystem(), m.get_srcComponent(), seq, it["frame"], it["command"], int(seq == 0),
            it["autocontinue"], p[0], p[1], p[2], p[3], it["x"], it["y"], p[4], mission_type))

    def _for_us(self, m: Any) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def answer(self, m: Any) -> list[bytes]:
        """The frames that answer one incoming message (none for what is not a request to us)."""
        t = m.get_type()
        if not self._for_us(m):
            return []
        if t == "COMMAND_LONG":
            cmd = m.command
            if cmd == mav.MAV_CMD_REQUEST_MESSAGE and int(m.param1) == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION \
                    or cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
                return [self._ack(cmd, mav.MAV_RESULT_ACCEPTED, m), self._av()]
            if cmd == mav.MAV_CMD_REQUEST_MESSAGE and int(m.param1) == PROTOCOL_VERSION_ID \
                    or cmd == mav.MAV_CMD_REQUEST_PROTOCOL_VERSION:
                return [self._ack(cmd, mav.MAV_RESULT_ACCEPTED, m), self._pv()]
            return [self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED, m)]
        if t == "PARAM_REQUEST_LIST":
            return [self._param(i) for i in range(len(self.params))]
        if t in ("PARAM_REQUEST_READ", "PARAM_SET"):
            name = m.param_id
            i = m.param_index if t == "PARAM_REQUEST_READ" and m.param_index >= 0 else \
                next((k for k, p in enumerate(self.params) if p[0] == name), -1)
            return [self._param(i)] if 0 <= i < len(self.params) else []  # a replay is read-only: echo the value
        if t == "MISSION_REQUEST_LIST":
            n = len(self.mission) if m.mission_type == mav.MAV_MISSION_TYPE_MISSION else 0
            return [self._pack(mav.MAVLink_mission_count_message(m.get_srcSystem(), m.get_srcComponent(), n,
                                                                 m.mission_type))]
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if m.mission_type == mav.MAV_MISSION_TYPE_MISSION and 0 <= m.seq < len(self.mission):
                return [self._item(m.seq, mav.MAV_MISSION_TYPE_MISSION, m)]
            return [self._pack(mav.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(),
                                                               mav.MAV_MISSION_INVALID_SEQUENCE, m.mission_type))]
        return []


class Replay:
    """One replay run. `start_s`/`until_s` are seconds of vehicle time from the log's first message."""

    def __init__(self, path: str, to: str = "udpout:127.0.0.1:14550", speed: float = 1.0,
                 start_s: float | None = None, until_s: float | None = None, answer: bool = True,
                 bind: tuple[str, int] = ("0.0.0.0", 0), vehicle_time: bool = False):
        if not speed > 0:
            raise ValueError(f"--speed must be positive, got {speed}")
        self.target = parse_target(to)
        with LogReader(path) as reader:
            t0 = reader.start_ns
            start = None if start_s is None else t0 + int(start_s * 1e9)
            end = None if until_s is None else t0 + int(until_s * 1e9)
            self.frames: list[Frame] = reader.vehicle_frames(start, end, "vehicle" if vehicle_time else "arrival")
            self.responder = Responder(reader) if answer else None
            self.recovered = reader.recovered
        if not self.frames:
            raise LogError(f"{path}: no vehicle frames in the chosen window")
        self.speed = speed
        self.vehicle_time = vehicle_time
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True

    def _serve(self, stats: ReplayStats) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            if self.responder is None:
                continue
            p = self._parser
            p.buf, p.buf_index = bytearray(), 0
            for m in p.parse_buffer(data) or []:
                replies = self.responder.answer(m)
                if replies:
                    stats.answered[m.get_type()] = stats.answered.get(m.get_type(), 0) + 1
                for r in replies:
                    self.sock.sendto(r, addr)

    def run(self, linger_s: float = 0.0) -> ReplayStats:
        """Send the window, answering requests meanwhile; keep answering `linger_s` after the last frame."""
        stats = ReplayStats()
        when = (lambda f: f.log_time) if self.vehicle_time else (lambda f: f.publish_time or f.log_time)
        log0 = when(self.frames[0])
        inv = 0.0 if math.isinf(self.speed) else 1e-9 / self.speed
        wall0 = time.monotonic()
        sock, target = self.sock, self.target
        for f in self.frames:
            due = wall0 + (when(f) - log0) * inv
            while True:
                wait = due - time.monotonic()
                if wait <= 0:
                    break
                if select.select([sock], [], [], wait)[0]:
                    self._serve(stats)
            sock.sendto(f.data, target)
            stats.lateness_s.append(time.monotonic() - due)
            stats.sent += 1
        end = time.monotonic() + linger_s
        while (wait := end - time.monotonic()) > 0:
            if select.select([sock], [], [], wait)[0]:
                self._serve(stats)
        return stats

    def close(self) -> None:
        self.sock.close()
