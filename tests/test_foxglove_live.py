"""Issue 11 acceptance 2: a client written with plain `websockets` (subprotocol foxglove.sdk.v1) connects to
`vfc run --foxglove 127.0.0.1:PORT` and to `ground watch --foxglove`, gets serverInfo and the advertised
channels (official schemas), subscribes to the map fix, the pose and a /mavlink/* channel, decodes them and
finds the values the MAVLink telemetry carries at the same vehicle time. The ground case watches two
vehicles: each gets its own topics and frame."""

from __future__ import annotations

import asyncio
import base64
import json
import os
import re
import struct
import subprocess
import sys
import threading
import time
from bisect import bisect_left

import foxglove.messages as fm
import pytest
import websockets
from foxglove_schemas_protobuf import LocationFix_pb2, PoseInFrame_pb2

from ground.station import Station
from vehicle_proc import VehicleProcess, free_udp_port

FLY_S = 6.0  # wall seconds of flight to compare (at 2x: 12 s of vehicle time)
ACCEL = 5.0  # m/s^2, more than a take-off's: bounds how far the vehicle moves between two samples


def _moved(speed: float, dt: float) -> float:
    return speed * dt + 0.5 * ACCEL * dt * dt
URL = re.compile(r"ws://127\.0\.0\.1:(\d+)")


