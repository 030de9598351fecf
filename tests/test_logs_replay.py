"""Logs acceptance 4: `replay` at speed 1 and 10 sends the vehicle's frames byte for byte in order on the
original schedule (error median < 2 ms, p99 < 10 ms at speed 1), and a QGC-style handshake (heartbeat,
AUTOPILOT_VERSION, parameter download, mission download) completes against it. Real UDP on 127.0.0.1."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil
from vehicle_proc import free_udp_port

from logs import synthetic
from logs.reader import LogReader



@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "flight.mcap"
    synthetic.record(str(path), 60.0)
    return path


def _replay(path, port: int, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "logs.cli", "replay", str(path), "--to",
                             f"udpout:127.0.0.1:{port}", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


@pytest.mark.parametrize("speed,start,until", [(1.0, 10.0, 16.0), (10.0, 0.0, 40.0)])
def test_replay_sends_the_same_frames_on_schedule(flight_log, speed, start, until):
    with LogReader(flight_log) as r:
        t0 = r.start_ns
        want = r.vehicle_frames(t0 + int(start * 1e9), t0 + int(until * 1e9))
    port = free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    proc = _replay(flight_log, port, "--speed", str(speed), "--from", str(start), "--until", str(until))
    got: list[tuple[float, bytes]] = []
    try:
        deadline = time.monotonic() + (until - start) / speed + 15.0
        while len(got) < len(want) and time.monotonic() < deadline:
            m = conn.recv_match(blocking=True, timeout=1.0)
            if m is not None:
                got.append((time.monotonic(), bytes(m.get_msgbuf())))
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
        conn.close()
    assert proc.returncode == 0, err
    assert [g for _, g in got] == [f.data for f in want]
    log0 = want[0].publish_time  # the recorded wall schedule
    offsets = [t - (f.publish_time - log0) * 1e-9 / speed for (t, _), f in zip(got, want)]
    mid = statistics.median(offsets)
    errors = sorted(abs(o - mid) * 1e3 for o in offsets)
    median_ms, p99_ms = statistics.median(errors), errors[int(0.99 * len(errors))]
    if speed == 1.0:
        assert median_ms < 2.0 and p99_ms < 10.0, (median_ms, p99_ms)
    else:
        assert median_ms < 5.0, median_ms


def test_qgc_style_handshake_completes(flight_log):
    port = free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    proc = _replay(flight_log, port, "--until", "20", "--linger", "5")
    try:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        while hb is not None and hb.get_srcComponent() != 1:
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None and hb.get_srcSystem() == 1 and hb.autopilot == 12
        conn.mav.heartbeat_send(6, 8, 0, 0, 4)
        conn.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.command == 512 and ack.result == 0
        av = conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=3)
        assert av is not None and av.capabilities & 8192 and av.flight_sw_version >= 0x01040100
        conn.mav.command_long_send(1, 1, 512, 0, 300, 0, 0, 0, 0, 0, 0)  # PROTOCOL_VERSION: MAVLink 2
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.command == 512 and ack.result == 0
        conn.mav.command_long_send(1, 1, 511, 0, 0, 0, 0, 0, 0, 0, 0)  # anything else: UNSUPPORTED
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.command == 511 and ack.result == 3

        conn.mav.param_request_list_send(1, 0)
        params: dict[int, tuple[str, float]] = {}
        count = None
        deadline = time.monotonic() + 5
        while (count is None or len(params) < count) and time.monotonic() < deadline:
            pv = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
            if pv is not None:
                count = pv.param_count
                params[pv.param_index] = (pv.param_id, pv.param_value)
        assert count == len(synthetic.PARAMS) and sorted(params) == list(range(count))
        assert {n for n, _ in params.values()} == set(synthetic.PARAMS)
        conn.mav.param_request_read_send(1, 1, b"", 3)
        deadline = time.monotonic() + 3
        pv = None
        while time.monotonic() < deadline and (pv is None or pv.param_index != 3):
            pv = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
        assert pv is not None and pv.param_index == 3

        conn.mav.mission_request_list_send(1, 1, 0)
        mc = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=2)
        assert mc is not None and mc.count == 6
        items = []
        for seq in range(mc.count):
            conn.mav.mission_request_int_send(1, 1, seq, 0)
            it = conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=1)
            assert it is not None and it.seq == seq
            items.append(it)
        conn.mav.mission_ack_send(1, 1, 0, 0)
        assert [it.command for it in items] == [22, 16, 16, 16, 16, 21]
        assert items[0].x == round(synthetic.HOME[0] * 1e7) and items[0].z == pytest.approx(10.0)
    finally:
        proc.kill()
        proc.communicate(timeout=10)
        conn.close()


def test_protocol_version_answer_says_mavlink2(flight_log):
    from logs.replay import Responder
    with LogReader(flight_log) as r:
        frame = Responder(r)._pv()
    assert frame[0] == 0xFD and int.from_bytes(frame[7:10], "little") == 300
    assert int.from_bytes(frame[10:12], "little") == 200  # version 2.0


@pytest.fixture(scope="module")
def fast_log(tmp_path_factory):
    """The synthetic flight as a station receives it from a vehicle flying at 5x: the frames arrive five
    times faster than their time_boot_ms advances."""
    from logs.writer import Recorder
    path = tmp_path_factory.mktemp("replay5x") / "fast.mcap"
    datagrams = synthetic.flight(60.0)
    t0 = datagrams[0].t_ns
    with Recorder(path, link="synthetic 5x") as rec:
        for d in datagrams:
            rec.record_datagram(d.data, d.direction, t0 + (d.t_ns - t0) // 5)
    return path


@pytest.mark.parametrize("vehicle_time", [False, True])
def test_replay_on_the_wall_schedule_or_the_vehicle_clock(fast_log, vehicle_time):
    """Issue 11 acceptance 1 (replay): 6 s of a 5x flight replay in 1.2 s by default and in 6 s with
    --vehicle-time; the frames sent are the same, each on its own clock's schedule."""
    start, until = 20.0, 26.0
    with LogReader(fast_log) as r:
        t0 = r.start_ns
        assert r.duration_s == pytest.approx(60.0, abs=0.05)  # log_time is the vehicle's clock
        want = r.vehicle_frames(t0 + int(start * 1e9), t0 + int(until * 1e9),
                                "vehicle" if vehicle_time else "arrival")
    port = free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    proc = _replay(fast_log, port, "--from", str(start), "--until", str(until),
                   *(["--vehicle-time"] if vehicle_time else []))
    got: list[tuple[float, bytes]] = []
    try:
        deadline = time.monotonic() + (until - start) + 15.0
        while len(got) < len(want) and time.monotonic() < deadline:
            m = conn.recv_match(blocking=True, timeout=1.0)
            if m is not None:
                got.append((time.monotonic(), bytes(m.get_msgbuf())))
        proc.communicate(timeout=20)
    finally:
        proc.kill()
        conn.close()
    assert sorted(g for _, g in got) == sorted(f.data for f in want)
    span = got[-1][0] - got[0][0]
    key = (lambda f: f.log_time) if vehicle_time else (lambda f: f.publish_time)
    recorded = (key(want[-1]) - key(want[0])) * 1e-9
    assert recorded == pytest.approx(6.0 if vehicle_time else 1.2, abs=0.05)
    assert span == pytest.approx(recorded, abs=0.1)
