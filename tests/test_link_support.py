"""Shared pieces for the MAVLink endpoint tests (no tests here): a `vfc run` subprocess, a pymavlink
ground station on a real UDP socket, and a lossy UDP relay. Every wait is bounded."""

from __future__ import annotations

import heapq
import math
import os
import random
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from vfc.link.mavlink import mav  # noqa: E402  (after MAVLINK20; registers PROTOCOL_VERSION for decoding)
from vehicle_proc import pin_sensors  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
HOME = (47.397742, 8.545594, 488.0)


class Vehicle:
    """`vfc run` as a subprocess, the way users start it (on ideal sensors unless `extra` names a profile:
    vehicle_proc.pin_sensors)."""

    def __init__(self, instance: int, gcs_port: int, speed: str = "5", extra: tuple[str, ...] = ()):
        self.instance = instance
        self.sysid = instance + 1
        self.addr = ("127.0.0.1", 18570 + instance)
        self.api_addr = ("127.0.0.1", 14580 + instance)
        cmd = [
            sys.executable,
            "-m",
            "vfc.cli",
            "run",
            "--instance",
            str(instance),
            "--speed",
            speed,
            "--gcs",
            f"127.0.0.1:{gcs_port}",
            *pin_sensors(list(extra)),
        ]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if not line.startswith("vfc run: sysid"):
            self.proc.kill()
            raise RuntimeError(f"vfc run did not start: {line!r} {self.proc.stderr.read()}")
        self.stdout = ""
        self.stderr = ""

    def stop(self, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
        self.stdout, self.stderr = out, err
        return self.proc.returncode


class Gcs:
    """A ground station: one UDP socket, GCS heartbeats at 1 Hz, sends to every vehicle address heard."""

    def __init__(
        self, sysid: int = 255, compid: int = 190, port: int = 0, send_to=None, heartbeat: bool = True
    ):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = mav.MAVLink(None, sysid, compid)
        self.mav.robust_parsing = True
        self.peers: set = set()
        self.send_to = send_to  # a fixed address (a relay) instead of the learned ones
        self.log: list = []  # (wall time, message)
        self.heartbeat = heartbeat
        self._last_hb = 0.0

    def close(self) -> None:
        self.sock.close()

    def send(self, msg) -> None:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        for addr in [self.send_to] if self.send_to else list(self.peers):
            self.sock.sendto(buf, addr)

    def pump(self, duration: float = 0.0) -> None:
        """Receive for `duration` seconds (at least one non-blocking pass)."""
        end = time.monotonic() + duration
        while True:
            now = time.monotonic()
            if self.heartbeat and now - self._last_hb >= 1.0 and (self.peers or self.send_to):
                self._last_hb = now
                self.send(
                    mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 192, 0, 4, 3)
                )
            r, _, _ = select.select([self.sock], [], [], max(0.0, min(0.05, end - now)))
            while r:
                try:
                    data, addr = self.sock.recvfrom(65535)
                except BlockingIOError:
                    break
                self._parse(data, addr)
            if time.monotonic() >= end:
                return

    def _parse(self, data: bytes, addr) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mav.HEADER_LEN_V1 + 2
        msgs = self.mav.parse_buffer(data) or []
        now = time.monotonic()
        for m in msgs:
            if isinstance(m, (mav.MAVLink_bad_data, mav.MAVLink_unknown)):
                continue
            self.peers.add(addr)
            self.log.append((now, m))

    def mark(self) -> int:
        return len(self.log)

    def wait(
        self,
        mtype: str,
        cond=lambda m: True,
        timeout: float = 3.0,
        since: int | None = None,
        sysid: int | None = None,
    ):
        """The first mtype message (from sysid) matching cond received since `since`; else AssertionError."""
        i = self.mark() if since is None else since
        end = time.monotonic() + timeout
        while True:
            while i < len(self.log):
                m = self.log[i][1]
                i += 1
                if m.get_type() == mtype and (sysid is None or m.get_srcSystem() == sysid) and cond(m):
                    return m
            if time.monotonic() > end:
                raise AssertionError(f"no {mtype} within {timeout} s")
            self.pump(0.01)

    def messages(self, mtype: str, since: int = 0, sysid: int | None = None) -> list:
        return [
            m
            for _, m in self.log[since:]
            if m.get_type() == mtype and (sysid is None or m.get_srcSystem() == sysid)
        ]

    def command(
        self,
        sysid: int,
        command: int,
        *params: float,
        timeout: float = 3.0,
        use_int: bool = False,
        frame: int = 0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
    ):
        """Send a COMMAND_LONG (or COMMAND_INT) and return its COMMAND_ACK and the latency in seconds."""
        p = list(params) + [0.0] * (7 - len(params))
        since = self.mark()
        t0 = time.monotonic()
        if use_int:
            self.send(mav.MAVLink_command_int_message(sysid, 1, frame, command, 0, 0, *p[:4], x, y, z))
        else:
            self.send(mav.MAVLink_command_long_message(sysid, 1, command, 0, *p))
        ack = self.wait("COMMAND_ACK", lambda m: m.command == command, timeout, since, sysid)
        t_ack = next(t for t, m in self.log[since:] if m is ack)
        return ack, t_ack - t0

    def wait_vehicle(self, sysid: int, timeout: float = 10.0):
        return self.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1, timeout, since=0, sysid=sysid)