class Client(threading.Thread):
    """A Foxglove WebSocket client on its own asyncio loop: serverInfo, advertise, subscribe, Message Data."""

    def __init__(self, port: int, topics: list[str], seconds: float):
        super().__init__(daemon=True)
        self.port, self.want, self.seconds = port, topics, seconds
        self.server_info: dict = {}
        self.channels: dict[str, dict] = {}
        self.got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            asyncio.run(self._run())
        except BaseException as e:  # noqa: BLE001 - reported by the test
            self.error = e

    async def _run(self) -> None:
        async with websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=["foxglove.sdk.v1"],
                                      max_size=None) as ws:
            assert ws.subprotocol == "foxglove.sdk.v1"
            self.server_info = json.loads(await asyncio.wait_for(ws.recv(), 10))
            deadline = time.monotonic() + 20
            while not all(t in self.channels for t in self.want) and time.monotonic() < deadline:
                m = await asyncio.wait_for(ws.recv(), 20)
                if isinstance(m, str):
                    msg = json.loads(m)
                    if msg["op"] == "advertise":
                        self.channels.update({c["topic"]: c for c in msg["channels"]})
            subs = {i + 1: t for i, t in enumerate(self.want)}
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i, "channelId": self.channels[t]["id"]} for i, t in subs.items()]}))
            end = time.monotonic() + self.seconds
            while time.monotonic() < end:
                try:
                    m = await asyncio.wait_for(ws.recv(), 1.0)
                except TimeoutError:
                    continue
                if isinstance(m, bytes) and m[0] == 0x01:
                    sub_id, log_time = struct.unpack_from("<IQ", m, 1)
                    self.got[subs[sub_id]].append((log_time, m[13:]))
                elif isinstance(m, str) and json.loads(m)["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in json.loads(m)["channels"]})


def _fly_and_listen(st: Station, sysid: int, client: Client) -> dict[str, list]:
    """Arm and take off while the client listens; the MAVLink telemetry received meanwhile, by type."""
    telemetry: dict[str, list] = {"GLOBAL_POSITION_INT": [], "LOCAL_POSITION_NED": []}

    def keep(v, msg):
        if v.sysid == sysid and msg.get_type() in telemetry:
            telemetry[msg.get_type()].append(msg)

    st.subscribe(keep)
    st.request_rates({"LOCAL_POSITION_NED": 20.0, "GLOBAL_POSITION_INT": 10.0}, sysid)
    client.start()
    st.listen(1.0)
    st.arm(sysid=sysid)
    st.takeoff(5.0, sysid=sysid)
    st.listen(FLY_S)
    client.join(FLY_S + 30)
    assert client.error is None, client.error
    return telemetry


def _check(client: Client, telemetry: dict[str, list], sysid: int, prefix: str = "/vehicle") -> None:
    info = client.server_info
    assert info["op"] == "serverInfo" and "time" in info["capabilities"]
    fix_ch = client.channels[f"{prefix}/gps"]
    assert (fix_ch["schemaName"], fix_ch["encoding"], fix_ch["schemaEncoding"]) == \
        ("foxglove.LocationFix", "protobuf", "protobuf")
    assert base64.b64decode(fix_ch["schema"]) == bytes(fm.LocationFix.get_schema().data)  # the official one
    assert client.channels[f"{prefix}/pose"]["schemaName"] == "foxglove.PoseInFrame"

    # the /mavlink/* JSON channel carries exactly the telemetry: same time_boot_ms, same fields
    decoded = [(t, json.loads(d)) for t, d in client.got[f"/mavlink/{sysid}/1/GLOBAL_POSITION_INT"]]
    gpi = {m.time_boot_ms: m for m in telemetry["GLOBAL_POSITION_INT"]}
    both = [(t, d) for t, d in decoded if d["time_boot_ms"] in gpi]
    assert len(both) > 20
    offsets = {t - d["time_boot_ms"] * 1_000_000 for t, d in both}
    # its stamp is the vehicle's clock on the epoch (to the 1 ms of time_boot_ms's truncation)
    assert max(offsets) - min(offsets) <= 1_000_000
    epoch = min(offsets)
    for _, d in both:
        m = gpi[d["time_boot_ms"]]
        assert (d["lat"], d["lon"], d["alt"], d["relative_alt"], d["vz"]) == (m.lat, m.lon, m.alt, m.relative_alt, m.vz)
    climbed = max(m.relative_alt for m in gpi.values()) * 1e-3
    assert climbed > 1.0  # it did take off while we watched: the values below move

    # the map fix and the pose agree with the telemetry at the same vehicle time (to what the vehicle moves
    # between the two samples, plus MAVLink's 1e-7 deg / 1 mm quantisation)
    fixes = []
    for t, data in client.got[f"{prefix}/gps"]:
        f = LocationFix_pb2.LocationFix()
        f.ParseFromString(data)
        assert f.timestamp.seconds * 10**9 + f.timestamp.nanos == t
        fixes.append((t, f))
    poses = []
    for t, data in client.got[f"{prefix}/pose"]:
        p = PoseInFrame_pb2.PoseInFrame()
        p.ParseFromString(data)
        assert p.frame_id == "map"
        poses.append((t, p))
    assert len(fixes) > 20 and len(poses) > 20
    ft = [t for t, _ in fixes]
    checked = 0
    for m in telemetry["GLOBAL_POSITION_INT"]:
        t = epoch + m.time_boot_ms * 1_000_000
        i = min(range(max(0, bisect_left(ft, t) - 1), min(len(ft), bisect_left(ft, t) + 1)),
                key=lambda k: abs(ft[k] - t), default=None)
        if i is None or abs(ft[i] - t) > 60_000_000:
            continue
        f, dt = fixes[i][1], abs(ft[i] - t) * 1e-9
        speed = (m.vx ** 2 + m.vy ** 2 + m.vz ** 2) ** 0.5 * 0.01
        assert abs(f.altitude - m.alt * 1e-3) <= _moved(speed, dt) + 0.002
        assert abs(f.latitude - m.lat * 1e-7) * 111_195 <= _moved(speed, dt) + 0.02
        assert abs(f.longitude - m.lon * 1e-7) * 75_000 <= _moved(speed, dt) + 0.02
        checked += 1
    assert checked > 20
    pt = [t for t, _ in poses]
    # a pose goes out on every position or attitude update and holds the position of the latest
    # LOCAL_POSITION_NED until the next one: up to one of its periods old
    lpn_ms = sorted(m.time_boot_ms for m in telemetry["LOCAL_POSITION_NED"])
    hold = max(b - a for a, b in zip(lpn_ms, lpn_ms[1:])) * 1e-3
    print(f"LOCAL_POSITION_NED up to {hold * 1e3:.0f} ms apart")
    checked = 0
    for m in telemetry["LOCAL_POSITION_NED"]:
        t = epoch + m.time_boot_ms * 1_000_000
        k = bisect_left(pt, t)
        near = [j for j in (k - 1, k) if 0 <= j < len(pt) and abs(pt[j] - t) <= 60_000_000]
        if not near:
            continue
        j = min(near, key=lambda j: abs(pt[j] - t))
        p, dt = poses[j][1].pose.position, abs(pt[j] - t) * 1e-9
        speed = (m.vx ** 2 + m.vy ** 2 + m.vz ** 2) ** 0.5
        tol = _moved(speed, dt + hold) + 0.002
        assert abs(p.x - m.y) <= tol and abs(p.y - m.x) <= tol  # ENU = (E, N, U)
        assert abs(p.z + m.z) <= tol
        checked += 1
    assert checked > 20


def _url_from(proc: subprocess.Popen, stream) -> int:
    end = time.monotonic() + 30
    while time.monotonic() < end:
        line = stream.readline()
        if not line:
            break
        found = URL.search(line)
        if found:
            return int(found.group(1))
    proc.kill()
    pytest.fail("no Foxglove URL printed")


def test_vfc_run_serves_its_channels_live():
    sysid = 1 + 175
    with VehicleProcess(instance=175, speed=2.0, extra=["--foxglove", "127.0.0.1:0"]) as vp:
        port = _url_from(vp.proc, vp.proc.stdout)
        client = Client(port, ["/vehicle/gps", "/vehicle/pose", f"/mavlink/{sysid}/1/GLOBAL_POSITION_INT"],
                        FLY_S + 1.0)
        with Station(vp.url) as st:
            st.wait_vehicle(20.0, sysid)
            telemetry = _fly_and_listen(st, sysid, client)
    _check(client, telemetry, sysid)
    assert "/vfc/true_state" in client.channels  # the internal channels go live too
    assert "/mavlink/tx" not in client.channels  # raw frames only in the file


def test_ground_watch_serves_what_the_station_receives_for_each_vehicle():
    watch_port = free_udp_port()
    a, b = 176, 177
    with VehicleProcess(instance=a, speed=2.0, extra=["--gcs", f"127.0.0.1:{watch_port}"]) as va:
        with Station(va.url) as s0:  # A is up (and sending to the watch's port) before the watch starts
            s0.wait_vehicle(20.0, 1 + a)
        watch = subprocess.Popen([sys.executable, "-m", "ground.cli", "watch", "--url",
                                  f"udpin:127.0.0.1:{watch_port}", "--foxglove", "127.0.0.1:0", "--duration",
                                  str(FLY_S + 25)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                 env=dict(os.environ, PYTHONUNBUFFERED="1"))
        vb = None
        try:
            port = _url_from(watch, watch.stderr)
            time.sleep(2.0)  # A is the first vehicle the watch hears: the plain /vehicle/* names are A's
            vb = VehicleProcess(instance=b, speed=2.0, extra=["--gcs", f"127.0.0.1:{watch_port}"])
            with Station(vb.url) as sb:  # B is up and heard before the client subscribes to its channels
                sb.wait_vehicle(20.0, 1 + b)
            client = Client(port, ["/vehicle/gps", "/vehicle/pose", f"/mavlink/{1 + a}/1/GLOBAL_POSITION_INT",
                                   f"/vehicle/{1 + b}/tf"], FLY_S + 1.0)
            with Station(va.url) as st:
                st.wait_vehicle(20.0, 1 + a)
                telemetry = _fly_and_listen(st, 1 + a, client)
            assert vb.proc.poll() is None
        finally:
            watch.terminate()
            watch.wait(10)
            if vb is not None:
                vb.stop()
    _check(client, telemetry, 1 + a)
    tf_b = client.got[f"/vehicle/{1 + b}/tf"]
    assert tf_b and client.channels[f"/vehicle/{1 + b}/tf"]["schemaName"] == "foxglove.FrameTransform"
    from foxglove_schemas_protobuf import FrameTransform_pb2
    m = FrameTransform_pb2.FrameTransform()
    m.ParseFromString(tf_b[-1][1])
    assert (m.parent_frame_id, m.child_frame_id) == ("map", f"base_link_{1 + b}")  # its own frame, same map