class LossyRelay(threading.Thread):
    """Between a GCS and a vehicle: drops, duplicates and reorders datagrams (both ways), seeded."""

    def __init__(
        self, vehicle_addr, drop: float = 0.2, dup: float = 0.05, reorder: float = 0.15, seed: int = 4
    ):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.vehicle_addr = vehicle_addr
        self.gcs_addr = None
        self.drop, self.dup, self.reorder = drop, dup, reorder
        self.rng = random.Random(seed)
        self.counts = {"in": 0, "dropped": 0, "duplicated": 0, "delayed": 0}
        self._queue: list = []
        self._halt = threading.Event()

    def run(self) -> None:
        n = 0
        while not self._halt.is_set():
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, data, addr = heapq.heappop(self._queue)
                try:
                    self.sock.sendto(data, addr)
                except OSError:
                    pass
            wait = min(0.005, self._queue[0][0] - now) if self._queue else 0.005
            r, _, _ = select.select([self.sock], [], [], max(0.0, wait))
            if not r:
                continue
            data, addr = self.sock.recvfrom(65535)
            self.counts["in"] += 1
            if addr == self.vehicle_addr:
                dest = self.gcs_addr
            else:
                self.gcs_addr = addr
                dest = self.vehicle_addr
            if dest is None or self.rng.random() < self.drop:
                self.counts["dropped"] += 1
                continue
            copies = 2 if self.rng.random() < self.dup else 1
            self.counts["duplicated"] += copies - 1
            for _ in range(copies):
                delay = self.rng.uniform(0.005, 0.04) if self.rng.random() < self.reorder else 0.0
                self.counts["delayed"] += delay > 0
                n += 1
                heapq.heappush(self._queue, (now + delay, n, data, dest))

    def stop(self) -> None:
        self._halt.set()
        self.join(2.0)
        self.sock.close()


def same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def item_fields(m) -> tuple:
    return (
        m.seq,
        m.frame,
        m.command,
        m.autocontinue,
        m.param1,
        m.param2,
        m.param3,
        m.param4,
        m.x,
        m.y,
        m.z,
        m.mission_type,
    )


def items_equal(a, b) -> bool:
    return len(a) == len(b) and all(
        all(same(p, q) if isinstance(p, float) else p == q for p, q in zip(item_fields(x), item_fields(y)))
        for x, y in zip(a, b)
    )


def upload(
    gcs: Gcs,
    sysid: int,
    items: list,
    mission_type: int = 0,
    timeout: float = 20.0,
    count_timeout: float = 1.5,
) -> int:
    """QGC-style upload: MISSION_COUNT (resent on silence), answer each request, return the final ACK type."""
    end = time.monotonic() + timeout
    gcs.send(mav.MAVLink_mission_count_message(sysid, 1, len(items), mission_type))
    last_heard = time.monotonic()
    i = gcs.mark()
    while time.monotonic() < end:
        gcs.pump(0.01)
        for _, m in gcs.log[i:]:
            t = m.get_type()
            if m.get_srcSystem() != sysid or getattr(m, "mission_type", mission_type) != mission_type:
                continue
            if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and m.target_system == gcs.mav.srcSystem:
                last_heard = time.monotonic()
                if m.seq < len(items):
                    gcs.send(items[m.seq])
            elif t == "MISSION_ACK" and m.target_system == gcs.mav.srcSystem:
                return m.type
        i = len(gcs.log)
        if time.monotonic() - last_heard > count_timeout:
            gcs.send(mav.MAVLink_mission_count_message(sysid, 1, len(items), mission_type))
            last_heard = time.monotonic()
    raise AssertionError("upload: no final MISSION_ACK")


def download(
    gcs: Gcs, sysid: int, mission_type: int = 0, timeout: float = 20.0, item_timeout: float = 0.25
) -> list:
    """QGC-style download with retries: MISSION_REQUEST_LIST -> COUNT -> REQUEST_INT per item -> ACK."""
    end = time.monotonic() + timeout
    count = None
    while count is None and time.monotonic() < end:
        since = gcs.mark()
        gcs.send(mav.MAVLink_mission_request_list_message(sysid, 1, mission_type))
        try:
            count = gcs.wait(
                "MISSION_COUNT", lambda m: m.mission_type == mission_type, 1.5, since, sysid
            ).count
        except AssertionError:
            pass
    items = []
    while len(items) < (count or 0) and time.monotonic() < end:
        since = gcs.mark()
        gcs.send(mav.MAVLink_mission_request_int_message(sysid, 1, len(items), mission_type))
        try:
            items.append(
                gcs.wait(
                    "MISSION_ITEM_INT",
                    lambda m: m.seq == len(items) and m.mission_type == mission_type,
                    item_timeout,
                    since,
                    sysid,
                )
            )
        except AssertionError:
            pass
    assert count is not None and len(items) == count, "download incomplete"
    gcs.send(mav.MAVLink_mission_ack_message(sysid, 1, 0, mission_type))
    return items


def item_int(
    seq: int,
    frame: int,
    command: int,
    p=(0.0, 0.0, 0.0, 0.0),
    lat: float = 0.0,
    lon: float = 0.0,
    alt: float = 0.0,
    mission_type: int = 0,
    sysid: int = 1,
    scale: bool = True,
):
    x, y = (int(round(lat * 1e7)), int(round(lon * 1e7))) if scale else (int(lat), int(lon))
    return mav.MAVLink_mission_item_int_message(
        sysid, 1, seq, frame, command, int(seq == 0), 1, *p, x, y, alt, mission_type
    )


def offset(north: float, east: float) -> tuple[float, float]:
    from ground.missionfile import local_to_global

    lat, lon, _ = local_to_global(HOME, north, east, 0.0)
    return lat, lon
